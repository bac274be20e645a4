"""The path a mission asks for, as the autopilot plans it: AUTO's own carrot, flown by a vehicle that is always on it.

:func:`planned_path` runs :class:`uuv_autopilot.modes.auto.AutoMode` (the
same code the autopilot flies, DO_JUMP, splines, circles and the surface
ascent included) with the pose set to the carrot every step, from a start
point, and records the carrot: the path the vehicle is asked to follow, and
where each navigation item was reached. Speeds only set the time along it,
not its shape, so the settings are the autopilot's defaults unless given.
The run ends when the mission is complete, after ``max_s`` of mission time,
or when the carrot has stood still for ``still_s`` (a NAV_LOITER_UNLIM, or a
long hold or delay: the path goes nowhere after that).
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass

import numpy as np

from protocols.ardusub import Mode
from protocols.home import DEFAULT_HOME, parse_home
from protocols.mission import MissionState, is_nav_command
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.gnc.vec import Vec3
from uuv_autopilot.mission.items import Mission
from uuv_autopilot.mission.tasks import AutoSettings
from uuv_autopilot.modes import AutoMode, MissionPlan, ModeInput, ModeSettings, Pose, create_mode
from uuv_autopilot.modes.auto import ItemReached
from uuv_autopilot.targets import TargetLimits

STEP_S = 0.1
ZERO6 = (0.0,) * 6


@dataclass(frozen=True)
class PlannedPath:
    """The carrot's positions (N x 3, NED m) and, per navigation item reached, its seq and where."""

    points_m: np.ndarray
    reached: tuple[tuple[int, Vec3], ...]
    complete: bool


def origin_from_command(command: str) -> GlobalOrigin:
    """The global origin of a run from a process's command line (its --home), else the stack's default home."""
    words = shlex.split(command) if command else []
    home = DEFAULT_HOME
    for i, word in enumerate(words[:-1]):
        if word == "--home":
            home = parse_home(words[i + 1])
    return GlobalOrigin(home.lat_deg, home.lon_deg, home.alt_m)


def planned_path(mission: Mission, origin: GlobalOrigin, start_ned_m: Vec3, start_heading_rad: float = 0.0, *,
                 settings: ModeSettings | None = None, auto: AutoSettings | None = None, max_s: float = 7200.0,
                 still_s: float = 60.0) -> PlannedPath:
    """The carrot path of mission from start_ned_m (module docstring); empty when AUTO would refuse the mission."""
    settings = settings or ModeSettings(max_wrench=ZERO6)
    limits = TargetLimits(max_depth_m=math.inf, max_horizontal_m=math.inf, min_depth_m=settings.surface_depth_m)
    mode = create_mode(Mode.AUTO, settings, MissionPlan(mission, origin, limits, settings=auto or AutoSettings()))
    if not isinstance(mode, AutoMode):
        return PlannedPath(np.zeros((0, 3)), (), False)
    start: Vec3 = (float(start_ned_m[0]), float(start_ned_m[1]), float(start_ned_m[2]))
    pose = Pose(start, from_euler(0.0, 0.0, start_heading_rad), ZERO6)
    mode.enter(pose)
    nav = frozenset(it.seq for it in mission.items if is_nav_command(it.command))
    points: list[Vec3] = [start]
    reached: list[tuple[int, Vec3]] = []
    still = 0.0
    for _ in range(int(max_s / STEP_S)):
        command = mode.update(ModeInput(STEP_S, pose))
        x_t = command.setpoint.position.x_t
        q_t = command.setpoint.attitude.q_t
        still = still + STEP_S if math.dist(x_t, points[-1]) < 1e-9 else 0.0
        pose = Pose(x_t, (q_t[0], q_t[1], q_t[2], q_t[3]), ZERO6)
        if still == 0.0:
            points.append(x_t)
        for event in mode.take_events():
            if isinstance(event, ItemReached) and event.seq in nav:
                reached.append((event.seq, x_t))
        if mode.state is MissionState.COMPLETE or still >= still_s:
            break
    return PlannedPath(np.array(points), tuple(reached), mode.state is MissionState.COMPLETE)

