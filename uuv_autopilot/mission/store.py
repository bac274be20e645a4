"""The stored mission: held in memory, persisted atomically with a CRC-32 trailer (the parameters' scheme).

File format (text, ASCII)::

    # uuv-autopilot mission v1
    seq,frame,command,current,autocontinue,param1,param2,param3,param4,x,y,z,mission_type
    ...                                   one line per item, seq 0 (home) first
    # crc32 <8 hex digits of the CRC-32 of everything above>

Floats are written with repr, so a value reads back exactly (NaN as ``nan``).
The file is replaced by :func:`uuv_autopilot.atomic_file.atomic_write` (temp file,
fsync, os.replace, fsync of the directory): a kill at any moment leaves the
old mission or the new one, never a mix. A file that fails its CRC, lacks the
header or holds a bad line raises ConfigError at start, naming the file and
the fix: flying a silently emptied or half-read mission would be worse than
refusing to start. No file means no mission.
"""

from __future__ import annotations

from pathlib import Path

from protocols.errors import ConfigError
from uuv_autopilot.atomic_file import atomic_write, checked_lines, with_crc_trailer
from uuv_autopilot.mission.items import Mission, MissionItem

FILE_HEADER = "# uuv-autopilot mission v1"
COLUMNS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4", "x", "y",
           "z", "mission_type")
_INTS = frozenset({"seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"})


def encode_mission(mission: Mission) -> bytes:
    """The file's bytes for a mission (header, one line per item, CRC trailer)."""
    lines = [FILE_HEADER]
    for it in mission.items:
        lines.append(",".join(repr(getattr(it, c)) if c not in _INTS else str(getattr(it, c)) for c in COLUMNS))
    return with_crc_trailer(lines)


def decode_mission(data: bytes, path: Path | str) -> Mission:
    """The mission a file's bytes hold; ConfigError naming path and the fix if they are damaged."""
    fix = f"restore {path} from a backup, or delete it to start with no mission"
    lines = checked_lines(data, path=path, what="mission file", header=FILE_HEADER, fix=fix)
    items = []
    for lineno, line in enumerate(lines, start=2):
        fields = line.split(",")
        if len(fields) != len(COLUMNS):
            raise ConfigError(f"{path}:{lineno}: expected {len(COLUMNS)} values ({','.join(COLUMNS)}), "
                              f"got {len(fields)}: {fix}")
        try:
            values = {c: int(v) if c in _INTS else float(v) for c, v in zip(COLUMNS, fields)}
            items.append(MissionItem(**values))
        except ValueError as ex:
            raise ConfigError(f"{path}:{lineno}: {ex}: {fix}") from None
    try:
        return Mission(tuple(items))
    except ValueError as ex:
        raise ConfigError(f"mission file {path}: {ex}: {fix}") from None


class MissionStore:
    """The mission in memory and, with a path, on disk; :meth:`replace` then :meth:`flush` from a slow task."""

    def __init__(self, path: Path | str | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self._mission = Mission()
        self._dirty = False
        if self.path is not None and self.path.exists():
            try:
                data = self.path.read_bytes()
            except OSError as ex:
                raise ConfigError(f"cannot read mission file {self.path}: {ex}") from ex
            self._mission = decode_mission(data, self.path)

    @property
    def mission(self) -> Mission:
        return self._mission

    @property
    def dirty(self) -> bool:
        """True when the mission changed since the last write."""
        return self._dirty

    def replace(self, mission: Mission) -> None:
        """The new stored mission (kept in memory at once, written by the next flush)."""
        if mission != self._mission:
            self._mission = mission
            self._dirty = True

    def flush(self) -> bool:
        """Write the file if the mission changed; True if it wrote."""
        if not self._dirty or self.path is None:
            return False
        self.save()
        return True

    def save(self) -> None:
        if self.path is None:
            raise ConfigError("this mission store has no file to save to")
        atomic_write(self.path, encode_mission(self._mission))
        self._dirty = False
