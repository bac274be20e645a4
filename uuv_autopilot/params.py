"""Parameters: definitions, typed store, MAVLink parameter protocol, persistence.

Names, types and units follow ArduSub where ArduSub has the parameter
(SYSID_*, FS_*, WPNAV_*, PILOT_*, SURFACE_DEPTH, ARMING_CHECK, SCHED_LOOP_RATE,
SRn_*); the GNC settings of this autopilot live under ``UUV_``. As in
ArduPilot every value travels as a float in PARAM_VALUE / PARAM_SET, integer
types cast to float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST); REAL32
values are kept rounded to float32 so that a read-back equals what was sent.

A PARAM_SET is refused (and answered with the unchanged value) when the value
is not finite, not an integer for an integer type, or outside [min, max]. The
param_type field of PARAM_SET is not trusted: scripts send REAL32 for every
parameter (pymavlink's default), so the value is checked against the type
declared here, as ArduPilot does.

Persistence: a text file of ``NAME,VALUE`` lines holding the values that differ
from their defaults (as ArduPilot stores only changed values), framed by a
header and a CRC-32 trailer, written atomically
(:func:`uuv_autopilot.atomic_file.atomic_write`). A file that fails its
CRC, has a bad line or holds a value a parameter refuses raises ConfigError at
start: running with silently defaulted gains or failsafes would be worse than
refusing to start; the message names the file and the fix. Names the file
holds but this version does not know are kept and written back.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from protocols.ardusub import ArmingCheck, FsGcsAction, FsPilotAction, StreamGroup
from protocols.errors import ConfigError
from uuv_autopilot.atomic_file import atomic_write, checked_lines, with_crc_trailer
from uuv_autopilot.gnc.lyapunov_w import WKind
from uuv_autopilot.gnc.regressor import ParameterGroup
from uuv_autopilot.mavlink_messages import ParamRequestRead, ParamSet

PARAM_ID_LEN = 16
FILE_HEADER = "# uuv-autopilot parameters v1"
MAX_GCS_LINKS = 4

Value = int | float


class ParamType(enum.IntEnum):
    """MAV_PARAM_TYPE values we use, with the integer range of each."""

    UINT8 = 1
    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9

    @property
    def is_integer(self) -> bool:
        return self is not ParamType.REAL32

    @property
    def int_range(self) -> tuple[int, int]:
        return _INT_RANGES[self]


_INT_RANGES = {
    ParamType.UINT8: (0, 255),
    ParamType.INT8: (-128, 127),
    ParamType.INT16: (-32768, 32767),
    ParamType.INT32: (-(2**31), 2**31 - 1),
}


def to_float32(value: float) -> float:
    """value rounded to the nearest float32 (OverflowError beyond float32)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


@dataclass(frozen=True)
class ParamDef:
    name: str
    type: ParamType
    default: Value
    min: Value
    max: Value
    units: str
    description: str

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= PARAM_ID_LEN or not self.name.isascii():
            raise ValueError(f"parameter name {self.name!r} must be 1..{PARAM_ID_LEN} ASCII characters")
        if self.check(self.default) is not None:
            raise ValueError(f"default of {self.name}: {self.check(self.default)}")

    def check(self, value: float) -> str | None:
        """None if value is acceptable, else why not (fits one STATUSTEXT)."""
        if not math.isfinite(value):
            return f"{self.name}: value must be finite"
        if self.type.is_integer:
            lo, hi = self.type.int_range
            if value != round(value) or not lo <= value <= hi:
                return f"{self.name} is {self.type.name}: give an integer"
        if not self.min <= value <= self.max:
            return f"{self.name} {value:g} outside {self.min:g}..{self.max:g}"
        return None

    def coerce(self, value: float) -> Value:
        return int(round(value)) if self.type.is_integer else to_float32(float(value))


def _f(name: str, default: float, lo: float, hi: float, units: str, desc: str) -> ParamDef:
    return ParamDef(name, ParamType.REAL32, to_float32(default), lo, hi, units, desc)


def _i(name: str, ptype: ParamType, default: int, lo: int, hi: int, units: str, desc: str) -> ParamDef:
    return ParamDef(name, ptype, default, lo, hi, units, desc)


_I8, _I16, _I32 = ParamType.INT8, ParamType.INT16, ParamType.INT32


def _enum_text(e: type[enum.IntEnum]) -> str:
    return ", ".join(f"{m.value}:{m.name.replace('_', ' ').title()}" for m in e)


# UUV_W value i selects W_KINDS[i]; UUV_ADAPT_GROUPS bit i enables ADAPT_GROUPS[i].
W_KINDS: tuple[WKind, ...] = tuple(WKind)
ADAPT_GROUPS: tuple[ParameterGroup, ...] = tuple(ParameterGroup)
W_CHOICES = ", ".join(f"{i}:{k.value}" for i, k in enumerate(W_KINDS))
GROUP_CHOICES = ", ".join(f"{1 << i}:{g.value}" for i, g in enumerate(ADAPT_GROUPS))
# by default the inertias (as the paper) and the disturbance (integral action): damping and restoring stay nominal
DEFAULT_GROUPS = ((1 << ADAPT_GROUPS.index(ParameterGroup.INERTIA))
                  | (1 << ADAPT_GROUPS.index(ParameterGroup.DISTURBANCE)))

_ARDUSUB_DEFS = (
    _i("SYSID_THISMAV", _I16, 1, 1, 255, "", "MAVLink system id of this vehicle"),
    _i("SYSID_MYGCS", _I16, 255, 1, 255, "", "System id of the ground station whose heartbeats feed the GCS failsafe"),
    _i("FS_GCS_ENABLE", _I8, int(FsGcsAction.DISARM), 0, 4, "",
       "GCS heartbeat loss action: " + _enum_text(FsGcsAction)),
    _f("FS_GCS_TIMEOUT", 5.0, 0.1, 120.0, "s", "Time without GCS heartbeat before the GCS failsafe"),
    _i("FS_PILOT_INPUT", _I8, int(FsPilotAction.DISARM), 0, 2, "",
       "Pilot input loss action: " + _enum_text(FsPilotAction)),
    _f("FS_PILOT_TIMEOUT", 3.0, 0.1, 3.0, "s", "Time without MANUAL_CONTROL in pilot modes before the pilot failsafe"),
    _f("WPNAV_SPEED", 100.0, 5.0, 500.0, "cm/s", "Horizontal speed limit of the position reference"),
    _f("WPNAV_SPEED_UP", 50.0, 5.0, 500.0, "cm/s", "Ascent speed limit of the position reference"),
    _f("WPNAV_SPEED_DN", 50.0, 5.0, 500.0, "cm/s", "Descent speed limit of the position reference"),
    _f("WPNAV_ACCEL", 50.0, 5.0, 500.0, "cm/s/s", "Horizontal acceleration limit of the position reference"),
    _f("WPNAV_ACCEL_Z", 50.0, 5.0, 500.0, "cm/s/s", "Vertical acceleration limit of the position reference"),
    _f("WPNAV_RADIUS", 200.0, 5.0, 1000.0, "cm", "AUTO: a waypoint is reached within this distance"),
    _f("CIRCLE_RADIUS", 1000.0, 100.0, 100000.0, "cm", "AUTO: loiter-turns radius when the item gives none"),
    _i("PILOT_SPEED_UP", _I16, 100, 20, 500, "cm/s", "Ascent speed at full pilot throttle in depth-holding modes"),
    _i("PILOT_SPEED_DN", _I16, 0, 0, 500, "cm/s", "Descent speed at zero pilot throttle; 0 uses PILOT_SPEED_UP"),
    _i("PILOT_ACCEL_Z", _I16, 100, 20, 500, "cm/s/s", "Vertical acceleration of pilot depth changes"),
    _f("SURFACE_DEPTH", -10.0, -100.0, 0.0, "cm",
       "Depth reading at the surface, as ArduSub (an altitude: -10 = 10 cm deep); SURFACE mode target, "
       "shallowest target"),
    _i("ARMING_CHECK", _I32, int(ArmingCheck.ALL), 0, 2**31 - 1, "",
       "Pre-arm checks bitmask: 1:All, 16:State estimate (sim link), 32:Parameters, "
       "64:GCS heartbeat (SYSID_MYGCS), 8192:System (ESCs)"),
    _i("SCHED_LOOP_RATE", _I16, 100, 10, 1000, "Hz", "Control loop rate"),
)

_SR_DESC = "Stream rate of the {} group on GCS link {}"
_STREAM_DEFS = tuple(
    _i(g.param_name(n), _I16, g.default_hz, 0, 50, "Hz", _SR_DESC.format(g.suffix, n))
    for n in range(MAX_GCS_LINKS)
    for g in StreamGroup
)

_KD_AXES = (("X", "N s/m", "surge"), ("Y", "N s/m", "sway"), ("Z", "N s/m", "heave"),
            ("K", "N m s/rad", "roll"), ("M", "N m s/rad", "pitch"), ("N", "N m s/rad", "yaw"))

_UUV_DEFS = (
    _f("UUV_LAMBDA", 1.0, 0.01, 20.0, "1/s", "Position error gain lambda, K_P = lambda R^T(q_d) (eq. 35)"),
    _f("UUV_C", 1.0, 0.01, 20.0, "1/s", "Attitude error gain c (eq. 27-29)"),
    *(_f(f"UUV_KD_{a}", 1.0, 0.0, 100000.0, u, f"Velocity-error gain K_d, {w} (eq. 24, 46)") for a, u, w in _KD_AXES),
    _i("UUV_W", _I8, 0, 0, len(W_KINDS) - 1, "", "Attitude potential W(eta~), Table 1 row: " + W_CHOICES),
    _i("UUV_P", _I8, 1, 1, 10, "", "Exponent p of the W choices that have one (a whole number, Table 1)"),
    _i("UUV_ADAPT", _I8, 1, 0, 1, "", "Parameter adaptation (eq. 44-46): 0:Off, 1:On"),
    _i("UUV_ADAPT_GROUPS", _I32, DEFAULT_GROUPS, 0, (1 << len(ADAPT_GROUPS)) - 1, "",
       "Adapted parameter groups bitmask: " + GROUP_CHOICES),
    _f("UUV_ADAPT_BW", 0.5, 0.01, 10.0, "rad/s",
       "Adaptation bandwidth: Gamma of each parameter scaled to the vehicle (gnc/tuning.py), "
       "used while UUV_GAMMA is 0"),
    _f("UUV_GAMMA", 0.0, 0.0, 1000.0, "",
       "One absolute Gamma for every group (paper: 0.02); 0 scales it per parameter"),
    _f("UUV_GAMMA_M", 0.0, 0.0, 1000.0, "", "Gamma of the inertia group; 0 uses UUV_GAMMA"),
    _f("UUV_GAMMA_DL", 0.0, 0.0, 1000.0, "", "Gamma of the linear damping group; 0 uses UUV_GAMMA"),
    _f("UUV_GAMMA_DQ", 0.0, 0.0, 1000.0, "", "Gamma of the quadratic damping group; 0 uses UUV_GAMMA"),
    _f("UUV_GAMMA_G", 0.0, 0.0, 1000.0, "", "Gamma of the restoring group; 0 uses UUV_GAMMA"),
    _f("UUV_GAMMA_D", 0.0, 0.0, 1000.0, "", "Gamma of the disturbance group; 0 uses UUV_GAMMA"),
    _i("UUV_ADAPT_BOUND", _I8, 1, 0, 1, "",
       "Projection of theta^ onto the vehicle file's [adaptation] bounds: 0:Off, 1:On"),
    _f("UUV_ADAPT_DZ_V", 0.005, 0.0, 10.0, "m/s", "Adaptation dead zone on the linear velocity error s; 0: none"),
    _f("UUV_ADAPT_DZ_W", 0.005, 0.0, 10.0, "rad/s", "Adaptation dead zone on the angular velocity error s; 0: none"),
    _f("UUV_ADAPT_LEAK", 0.0, 0.0, 10.0, "1/s", "Adaptation leakage toward the nominal model (sigma-modification)"),
    _i("UUV_ADAPT_KEEP", _I8, 1, 0, 1, "", "theta^ at arming: 0:Reset to the nominal model, 1:Keep (bounded)"),
    _f("UUV_THR_LAG_S", 0.03, 0.0, 1.0, "s",
       "Rotor-lag compensation horizon (thrust reached after this time); 0: off"),
    _i("UUV_ALLOC_PRIO", _I8, 1, 0, 1, "",
       "Allocation beyond the thrusters' reach: 0:Scale the whole wrench, 1:Attitude, then depth, then horizontal"),
    _f("UUV_REF_POS_BW", 0.5, 0.01, 10.0, "rad/s", "Position reference model natural frequency"),
    _f("UUV_REF_POS_ZETA", 1.0, 0.1, 2.0, "", "Position reference model damping ratio"),
    _f("UUV_REF_ATT_BW", 0.5, 0.01, 10.0, "rad/s", "Attitude reference model natural frequency"),
    _f("UUV_REF_ATT_ZETA", 1.0, 0.1, 2.0, "", "Attitude reference model damping ratio"),
    _f("UUV_REF_ATT_RATE", 30.0, 1.0, 360.0, "deg/s", "Attitude reference angular rate limit"),
    _f("UUV_REF_ATT_ACC", 30.0, 1.0, 720.0, "deg/s/s", "Attitude reference angular acceleration limit"),
    _f("UUV_MAX_DEPTH", 100.0, 0.5, 11000.0, "m", "Deepest allowed target depth"),
    _f("UUV_HORIZ_LIMIT", 500.0, 1.0, 100000.0, "m", "Largest allowed horizontal target distance from home"),
    _f("UUV_TGT_TIMEOUT", 3.0, 0.1, 60.0, "s", "GUIDED target stream silence before holding the last target"),
    _f("UUV_SIM_TIMEOUT", 0.5, 0.02, 10.0, "s", "Sim-link state age that stops control and disarms"),
    _f("UUV_ESC_TIMEOUT", 0.5, 0.05, 10.0, "s", "ESC status silence before the thruster is marked failed"),
)

PARAM_DEFS: tuple[ParamDef, ...] = tuple(sorted(_ARDUSUB_DEFS + _STREAM_DEFS + _UUV_DEFS, key=lambda d: d.name))


def with_defaults(defs: tuple[ParamDef, ...], defaults: dict[str, float], *, origin: str) -> tuple[ParamDef, ...]:
    """defs with some defaults replaced (a vehicle's own), each checked against its definition.

    origin names where the defaults come from, for the ConfigError of an unknown name or a bad value.
    """
    by_name = {d.name: d for d in defs}
    for name in defaults:
        if name not in by_name:
            close = difflib.get_close_matches(name, by_name, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(f"{origin}: no parameter named {name}{hint}")
    out = []
    for d in defs:
        if d.name not in defaults:
            out.append(d)
            continue
        value = float(defaults[d.name])
        problem = d.check(value)
        if problem is not None:
            raise ConfigError(f"{origin}: {problem}")
        out.append(dataclasses.replace(d, default=d.coerce(value)))
    return tuple(out)


@dataclass(frozen=True)
class SetResult:
    """Outcome of ParamStore.set: value is the current (new or unchanged) value."""

    accepted: bool
    name: str
    value: Value
    reason: str | None = None


class ParamSnapshot:
    """Immutable view of every value at one moment (what the loop reads)."""

    __slots__ = ("_index", "_values")

    def __init__(self, index: dict[str, int], values: tuple[Value, ...]) -> None:
        self._index = index
        self._values = values

    def get(self, name: str) -> Value:
        try:
            return self._values[self._index[name]]
        except KeyError:
            raise KeyError(f"no parameter named {name!r}") from None

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ParamSnapshot) and self._values == other._values


Listener = Callable[[str, Value], None]


class ParamStore:
    """Typed parameter values with change listeners and an optional backing file."""

    def __init__(self, defs: tuple[ParamDef, ...] = PARAM_DEFS, path: Path | str | None = None) -> None:
        names = [d.name for d in defs]
        if len(set(names)) != len(names):
            raise ValueError("parameter names must be unique")
        self._defs = defs
        self._index = {d.name: i for i, d in enumerate(defs)}
        self._values: list[Value] = [d.default for d in defs]
        self._saved: list[Value] = list(self._values)  # what the file holds (persist=False changes stay out)
        self._listeners: list[Listener] = []
        self._foreign: dict[str, str] = {}
        self._dirty = False
        self._snapshot: ParamSnapshot | None = None
        self.path = Path(path) if path is not None else None
        if self.path is not None and self.path.exists():
            self._load(self.path)

    @property
    def count(self) -> int:
        return len(self._defs)

    @property
    def dirty(self) -> bool:
        """True when values changed since the last write."""
        return self._dirty

    @property
    def unknown_in_file(self) -> tuple[str, ...]:
        """Names in the file this version does not define (kept, not applied)."""
        return tuple(self._foreign)

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def definition(self, name: str) -> ParamDef:
        try:
            return self._defs[self._index[name]]
        except KeyError:
            raise KeyError(f"no parameter named {name!r}") from None

    def by_index(self, index: int) -> tuple[ParamDef, Value]:
        if not 0 <= index < len(self._defs):
            raise IndexError(f"parameter index {index} outside 0..{len(self._defs) - 1}")
        return self._defs[index], self._values[index]

    def get(self, name: str) -> Value:
        return self._values[self._index_or_raise(name)]

    def get_float(self, name: str) -> float:
        return float(self.get(name))

    def get_int(self, name: str) -> int:
        d = self.definition(name)
        if not d.type.is_integer:
            raise TypeError(f"{name} is REAL32; use get_float")
        return int(self.get(name))

    def snapshot(self) -> ParamSnapshot:
        if self._snapshot is None:
            self._snapshot = ParamSnapshot(self._index, tuple(self._values))
        return self._snapshot

    def add_listener(self, listener: Listener) -> None:
        """listener(name, value) runs after every accepted change."""
        self._listeners.append(listener)

    def set(self, name: str, value: float, *, persist: bool = True) -> SetResult:
        """Set a value if its definition allows it; never raises for a bad value.

        persist=False changes the live value only (the file keeps the saved one),
        as for stream rates requested by REQUEST_DATA_STREAM.
        """
        i = self._index.get(name)
        if i is None:
            return SetResult(False, name, math.nan, f"No parameter {name}")
        d = self._defs[i]
        try:
            value = float(value)
        except (TypeError, ValueError):
            return SetResult(False, name, self._values[i], f"{name}: value must be a number")
        problem = d.check(value)
        if problem is None:
            try:
                new = d.coerce(value)
            except OverflowError:
                problem = f"{name}: value too large for REAL32"
        if problem is not None:
            return SetResult(False, name, self._values[i], problem)
        if persist and new != self._saved[i]:
            self._saved[i] = new
            self._dirty = True
        if new != self._values[i]:
            self._values[i] = new
            self._snapshot = None
            for listener in self._listeners:
                listener(name, new)
        return SetResult(True, name, new)

    def flush(self) -> bool:
        """Write the file if values changed; True if it wrote. Call from a slow task."""
        if not self._dirty or self.path is None:
            return False
        self.save()
        return True

    def save(self) -> None:
        if self.path is None:
            raise ConfigError("this parameter store has no file to save to")
        atomic_write(self.path, self._encode())
        self._dirty = False

    def _index_or_raise(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no parameter named {name!r}") from None

    def _encode(self) -> bytes:
        lines = [FILE_HEADER]
        for d, v in zip(self._defs, self._saved):
            if v != d.default:
                lines.append(f"{d.name},{v!r}")
        lines.extend(f"{k},{v}" for k, v in sorted(self._foreign.items()))
        return with_crc_trailer(lines)

    def _load(self, path: Path) -> None:
        fix = f"fix or delete {path} to start with defaults"
        try:
            data = path.read_bytes()
        except OSError as ex:
            raise ConfigError(f"cannot read parameter file {path}: {ex}") from ex
        lines = checked_lines(data, path=path, what="parameter file", header=FILE_HEADER, fix=fix)
        for lineno, line in enumerate(lines, start=2):
            name, comma, raw = line.partition(",")
            if not comma or not name:
                raise ConfigError(f"{path}:{lineno}: expected NAME,VALUE, got {line!r}: {fix}")
            i = self._index.get(name)
            if i is None:
                self._foreign[name] = raw
                continue
            try:
                value = float(raw)
            except ValueError:
                raise ConfigError(f"{path}:{lineno}: {name} value {raw!r} is not a number: {fix}") from None
            problem = self._defs[i].check(value)
            if problem is not None:
                raise ConfigError(f"{path}:{lineno}: {problem}: {fix}")
            self._values[i] = self._saved[i] = self._defs[i].coerce(value)
        self._snapshot = None


@dataclass(frozen=True)
class ParamValueOut:
    """One PARAM_VALUE to send (value already cast to float, as MAVLink carries it)."""

    name: str
    value: float
    param_type: int
    count: int
    index: int


class ParamProtocol:
    """The MAVLink parameter protocol over a ParamStore, one list stream per link.

    A PARAM_REQUEST_LIST restarts the list for that link; :meth:`pending`
    hands out the next PARAM_VALUEs at most ``rate_hz`` per second (token
    bucket of ``burst``) so a list never floods the link or the loop.
    """

    def __init__(self, store: ParamStore, rate_hz: float = 200.0, burst: int = 20) -> None:
        if rate_hz <= 0 or burst < 1:
            raise ValueError(f"rate_hz must be > 0 and burst >= 1, got {rate_hz}, {burst}")
        self.store = store
        self.rate_hz = rate_hz
        self.burst = burst
        self._next: dict[int, int] = {}
        self._tokens: dict[int, float] = {}
        self._last_s: dict[int, float] = {}

    def value_of(self, index: int) -> ParamValueOut:
        d, v = self.store.by_index(index)
        return ParamValueOut(d.name, float(v), int(d.type), self.store.count, index)

    def request_list(self, link: int) -> None:
        self._next[link] = 0

    def listing(self, link: int) -> bool:
        return link in self._next

    def request_read(self, msg: ParamRequestRead) -> ParamValueOut | None:
        """The PARAM_VALUE answering a read, None for an unknown name or index (no reply, as ArduPilot)."""
        if msg.param_index == -1:
            i = self.store.index_of(msg.param_id)
        elif 0 <= msg.param_index < self.store.count:
            i = msg.param_index
        else:
            i = None
        return None if i is None else self.value_of(i)

    def set(self, msg: ParamSet) -> tuple[ParamValueOut | None, str | None]:
        """(PARAM_VALUE to broadcast, refusal text or None). Unknown names get no PARAM_VALUE."""
        result = self.store.set(msg.param_id, msg.value)
        i = self.store.index_of(msg.param_id)
        if i is None:
            return None, result.reason
        return self.value_of(i), result.reason

    def pending(self, link: int, now_s: float) -> list[ParamValueOut]:
        """The PARAM_VALUEs of the running list this link may send now."""
        start = self._next.get(link)
        if start is None:
            return []
        last = self._last_s.get(link)
        tokens = self._tokens.get(link, float(self.burst))
        if last is not None:
            tokens = min(float(self.burst), tokens + max(0.0, now_s - last) * self.rate_hz)
        self._last_s[link] = now_s
        n = min(int(tokens), self.store.count - start)
        out = [self.value_of(i) for i in range(start, start + n)]
        self._tokens[link] = tokens - n
        if start + n >= self.store.count:
            del self._next[link]
        else:
            self._next[link] = start + n
        return out
