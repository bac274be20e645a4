"""Mission files: QGroundControl .plan (JSON) and QGC WPL 110 (text, as pymavlink's mavwp reads and writes it).

:func:`read_mission` also reads the mission file the autopilot keeps (``mission.txt`` in a uuv-sim log folder).

Both read into, and write from, a :class:`uuv_autopilot.mission.items.Mission`
(seq 0 is home, as ArduPilot and both formats keep it).

QGC WPL 110 (pymavlink mavwp, MAVProxy ``wp load`` / ``wp save``): the first
line is ``QGC WPL 110``; then one item per line, whitespace-separated (tabs
when written): ``seq current frame command param1 param2 param3 param4 x y z
autocontinue``, x and y in degrees (metres in LOCAL_NED); ``#`` starts a comment
line; blank lines are skipped.

QGroundControl .plan: a JSON object with ``"fileType": "Plan"`` whose
``mission`` holds ``plannedHomePosition`` ([lat deg, lon deg, alt m AMSL], seq
0) and ``items``, each ``{"type": "SimpleItem", "command", "frame",
"params": [p1..p4, lat/x, lon/y, alt/z], "autoContinue", "doJumpId"}`` (null
params are NaN). QGroundControl numbers items by ``doJumpId``, which is what a
DO_JUMP's param1 names; it is mapped to the item's seq here and back. Complex
items (surveys, corridor scans) are refused: they are QGroundControl's to
expand. ``Altitude``/``AltitudeMode``/``AMSLAltAboveTerrain`` are display
fields; the altitude flown is params[6] (``Altitude`` is used only where that
is null), and they are not written (QGroundControl derives them from the frame).

x, y of an item: for a command with a location (AP_Mission's list), degrees *
1e7 in the global frames, metres * 1e4 in LOCAL_NED; otherwise the number as
it is (MAVProxy's rule when it sends a file's item as MISSION_ITEM_INT).
Every error is a ConfigError naming the file, the line or item, and what
would be right.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from protocols.ardusub import Frame
from protocols.errors import ConfigError
from protocols.mission import DEG_E7, LOCAL_M_E4, LOCATION_COMMANDS, MissionCmd
from uuv_autopilot.atomic_file import atomic_write
from uuv_autopilot.mission.items import Mission, MissionItem
from uuv_autopilot.mission.store import FILE_HEADER as STORE_HEADER
from uuv_autopilot.mission.store import decode_mission

WPL_HEADER = "QGC WPL 110"
WPL_FIELDS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z",
              "autocontinue")
WPL_FLOATS = frozenset({"param1", "param2", "param3", "param4", "x", "y", "z"})
PLAN_FILE_TYPE = "Plan"
PLAN_MISSION_VERSION = 2
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_SUBMARINE = 12

PathLike = str | Path


def _scale(command: int, frame: int) -> float:
    """How x, y of an item are carried in MISSION_ITEM_INT relative to a file's number (module docstring)."""
    if command not in LOCATION_COMMANDS:
        return 1.0
    return LOCAL_M_E4 if frame == Frame.LOCAL_NED else DEG_E7


def _to_int(value: float, scale: float, where: str, name: str) -> int:
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {name} is {value}; give a finite number")
    return round(value * scale)


def _make_item(where: str, **fields: Any) -> MissionItem:
    try:
        return MissionItem(**fields)
    except ValueError as ex:
        raise ConfigError(f"{where}: {ex}") from None


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as ex:
        raise ConfigError(f"cannot read mission file {path}: {ex}") from ex


# ---------------------------------------------------------------------------------------------- QGC WPL 110


def parse_wpl(text: str, path: PathLike = "<wpl>") -> Mission:
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip() if lines else ""
        raise ConfigError(f"{path}:1: expected the header {WPL_HEADER!r}, got {first!r} (QGC WPL 100 and PB "
                          f"files: save them again as {WPL_HEADER})")
    items: list[MissionItem] = []
    for lineno, line in enumerate(lines[1:], start=2):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{path}:{lineno}"
        values = line.split()
        if len(values) != len(WPL_FIELDS):
            raise ConfigError(f"{where}: expected {len(WPL_FIELDS)} values ({' '.join(WPL_FIELDS)}), "
                              f"got {len(values)}")
        raw: dict[str, Any] = {}
        for name, text_value in zip(WPL_FIELDS, values):
            try:
                raw[name] = float(text_value) if name in WPL_FLOATS else int(text_value)
            except ValueError:
                kind = "a number" if name in WPL_FLOATS else "an integer"
                raise ConfigError(f"{where}: {name} is {text_value!r}, expected {kind}") from None
        if raw["seq"] != len(items):
            raise ConfigError(f"{where}: seq {raw['seq']} out of order, expected {len(items)} (items are "
                              f"numbered 0, 1, 2, ... from home)")
        scale = _scale(raw["command"], raw["frame"])
        raw["x"] = _to_int(raw["x"], scale, where, "x")
        raw["y"] = _to_int(raw["y"], scale, where, "y")
        items.append(_make_item(where, **raw))
    return Mission(tuple(items))


def _number(value: float) -> str:
    return repr(float(value))


def format_wpl(mission: Mission) -> str:
    lines = [WPL_HEADER]
    for it in mission.items:
        scale = _scale(it.command, it.frame)
        x, y = (it.x / scale, it.y / scale) if scale != 1.0 else (it.x, it.y)
        fields = (it.seq, it.current, it.frame, it.command, *map(_number, it.params), _number(x), _number(y),
                  _number(it.z), it.autocontinue)
        lines.append("\t".join(str(f) for f in fields))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------- QGC .plan


def _plan_number(value: Any, where: str, name: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: {name} is {value!r}, expected a number or null")
    return float(value)


def _plan_int(obj: dict, key: str, where: str) -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where}: {key!r} is {value!r}, expected an integer")
    return value


def parse_plan(text: str, path: PathLike = "<plan>") -> Mission:
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as ex:
        raise ConfigError(f"{path}:{ex.lineno}: not JSON ({ex.msg}); a QGroundControl .plan is a JSON object") \
            from None
    if not isinstance(plan, dict) or plan.get("fileType") != PLAN_FILE_TYPE:
        raise ConfigError(f'{path}: not a QGroundControl plan: expected an object with "fileType": "Plan"')
    mission = plan.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise ConfigError(f'{path}: "mission" must be an object with a list of "items"')
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise ConfigError(f'{path}: mission.plannedHomePosition must be [lat deg, lon deg, alt m], got {home!r}')
    lat, lon, alt = (_plan_number(v, f"{path}: plannedHomePosition", "a value") for v in home)
    items = [_make_item(f"{path}: plannedHomePosition", seq=0, frame=int(Frame.GLOBAL),
                        command=int(MissionCmd.NAV_WAYPOINT), x=_to_int(lat, DEG_E7, f"{path}: home", "latitude"),
                        y=_to_int(lon, DEG_E7, f"{path}: home", "longitude"), z=alt)]
    seq_of_jump_id: dict[int, int] = {}
    jumps: list[tuple[int, str]] = []
    for index, entry in enumerate(mission["items"]):
        where = f"{path}: mission item {index}"
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected an object, got {entry!r}")
        if entry.get("type") != "SimpleItem":
            kind = entry.get("complexItemType", entry.get("type"))
            raise ConfigError(f"{where}: a {kind!r} item; only SimpleItem is supported (replace it by its "
                              f"waypoints in QGroundControl)")
        command, frame = _plan_int(entry, "command", where), _plan_int(entry, "frame", where)
        params = entry.get("params")
        if not (isinstance(params, list) and len(params) == 7):
            raise ConfigError(f"{where}: params must be a list of 7 numbers (param1..4, lat/x, lon/y, alt/z), "
                              f"got {params!r}")
        p = [_plan_number(v, where, f"params[{i}]") for i, v in enumerate(params)]
        if math.isnan(p[6]) and "Altitude" in entry:
            p[6] = _plan_number(entry["Altitude"], where, "Altitude")
        auto_continue = entry.get("autoContinue", True)
        if not isinstance(auto_continue, bool):
            raise ConfigError(f"{where}: autoContinue is {auto_continue!r}, expected true or false")
        seq = len(items)
        jump_id = entry.get("doJumpId", seq)
        if isinstance(jump_id, int) and not isinstance(jump_id, bool):
            seq_of_jump_id[jump_id] = seq
        scale = _scale(command, frame)
        items.append(_make_item(where, seq=seq, frame=frame, command=command, autocontinue=int(auto_continue),
                                param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                                x=_to_int(0.0 if math.isnan(p[4]) else p[4], scale, where, "params[4]"),
                                y=_to_int(0.0 if math.isnan(p[5]) else p[5], scale, where, "params[5]"), z=p[6]))
        if command == MissionCmd.DO_JUMP:
            jumps.append((seq, where))
    for seq, where in jumps:
        target = items[seq].param1
        if target not in seq_of_jump_id:
            raise ConfigError(f"{where}: DO_JUMP to doJumpId {target:g}, which no item of the plan has")
        items[seq] = _make_item(where, **{**vars(items[seq]), "param1": float(seq_of_jump_id[int(target)])})
    return Mission(tuple(items))


def _json_number(value: float) -> Any:
    return None if math.isnan(value) else value


def format_plan(mission: Mission) -> str:
    if not mission.items:
        raise ConfigError("an empty mission has no home to write as plannedHomePosition; upload or load one first")
    home = mission.items[0]
    entries = []
    for it in mission.items[1:]:
        scale = _scale(it.command, it.frame)
        x, y = (it.x / scale, it.y / scale) if scale != 1.0 else (float(it.x), float(it.y))
        entries.append({
            "type": "SimpleItem",
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": it.seq,  # seq doubles as the jump id, so a DO_JUMP's param1 needs no mapping
            "frame": it.frame,
            "params": [_json_number(v) for v in (*it.params, x, y, it.z)],
        })
    plan = {
        "fileType": PLAN_FILE_TYPE,
        "version": 1,
        "groundStation": "uuv-gcs",
        "mission": {
            "version": PLAN_MISSION_VERSION,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "vehicleType": MAV_TYPE_SUBMARINE,
            "cruiseSpeed": 1,
            "hoverSpeed": 1,
            "plannedHomePosition": [home.x / DEG_E7, home.y / DEG_E7, home.z],
            "items": entries,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }
    return json.dumps(plan, indent=4) + "\n"


# ---------------------------------------------------------------------------------------------- files


def read_mission(path: PathLike) -> Mission:
    """A .plan (JSON), a QGC WPL 110 file, or the autopilot's stored mission (uuv_autopilot.mission.store).

    Told apart by the content; a file named .plan is read as a plan, so its
    errors are the JSON ones.
    """
    path = Path(path)
    text = _read_text(path)
    stripped = text.lstrip()
    if stripped.startswith("{") or path.suffix == ".plan":
        return parse_plan(text, path)
    if stripped.startswith("QGC WPL"):
        return parse_wpl(text, path)
    if stripped.startswith(STORE_HEADER):
        return decode_mission(text.encode("utf-8"), path)
    raise ConfigError(f"{path}: neither a QGroundControl .plan (a JSON object) nor a mission text file (first "
                      f"line {WPL_HEADER!r}) nor a mission the autopilot stored (first line {STORE_HEADER!r})")


def write_mission(path: PathLike, mission: Mission) -> None:
    """A .plan for a path ending in .plan, QGC WPL 110 for any other; replaced atomically."""
    path = Path(path)
    text = format_plan(mission) if path.suffix == ".plan" else format_wpl(mission)
    try:
        atomic_write(path, text.encode("utf-8"))
    except OSError as ex:
        raise ConfigError(f"cannot write mission file {path}: {ex}") from ex
