"""What every flight mode shares: its inputs, its command to the controller, the pilot scaling.

A mode is a small object with a target of its own. The loop calls
:meth:`FlightMode.enter` once when the mode is selected (or the vehicle is
armed in it) and :meth:`FlightMode.update` once per control period; update
returns a :class:`ModeCommand`: the controller's :class:`Setpoint` plus which
parts of the reference simply follow the measured state.

Free axes. Where a mode leaves an axis to the pilot (a body force straight
from the stick), the reference of that axis is set to the measured position
and velocity every period (:func:`follow_measurement`). Then x~ = 0 and
s = nu - nu_r = 0 there, so the law neither fights the pilot nor lets the
adaptation learn from forces it did not choose (eq. 46: theta^_dot is driven
by Phi^T s only).

Symbols
=======
=============  ===========================================  ======  =========
symbol         meaning                                      unit    frame
=============  ===========================================  ======  =========
x, q, nu       measured position, attitude, velocity        m,-,SI  NED, body
x_t, q_t       the mode's target pose                       m, -    NED
v_t, omega_t   target velocity, target body rate            m/s     NED, T
psi            heading (zyx yaw)                            rad     NED
dt_s           control period                               s       -
=============  ===========================================  ======  =========
"""

from __future__ import annotations

import abc
import dataclasses
import math
from dataclasses import dataclass

from protocols.ardusub import Mode
from uuv_autopilot.gnc.attitude import from_euler, integrate, quat_mul, rotate, rotate_inverse, to_euler
from uuv_autopilot.gnc.controller import NO_OVERRIDE, ControllerState, Setpoint
from uuv_autopilot.gnc.reference_attitude import AttitudeReferenceState, AttitudeTarget
from uuv_autopilot.gnc.reference_position import PositionReferenceState, PositionTarget
from uuv_autopilot.gnc.vec import Quat, Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)
ALL_FREE = (True, True, True)
NONE_FREE = (False, False, False)
HORIZONTAL_FREE = (True, True, False)

# |stick| below this is neutral (ArduSub's THR_DZ and friends: a centred stick rests slightly off zero)
STICK_DEADBAND = 0.05


@dataclass(frozen=True)
class Pose:
    """The measured state the mode sees (from the sim link)."""

    position_ned_m: Vec3
    q: Quat
    nu: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class PilotInput:
    """MANUAL_CONTROL axes in -1..1, neutral 0 (see mavlink_messages.ManualControl).

    forward: +x body; lateral: +y body (right); throttle: +1 = up; yaw: +1 = clockwise.
    """

    forward: float = 0.0
    lateral: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0


NEUTRAL = PilotInput()


@dataclass(frozen=True)
class ModeSettings:
    """What the modes read from the parameters and the vehicle.

    max_wrench: per axis [X Y Z K M N], the largest force/moment the thrusters
    make alone on that axis (N, N m), which full stick maps to.
    """

    max_wrench: tuple[float, float, float, float, float, float]
    horizontal_speed_ms: float = 1.0  # WPNAV_SPEED
    pilot_speed_up_ms: float = 1.0  # PILOT_SPEED_UP
    pilot_speed_down_ms: float = 1.0  # PILOT_SPEED_DN (0 there = PILOT_SPEED_UP)
    yaw_rate_rads: float = math.radians(30.0)  # full yaw stick
    yaw_accel_rads2: float = math.radians(30.0)  # UUV_REF_ATT_ACC: AUTO's CONDITION_YAW turns start and stop at it
    surface_depth_m: float = 0.1  # -SURFACE_DEPTH (NED depth of the surfaced vehicle)
    surface_speed_ms: float = 0.5  # WPNAV_SPEED_UP
    max_depth_m: float = 100.0  # UUV_MAX_DEPTH

    def __post_init__(self) -> None:
        if len(self.max_wrench) != 6 or not all(math.isfinite(v) and v >= 0.0 for v in self.max_wrench):
            raise ValueError(f"max_wrench must be 6 finite values >= 0 (N, N m), got {self.max_wrench!r}")


@dataclass(frozen=True)
class ModeInput:
    """Everything a mode may look at in one control period."""

    dt_s: float
    pose: Pose
    pilot: PilotInput = NEUTRAL


@dataclass(frozen=True)
class ModeCommand:
    """A mode's answer for one period: the setpoint and the reference axes that follow the measurement.

    free_position: per NED axis, True = x_d, v_d := measured (the pilot owns it);
    free_attitude: q_d, omega_d := measured.
    """

    setpoint: Setpoint
    free_position: tuple[bool, bool, bool] = NONE_FREE
    free_attitude: bool = False


@dataclass(frozen=True)
class Refusal:
    """Why a mode cannot be selected (one STATUSTEXT); known: it is an ArduSub mode, just not built."""

    reason: str
    known: bool = True


class FlightMode(abc.ABC):
    """Base of the modes: a number, a target, enter() and update()."""

    number: Mode
    uses_pilot_input: bool = False

    def __init__(self, settings: ModeSettings) -> None:
        self.settings = settings

    @abc.abstractmethod
    def enter(self, pose: Pose) -> None:
        """Start the mode at the measured pose."""

    @abc.abstractmethod
    def update(self, inputs: ModeInput) -> ModeCommand:
        """The command for this period; called once per control period after enter()."""

    @property
    def name(self) -> str:
        return self.number.name


def deadband(x: float, width: float = STICK_DEADBAND) -> float:
    """x with |x| <= width mapped to 0 and the rest rescaled so that +-1 stays +-1."""
    if abs(x) <= width:
        return 0.0
    return math.copysign((abs(x) - width) / (1.0 - width), x)


def heading(q: Quat) -> float:
    return to_euler(q)[2]


def level(q: Quat) -> Quat:
    """The attitude with the heading of q and zero roll and pitch."""
    return from_euler(0.0, 0.0, heading(q))


def yawed(q: Quat, angle_rad: float) -> Quat:
    """q turned by angle_rad about the NED down axis (a heading change)."""
    h = 0.5 * angle_rad
    return quat_mul((math.cos(h), 0.0, 0.0, math.sin(h)), q)


def ned_yaw_rate_in_target_frame(q_t: Quat, rate_rads: float) -> Vec3:
    """omega_t (T frame) of a turn about NED down at rate_rads."""
    return rotate_inverse(q_t, (0.0, 0.0, rate_rads))


def heading_rotate(psi: float, forward: float, lateral: float) -> tuple[float, float]:
    """(north, east) of a (forward, right) vector at heading psi."""
    c, s = math.cos(psi), math.sin(psi)
    return c * forward - s * lateral, s * forward + c * lateral


def pilot_climb_rate_ms(settings: ModeSettings, throttle: float) -> float:
    """Depth rate (m/s, + = deeper) of the throttle stick in depth-holding modes (PILOT_SPEED_UP/DN)."""
    t = deadband(throttle)
    if t >= 0.0:
        return -t * settings.pilot_speed_up_ms
    down = settings.pilot_speed_down_ms if settings.pilot_speed_down_ms > 0.0 else settings.pilot_speed_up_ms
    return -t * down


def clamp_depth(settings: ModeSettings, depth_m: float) -> float:
    return min(settings.max_depth_m, max(settings.surface_depth_m, depth_m))


def pilot_force(settings: ModeSettings, pilot: PilotInput) -> tuple[float, float, float]:
    """Body forces (X, Y, Z) of the translation sticks; throttle up = -Z (FRD)."""
    w = settings.max_wrench
    return (deadband(pilot.forward) * w[0], deadband(pilot.lateral) * w[1], -deadband(pilot.throttle) * w[2])


def pilot_yaw_moment(settings: ModeSettings, pilot: PilotInput) -> float:
    return deadband(pilot.yaw) * settings.max_wrench[5]


def hold_setpoint(position_ned_m: Vec3, q: Quat, override=NO_OVERRIDE) -> Setpoint:
    return Setpoint(PositionTarget(tuple(position_ned_m)), AttitudeTarget(tuple(q)), override)


def follow_measurement(state: ControllerState, command: ModeCommand, pose: Pose) -> ControllerState:
    """The controller state with the free axes' references set to the measured state (module docstring)."""
    free = command.free_position
    pr, ar = state.position_ref, state.attitude_ref
    if free != NONE_FREE:
        x = pose.position_ned_m
        v = rotate(pose.q, pose.nu[:3])
        pr = PositionReferenceState(
            tuple(x[i] if free[i] else pr.x_d[i] for i in range(3)),
            tuple(v[i] if free[i] else pr.v_d[i] for i in range(3)),
            tuple(0.0 if free[i] else pr.a_d[i] for i in range(3)),
        )
    if command.free_attitude:
        # q_d = q makes q~ the identity, so the D-frame rate equals the body rate
        ar = AttitudeReferenceState(tuple(pose.q), tuple(pose.nu[3:]), ZERO3)
    if pr is state.position_ref and ar is state.attitude_ref:
        return state
    return dataclasses.replace(state, position_ref=pr, attitude_ref=ar)


@dataclass
class TargetPose:
    """A moving target pose the modes integrate: x_t with v_t, a_t; q_t with omega_t, omega_t_dot (T frame).

    follow_position / follow_attitude: the target is a sample of a trajectory the ground station
    planned, which the reference models take as given (gnc.reference_position, reference_attitude).
    """

    x_t: Vec3
    q_t: Quat
    v_t: Vec3 = ZERO3
    a_t: Vec3 = ZERO3
    omega_t: Vec3 = ZERO3
    omega_t_dot: Vec3 = ZERO3
    omega_t_ddot: Vec3 = ZERO3  # the angular jerk a trajectory's samples show
    j_t: Vec3 = ZERO3  # the jerk a trajectory's samples show
    follow_position: bool = False
    follow_attitude: bool = False

    def setpoint(self, override=NO_OVERRIDE) -> Setpoint:
        return Setpoint(
            PositionTarget(self.x_t, self.v_t, self.a_t, self.follow_position),
            AttitudeTarget(self.q_t, self.omega_t, self.omega_t_dot, self.follow_attitude),
            override,
        )

    @property
    def moves(self) -> bool:
        """The target moves on by itself: a velocity, acceleration or rate, or a trajectory being followed."""
        motion = (self.v_t, self.a_t, self.j_t, self.omega_t, self.omega_t_dot, self.omega_t_ddot)
        return self.follow_position or self.follow_attitude or any(c != 0.0 for v in motion for c in v)

    def advance(self, dt_s: float) -> None:
        """Move the target one period along its own velocity, acceleration, rate and angular acceleration."""
        self.advance_position(dt_s)
        self.advance_attitude(dt_s)

    def advance_position(self, dt_s: float) -> None:
        x, v, a, j = self.x_t, self.v_t, self.a_t, self.j_t
        if j != ZERO3:
            h2, h3 = dt_s * dt_s / 2.0, dt_s * dt_s * dt_s / 6.0
            self.x_t = tuple(x[i] + dt_s * v[i] + h2 * a[i] + h3 * j[i] for i in range(3))
            self.v_t = tuple(v[i] + dt_s * a[i] + h2 * j[i] for i in range(3))
            self.a_t = tuple(a[i] + dt_s * j[i] for i in range(3))
        elif v != ZERO3 or a != ZERO3:
            self.x_t = tuple(x[i] + dt_s * (v[i] + 0.5 * dt_s * a[i]) for i in range(3))
            self.v_t = tuple(v[i] + dt_s * a[i] for i in range(3))

    def advance_attitude(self, dt_s: float) -> None:
        w, wd, wdd = self.omega_t, self.omega_t_dot, self.omega_t_ddot
        if wdd != ZERO3:
            h, h2 = dt_s, dt_s * dt_s
            # the rate at mid-step (a fourth-order step while the rate keeps its direction)
            mid = tuple(w[i] + 0.5 * h * wd[i] + 0.125 * h2 * wdd[i] for i in range(3))
            self.q_t = integrate(self.q_t, mid, dt_s)
            self.omega_t = tuple(w[i] + h * wd[i] + 0.5 * h2 * wdd[i] for i in range(3))
            self.omega_t_dot = tuple(wd[i] + h * wdd[i] for i in range(3))
        elif wd != ZERO3:
            # the rate at mid-step over the step: exact while the rate keeps its direction
            self.q_t = integrate(self.q_t, tuple(w[i] + 0.5 * dt_s * wd[i] for i in range(3)), dt_s)
            self.omega_t = tuple(w[i] + dt_s * wd[i] for i in range(3))
        elif w != ZERO3:
            self.q_t = integrate(self.q_t, w, dt_s)


def override_axes(*, X=None, Y=None, Z=None, K=None, M=None, N=None) -> tuple[float | None, ...]:
    """A wrench_override with the given axes set (N, N m, body) and the rest left to the law."""
    return (X, Y, Z, K, M, N)


def producible_wrench(allocator, *, probe: float = 1e6) -> tuple[float, float, float, float, float, float]:
    """Per axis, the largest force/moment the thrusters make on that axis alone, both signs (min of the two).

    Setup code: asks the allocator for a huge pure-axis demand, which it scales
    down to what the thrusters can make in that direction.
    """
    out = []
    for j in range(6):
        reach = []
        for sign in (1.0, -1.0):
            tau = [0.0] * 6
            tau[j] = sign * probe
            reach.append(abs(allocator.allocate(tau).tau_achieved[j]))
        out.append(min(reach))
    return tuple(out)
