"""Mission items as MISSION_ITEM_INT carries them, and ArduSub's rules for storing and running them (pure).

Two checks, at two moments, as on ArduPilot:

- :func:`upload_check` when an item arrives (AP_Mission::mavlink_int_to_mission_cmd):
  command 0 is MAV_MISSION_INVALID; an infinite param, or NaN where the command
  does not allow it (param4 of NAV_WAYPOINT and NAV_LAND), INVALID_PARAMn; an id
  AP_Mission does not store, UNSUPPORTED; for a location-carrying command a
  latitude or longitude out of range, INVALID_PARAM5_X / 6_Y, an altitude NaN
  or beyond 83 km, INVALID_PARAM7, a frame outside
  :data:`protocols.mission.LOCATION_FRAMES`, UNSUPPORTED_FRAME.
- :func:`nav_point` when AUTO starts the item (Sub::start_command): the
  location must be above-home, and not above the surface, else the item is
  skipped with ArduSub's words.

====================================  ===========================================================
frame of a location                   runs in AUTO when
====================================  ===========================================================
GLOBAL_RELATIVE_ALT(_INT) (3, 6)      alt <= 0 (home is the surface; alt -5 is 5 m deep), else
                                      "BAD NAV ALT <alt>"
GLOBAL(_INT), MISSION (0, 5, 2)       never: "BAD NAV AltFrame 0" (ArduSub runs only above-home
                                      altitudes; 0 is Location::AltFrame::ABSOLUTE)
LOCAL_NED (1)                         z >= 0 (z is the depth), else "BAD NAV ALT"; beyond ArduSub,
                                      which refuses local frames at upload
====================================  ===========================================================

As ArduSub: latitude and longitude both 0 mean the current position, altitude
0 the current depth (so a point at the surface is reached with NAV_LAND). The
point must also lie within the target limits (UUV_MAX_DEPTH, UUV_HORIZ_LIMIT).
ArduSub applies the altitude rules to the location field of every command,
whatever the command keeps there; here they apply to the commands that carry
a location.

Symbols
=======
=========  ==============================================  ======  ===========
symbol     meaning                                         unit    frame
=========  ==============================================  ======  ===========
x, y       latitude, longitude * 1e7 (global frames) or    -, -    WGS-84,
           north, east * 1e4 (LOCAL_NED)                   m*1e4   local NED
z          altitude above home (relative), AMSL (global)   m       -
           or down (LOCAL_NED)
p          north, east, depth of a mission point           m       local NED
=========  ==============================================  ======  ===========
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

from protocols.ardusub import GLOBAL_AMSL_FRAMES, GLOBAL_RELATIVE_FRAMES, Frame
from protocols.mission import (
    FRAME_MISSION,
    LAT_LIMIT_E7,
    LOCAL_M_E4,
    LOCATION_ALT_MAX_M,
    LOCATION_COMMANDS,
    LOCATION_FRAMES,
    LON_LIMIT_E7,
    STORABLE_COMMANDS,
    MissionCmd,
    MissionResult,
    MissionType,
)
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local, local_to_global
from uuv_autopilot.targets import TargetLimits

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
UINT16_MAX = 65535
# commands whose param4 (yaw) may be NaN (AP_Mission::sanity_check_params)
PARAM4_MAY_BE_NAN = frozenset({MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LAND, 22, 84, 85})
_INVALID_PARAM = (MissionResult.INVALID_PARAM1, MissionResult.INVALID_PARAM2, MissionResult.INVALID_PARAM3,
                  MissionResult.INVALID_PARAM4)


def _float32(name: str, value: float) -> float:
    try:
        return struct.unpack("<f", struct.pack("<f", float(value)))[0]
    except (OverflowError, TypeError, ValueError):
        raise ValueError(f"mission item {name} {value!r} is not a float32 number") from None


def _int_in(name: str, value: int, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"mission item {name} must be an integer in {lo}..{hi}, got {value!r}")
    return value


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it; params and z are kept as float32 (as on the wire)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = int(MissionType.MISSION)

    def __post_init__(self) -> None:
        _int_in("seq", self.seq, 0, UINT16_MAX)
        _int_in("frame", self.frame, 0, 255)
        _int_in("command", self.command, 0, UINT16_MAX)
        _int_in("current", self.current, 0, 255)
        _int_in("autocontinue", self.autocontinue, 0, 255)
        _int_in("x", self.x, INT32_MIN, INT32_MAX)
        _int_in("y", self.y, INT32_MIN, INT32_MAX)
        _int_in("mission_type", self.mission_type, 0, 255)
        for name in ("param1", "param2", "param3", "param4", "z"):
            object.__setattr__(self, name, _float32(name, getattr(self, name)))

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)


@dataclass(frozen=True)
class Mission:
    """The stored mission: items[i].seq == i, items[0] is home as uploaded (ArduPilot's layout)."""

    items: tuple[MissionItem, ...] = ()

    def __post_init__(self) -> None:
        for i, item in enumerate(self.items):
            if item.seq != i:
                raise ValueError(f"mission item {i} has seq {item.seq}; items must be numbered 0, 1, 2, ...")

    @property
    def count(self) -> int:
        """MISSION_COUNT.count: home included."""
        return len(self.items)

    @property
    def present(self) -> bool:
        """True when there is something after home to fly (ArduPilot's AP_Mission::present)."""
        return len(self.items) > 1

    @property
    def opaque_id(self) -> int:
        """MISSION_ACK / MISSION_COUNT opaque_id: a CRC-32 of the items after home, 0 for no mission.

        Home is left out because it moves with the vehicle (DO_SET_HOME, a new
        origin) without the plan changing. A plan whose CRC is 0 is given
        0xFFFFFFFF, since 0 means "no plan" (ArduPilot does the same).
        """
        if not self.present:
            return 0
        crc = 0
        for it in self.items[1:]:
            crc = zlib.crc32(struct.pack("<BHBffffiif", it.frame, it.command, it.autocontinue, *it.params,
                                         it.x, it.y, it.z), crc)
        return crc if crc != 0 else 0xFFFFFFFF


def upload_check(item: MissionItem) -> MissionResult:
    """MAV_MISSION_ACCEPTED if the item may be stored, else the MAV_MISSION_RESULT that says why not."""
    if item.command == 0:
        return MissionResult.INVALID
    for i, value in enumerate(item.params):
        if math.isinf(value) or (math.isnan(value) and not (i == 3 and item.command in PARAM4_MAY_BE_NAN)):
            return _INVALID_PARAM[i]
    if item.command not in STORABLE_COMMANDS:
        return MissionResult.UNSUPPORTED
    if item.command in LOCATION_COMMANDS:
        if item.frame not in LOCATION_FRAMES:
            return MissionResult.UNSUPPORTED_FRAME
        if item.frame != Frame.LOCAL_NED:
            if not -LAT_LIMIT_E7 <= item.x <= LAT_LIMIT_E7:
                return MissionResult.INVALID_PARAM5_X
            if not -LON_LIMIT_E7 <= item.y <= LON_LIMIT_E7:
                return MissionResult.INVALID_PARAM6_Y
        if math.isnan(item.z) or abs(item.z) >= LOCATION_ALT_MAX_M:
            return MissionResult.INVALID_PARAM7
    return MissionResult.ACCEPTED


@dataclass(frozen=True)
class NavPoint:
    """A mission point in local NED; None = keep the current value of that coordinate (ArduSub's zeros)."""

    north_m: float | None
    east_m: float | None
    depth_m: float | None

    def resolved(self, current_ned_m: tuple[float, float, float]) -> tuple[float, float, float]:
        """The point with the current position filled in where the item left a coordinate out."""
        n, e, d = current_ned_m
        return (n if self.north_m is None else self.north_m, e if self.east_m is None else self.east_m,
                d if self.depth_m is None else self.depth_m)


@dataclass(frozen=True)
class Skipped:
    """Why an item cannot run; reason fits one STATUSTEXT and says what would be right."""

    reason: str


def _limit_problem(p: NavPoint, limits: TargetLimits) -> str | None:
    if p.depth_m is not None and p.depth_m > limits.max_depth_m:
        return f"Target depth {p.depth_m:.1f} m below max {limits.max_depth_m:.1f}"
    if p.north_m is not None:
        r = math.hypot(p.north_m - limits.center_ne_m[0], p.east_m - limits.center_ne_m[1])
        if r > limits.max_horizontal_m:
            return f"Target {r:.0f} m out, limit {limits.max_horizontal_m:.0f} m"
    return None


def nav_point(item: MissionItem, origin: GlobalOrigin | None, limits: TargetLimits) -> NavPoint | Skipped:
    """The local NED point of a location-carrying item, or why ArduSub would not start it (module docstring)."""
    frame = item.frame
    if frame == Frame.LOCAL_NED:
        if item.z < 0.0:
            return Skipped(f"BAD NAV ALT {item.z:.2f}: LOCAL_NED z is depth, >= 0")
        point = NavPoint(item.x / LOCAL_M_E4, item.y / LOCAL_M_E4, float(item.z))
    elif frame in GLOBAL_RELATIVE_FRAMES:
        if item.z > 0.0:
            return Skipped(f"BAD NAV ALT {item.z:.2f}: alt must be <= 0 (below home)")
        horizontal = None
        if item.x != 0 or item.y != 0:
            if origin is None:
                return Skipped("No global origin: send SET_GPS_GLOBAL_ORIGIN")
            horizontal = global_to_local(origin, item.x / 1e7, item.y / 1e7, origin.alt_m)[:2]
        depth = None if item.z == 0.0 else -float(item.z)
        point = NavPoint(None if horizontal is None else horizontal[0],
                         None if horizontal is None else horizontal[1], depth)
    elif frame in GLOBAL_AMSL_FRAMES or frame == FRAME_MISSION:
        return Skipped("BAD NAV AltFrame 0: use GLOBAL_RELATIVE_ALT_INT")
    else:
        return Skipped(f"BAD NAV frame {frame}: use GLOBAL_RELATIVE_ALT_INT")
    problem = _limit_problem(point, limits)
    return Skipped(problem) if problem else point


def home_item(origin: GlobalOrigin | None, home_ned_m: tuple[float, float, float]) -> MissionItem:
    """Seq 0 as a download gives it: home as a NAV_WAYPOINT in GLOBAL (AMSL), zeros while there is no origin.

    ArduPilot answers seq 0 with its current home this way (AP_Mission::read_cmd_from_storage).
    """
    if origin is None:
        return MissionItem(0, int(Frame.GLOBAL), int(MissionCmd.NAV_WAYPOINT))
    lat, lon, alt = local_to_global(origin, *home_ned_m)
    return MissionItem(0, int(Frame.GLOBAL), int(MissionCmd.NAV_WAYPOINT), x=round(lat * 1e7), y=round(lon * 1e7),
                       z=alt)
