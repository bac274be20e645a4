"""Scripted ground-station scenarios: pure target descriptions and a runner that flies them in GUIDED.

A :class:`Scenario` is a description: a pure function of scenario time ->
:class:`TrajectorySample` (position, velocity and acceleration feed-forward, attitude
quaternion and body-rate feed-forward), its duration, stream rate and the
tolerances that say "at the start pose". Samples live in the scenario frame
S: origin at the start position (start depth settable), axes the start
heading (level), so every scenario is relative to where the vehicle starts;
:class:`StartPose` maps S to NED.

Scenarios (``uuv-gcs run --list`` prints the options):

- ``paper``: section 4 of the paper. x_d = a third-order filtered square wave
  (:func:`tools.square_wave.paper_position_target_m`, the filter
  :class:`uuv_autopilot.gnc.reference_position.PositionReference` run here, in the
  ground station) gives position, velocity and acceleration; q_d and the
  body rate omega_d = alpha_d' n_d come from the paper's angle-axis generator
  (:class:`uuv_autopilot.gnc.reference_attitude.AngleAxisReference` about
  PAPER_AXIS). Sampled on the stream grid k / rate_hz and held in between
  (exactly what is sent); the same discretisation as ``uuv-paper`` with
  dt = 1 / rate_hz. Before the run it lifts the autopilot's reference-model
  limits (:data:`PAPER_PARAMETERS`) so that its own filter passes this
  trajectory through.
- ``steps``: a step out and back in north, east, down, yaw, roll and pitch,
  one after another, each held hold_s. No feed-forward: the autopilot's own
  reference model shapes the steps.
- ``roll180``: a smooth (quintic) roll about the body x axis to upside down,
  held, and back, with the roll-rate feed-forward.
- ``lawnmower``: a survey at constant depth: legs of leg_m along the start
  heading, spaced spacing_m to the right, joined by half circles; constant
  speed with smooth speed ramps at both ends; heading along the path with its
  yaw-rate feed-forward, centripetal acceleration fed forward in the turns.

Runner (:func:`run`): waits for telemetry, asks for LOCAL_POSITION_NED and
ATTITUDE_QUATERNION at a rate matching the stream, arms, switches to GUIDED,
brings the vehicle to the start pose, then streams SET_POSITION_TARGET_LOCAL_NED
(position + velocity + acceleration) and SET_ATTITUDE_TARGET (quaternion +
body rates) at rate_hz of vehicle time: ticks are paced on the vehicle's
clock (time_boot_ms of its telemetry), never the wall clock, so the same run
works against a real-time and a lockstep stack. A tick the ground station
was too slow for is skipped (counted), never sent late twice. Every tick is a
CSV row: what was sent, the vehicle's last LOCAL_POSITION_NED and
ATTITUDE_QUATERNION, the setpoint at those samples' times and the errors
(format below; :func:`read_scenario_log`, ``uuv-plot``).

Symbols
=======
=============  ============================================  ======  ==========
symbol         meaning                                       unit    frame
=============  ============================================  ======  ==========
t              scenario time (vehicle time since the start)  s       -
p, v, a        setpoint position, velocity, acceleration     m, m/s  S or NED
q              setpoint attitude                             -       body -> S
omega          setpoint body rate (feed-forward)             rad/s   body (FRD)
psi0           start heading                                 rad     NED
alpha_d        paper's filtered angle about n_d              rad     -
phi            roll angle of roll180                         rad     body x
s              path length along the lawnmower path          m       -
kappa          signed path curvature (+ = turning right)     1/m     -
=============  ============================================  ======  ==========

CSV format (version 1): ``# uuv-gcs scenario log v1``, ``# key: value``
metadata lines, a header, one row per tick. Columns: ``time_s`` (tick time),
``vehicle_time_s`` (vehicle time since the start when sent), ``tgt_*`` the
sent setpoint in NED (n e d m, vn ve vd m/s, an ae ad m/s^2, q_w..q_z,
p q r rad/s), ``pos_time_s pos_n_m pos_e_m pos_d_m`` and
``att_time_s q_w q_x q_y q_z`` the vehicle's last reports (scenario time),
``ref_n_m ref_e_m ref_d_m`` and ``ref_q_w..ref_q_z`` the setpoint at those
times, ``err_n_m err_e_m err_d_m err_pos_m`` and ``err_angle_deg``.
"""

from __future__ import annotations

import inspect
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TextIO

from protocols.ardusub import Frame, Mode, MsgId, local_frame_position, local_frame_vector
from protocols.errors import UuvError
from tools.square_wave import PAPER_AXIS, PAPER_PERIOD_S, paper_angle_target_rad, paper_position_target_m
from uuv_autopilot.csv_log import CsvTable, read_commented_csv, starts_with
from uuv_autopilot.gnc.attitude import error_angle, error_quaternion, from_axis_angle, from_euler, quat_mul, to_euler
from uuv_autopilot.gnc.reference_attitude import AngleAxisReference
from uuv_autopilot.gnc.reference_position import PositionReference, PositionTarget

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)

MAGIC = "# uuv-gcs scenario log v1"
MIN_DEPTH_M = 0.2  # a setpoint shallower than this is refused: the vehicle must stay below the surface


class ScenarioError(UuvError):
    """The vehicle refused a step of the scenario or did not reach its start pose."""


@dataclass(frozen=True)
class TrajectorySample:
    """Where the vehicle should be at one instant, with its feed-forward (scenario frame S or NED)."""

    position_m: Vec3
    velocity_ms: Vec3
    accel_ms2: Vec3
    q: Quat
    body_rates_rads: Vec3


@dataclass(frozen=True)
class Scenario:
    """A pure description: sample(t) for 0 <= t <= duration_s, streamed at rate_hz."""

    name: str
    description: str
    duration_s: float
    rate_hz: float
    sample: Callable[[float], TrajectorySample]
    position_tolerance_m: float = 0.3
    attitude_tolerance_deg: float = 5.0
    cycle_s: float | None = None
    options: tuple[tuple[str, str], ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()  # set on the vehicle before the run (e.g. lifted limits)

    def times(self) -> tuple[float, ...]:
        """The stream grid k / rate_hz, 0 .. duration_s."""
        n = int(math.floor(self.duration_s * self.rate_hz + 1e-9))
        return tuple(k / self.rate_hz for k in range(n + 1))


@dataclass(frozen=True)
class StartPose:
    """Origin and heading of the scenario frame S in NED."""

    position_ned_m: Vec3
    yaw_rad: float

    def apply(self, sp: TrajectorySample) -> TrajectorySample:
        """sp (frame S) in NED: S is MAV_FRAME_BODY_NED at the start pose, and q = q_z(psi0) q_S."""
        def ned(v: Vec3) -> Vec3:
            return local_frame_vector(Frame.BODY_NED, v, self.yaw_rad)

        return TrajectorySample(local_frame_position(Frame.BODY_NED, sp.position_m, self.position_ned_m, self.yaw_rad),
                        ned(sp.velocity_ms), ned(sp.accel_ms2), quat_mul(from_euler(0.0, 0.0, self.yaw_rad), sp.q),
                        sp.body_rates_rads)


def _check_positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _grid_lookup(rate_hz: float, table: Sequence[TrajectorySample]) -> Callable[[float], TrajectorySample]:
    """sample(t) = the sample at the last grid point k / rate_hz <= t (clamped to the table)."""
    last = len(table) - 1

    def sample(t_s: float) -> TrajectorySample:
        k = int(math.floor(t_s * rate_hz + 1e-9))
        return table[0 if k < 0 else (last if k > last else k)]

    return sample


# -- paper ---------------------------------------------------------------------------------------------------


# The ground station's filter is the reference of the study: lift the autopilot's reference-model limits
# (ArduSub units: cm/s, cm/s^2, deg/s, deg/s^2) above what the 5 m / 120 degree waves need (peak per axis
# 0.27 and 0.23 of the step per s and s^2 at 1 rad/s) and make its own filter fast, so it passes the
# fed-forward trajectory through instead of adding a second one.
PAPER_PARAMETERS: tuple[tuple[str, float], ...] = (
    ("WPNAV_SPEED", 300.0), ("WPNAV_SPEED_UP", 300.0), ("WPNAV_SPEED_DN", 300.0),
    ("WPNAV_ACCEL", 300.0), ("WPNAV_ACCEL_Z", 300.0),
    ("UUV_REF_ATT_RATE", 90.0), ("UUV_REF_ATT_ACC", 90.0), ("UUV_REF_POS_BW", 2.0), ("UUV_REF_ATT_BW", 2.0),
)


def paper(*, rate_hz: float = 10.0, duration_s: float = 200.0, bandwidth_rads: float = 1.0,
          high_m: float = 5.0, direction: tuple[float, float, float] = (1.0, 1.0, 1.0),
          angle_deg: float = 120.0, period_s: float = PAPER_PERIOD_S) -> Scenario:
    """Section 4: filtered square waves in position (along direction) and angle about [1 1 1]/sqrt(3)."""
    rate_hz = _check_positive("rate_hz", rate_hz)
    duration_s = _check_positive("duration_s", duration_s)
    dt = 1.0 / rate_hz
    if len(direction) != 3 or not all(math.isfinite(d) for d in direction):
        raise ValueError(f"direction must be 3 finite numbers N,E,D, got {direction!r}")
    position = PositionReference(bandwidth_rads=bandwidth_rads, dt_s=dt)
    attitude = AngleAxisReference(axis=PAPER_AXIS, bandwidth_rads=bandwidth_rads, dt_s=dt)
    high_rad = math.radians(angle_deg)
    pos = position.initial_state(x0_m=ZERO3)
    ang = attitude.initial_state(alpha0_rad=0.0)
    n = int(math.floor(duration_s * rate_hz + 1e-9))
    table = []
    for k in range(n + 1):
        att = attitude.attitude(ang)
        # omega_d: D frame = body of q_d
        table.append(TrajectorySample(pos.x_d, pos.v_d, pos.a_d, att.q_d, att.omega_d))
        t = k * dt
        x_t = paper_position_target_m(t, direction=direction, high_m=high_m, period_s=period_s)
        pos = position.step(pos, target=PositionTarget(x_t))
        ang = attitude.step(ang, alpha_t_rad=paper_angle_target_rad(t, high_rad=high_rad, period_s=period_s))
    return Scenario(
        "paper", "section 4: filtered square waves, position with velocity and acceleration feed-forward, "
                 "attitude about [1 1 1]/sqrt 3 with body-rate feed-forward",
        duration_s, rate_hz, _grid_lookup(rate_hz, table), position_tolerance_m=0.2, attitude_tolerance_deg=3.0,
        cycle_s=period_s,
        parameters=PAPER_PARAMETERS,
        options=(("bandwidth_rads", repr(bandwidth_rads)), ("high_m", repr(high_m)),
                 ("direction", ",".join(repr(float(d)) for d in direction)), ("angle_deg", repr(angle_deg)),
                 ("period_s", repr(period_s))),
    )


# -- steps ---------------------------------------------------------------------------------------------------

STEP_AXES = ("north", "east", "down", "yaw", "roll", "pitch")


def steps(*, rate_hz: float = 10.0, hold_s: float = 10.0, step_m: float = 2.0, step_deg: float = 30.0,
          duration_s: float | None = None) -> Scenario:
    """A step out and back in each axis (north, east, down, yaw, roll, pitch), each held hold_s."""
    rate_hz = _check_positive("rate_hz", rate_hz)
    hold_s = _check_positive("hold_s", hold_s)
    a = math.radians(step_deg)
    out = {
        "north": TrajectorySample((step_m, 0.0, 0.0), ZERO3, ZERO3, IDENTITY, ZERO3),
        "east": TrajectorySample((0.0, step_m, 0.0), ZERO3, ZERO3, IDENTITY, ZERO3),
        "down": TrajectorySample((0.0, 0.0, step_m), ZERO3, ZERO3, IDENTITY, ZERO3),
        "yaw": TrajectorySample(ZERO3, ZERO3, ZERO3, from_euler(0.0, 0.0, a), ZERO3),
        "roll": TrajectorySample(ZERO3, ZERO3, ZERO3, from_euler(a, 0.0, 0.0), ZERO3),
        "pitch": TrajectorySample(ZERO3, ZERO3, ZERO3, from_euler(0.0, a, 0.0), ZERO3),
    }
    home = TrajectorySample(ZERO3, ZERO3, ZERO3, IDENTITY, ZERO3)
    full = 2 * len(STEP_AXES) * hold_s

    def sample(t_s: float) -> TrajectorySample:
        segment = int(math.floor(t_s / hold_s + 1e-9))
        if segment < 0 or segment >= 2 * len(STEP_AXES) or segment % 2 == 1:
            return home
        return out[STEP_AXES[segment // 2]]

    return Scenario("steps", "a step out and back in north, east, down, yaw, roll, pitch, each held",
                    full if duration_s is None else _check_positive("duration_s", duration_s), rate_hz, sample,
                    options=(("hold_s", repr(hold_s)), ("step_m", repr(step_m)), ("step_deg", repr(step_deg))))


# -- roll180 -------------------------------------------------------------------------------------------------


def quintic(tau: float) -> tuple[float, float, float]:
    """Rest-to-rest blend 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] and its first two derivatives (d/dtau)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    return (t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - tau) ** 2,
            60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau))


def roll180(*, rate_hz: float = 10.0, settle_s: float = 2.0, ramp_s: float = 12.0, hold_s: float = 10.0,
            duration_s: float | None = None) -> Scenario:
    """Roll 0 -> 180 deg (upside down) about the body x axis in ramp_s, hold hold_s, roll back, hold hold_s."""
    rate_hz = _check_positive("rate_hz", rate_hz)
    ramp_s = _check_positive("ramp_s", ramp_s)
    t_up, t_hold, t_down = settle_s, settle_s + ramp_s, settle_s + ramp_s + hold_s
    full = t_down + ramp_s + hold_s

    def sample(t_s: float) -> TrajectorySample:
        if t_s < t_hold:
            b, db, _ = quintic((t_s - t_up) / ramp_s)
        elif t_s < t_down:
            b, db = 1.0, 0.0
        else:
            b, db, _ = quintic((t_s - t_down) / ramp_s)
            b, db = 1.0 - b, -db
        phi = math.pi * b
        return TrajectorySample(ZERO3, ZERO3, ZERO3, from_axis_angle((1.0, 0.0, 0.0), phi),
                                (math.pi * db / ramp_s, 0.0, 0.0))

    # the quintic's peak rate is 1.875 pi / ramp_s: let the autopilot's attitude reference pass it through
    peak_deg_s = math.degrees(1.875 * math.pi / ramp_s)
    return Scenario("roll180", "a 180 degree roll to upside down, held, and back (roll-rate feed-forward)",
                    full if duration_s is None else _check_positive("duration_s", duration_s), rate_hz, sample,
                    attitude_tolerance_deg=5.0,
                    options=(("settle_s", repr(settle_s)), ("ramp_s", repr(ramp_s)), ("hold_s", repr(hold_s))),
                    parameters=(("UUV_REF_ATT_RATE", min(360.0, max(30.0, 1.5 * peak_deg_s))),
                                ("UUV_REF_ATT_BW", 2.0)))


# -- lawnmower -----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _PathPoint:
    position: tuple[float, float]
    yaw_rad: float
    curvature: float  # 1/m, + = turning right (yaw increasing)


def _lawnmower_path(leg_m: float, spacing_m: float, legs: int) -> tuple[float, Callable[[float], _PathPoint]]:
    """Total length and the point at path length s: legs along +-x at y = i spacing, half circles between."""
    r = spacing_m / 2.0
    arc = math.pi * r
    piece = leg_m + arc
    total = legs * leg_m + (legs - 1) * arc

    def at(s: float) -> _PathPoint:
        s = min(max(s, 0.0), total)
        i = min(int(s // piece), legs - 1)
        u = s - i * piece
        forward = i % 2 == 0
        y0 = i * spacing_m
        if u <= leg_m or i == legs - 1:
            u = min(u, leg_m)
            x = u if forward else leg_m - u
            return _PathPoint((x, y0), 0.0 if forward else math.pi, 0.0)
        theta = (u - leg_m) / r  # angle turned so far, 0..pi
        # turning right after a forward leg (yaw 0 -> pi), left after a backward one (yaw pi -> 0)
        if forward:
            cx, cy = leg_m, y0 + r
            return _PathPoint((cx + r * math.sin(theta), cy - r * math.cos(theta)), theta, 1.0 / r)
        cx, cy = 0.0, y0 + r
        return _PathPoint((cx - r * math.sin(theta), cy - r * math.cos(theta)), math.pi - theta, -1.0 / r)

    return total, at


def lawnmower(*, rate_hz: float = 10.0, leg_m: float = 20.0, spacing_m: float = 4.0, legs: int = 4,
              speed_ms: float = 0.5, ramp_s: float = 4.0, hold_s: float = 5.0,
              duration_s: float | None = None) -> Scenario:
    """Survey at constant depth: legs legs of leg_m, spaced spacing_m to the right, half-circle turns."""
    rate_hz = _check_positive("rate_hz", rate_hz)
    speed = _check_positive("speed_ms", speed_ms)
    ramp_s = _check_positive("ramp_s", ramp_s)
    if int(legs) != legs or legs < 1:
        raise ValueError(f"legs must be a whole number >= 1, got {legs!r}")
    legs = int(legs)
    total, at = _lawnmower_path(_check_positive("leg_m", leg_m), _check_positive("spacing_m", spacing_m), legs)
    if total < speed * ramp_s:
        raise ValueError(f"path of {total:.1f} m is shorter than the speed ramps need ({speed * ramp_s:.1f} m): "
                         f"lower speed_ms or ramp_s")
    cruise_s = (total - speed * ramp_s) / speed
    t_end = 2.0 * ramp_s + cruise_s

    def progress(t: float) -> tuple[float, float, float]:
        """Path length, speed and its rate at time t (smoothstep speed ramps)."""
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < ramp_s:
            u = t / ramp_s
            return (speed * ramp_s * (u ** 3 - 0.5 * u ** 4), speed * (3 * u * u - 2 * u ** 3),
                    speed * 6 * u * (1 - u) / ramp_s)
        if t < ramp_s + cruise_s:
            return speed * ramp_s / 2.0 + speed * (t - ramp_s), speed, 0.0
        if t < t_end:
            u = (t_end - t) / ramp_s
            return (total - speed * ramp_s * (u ** 3 - 0.5 * u ** 4), speed * (3 * u * u - 2 * u ** 3),
                    -speed * 6 * u * (1 - u) / ramp_s)
        return total, 0.0, 0.0

    def sample(t_s: float) -> TrajectorySample:
        s, sd, sdd = progress(t_s)
        pt = at(s)
        c, sn = math.cos(pt.yaw_rad), math.sin(pt.yaw_rad)
        an = pt.curvature * sd * sd  # centripetal, toward the right of the heading when kappa > 0
        return TrajectorySample((pt.position[0], pt.position[1], 0.0), (c * sd, sn * sd, 0.0),
                        (c * sdd - sn * an, sn * sdd + c * an, 0.0), from_euler(0.0, 0.0, pt.yaw_rad),
                        (0.0, 0.0, pt.curvature * sd))

    return Scenario("lawnmower", "survey at constant depth: back-and-forth legs joined by half-circle turns",
                    t_end + hold_s if duration_s is None else _check_positive("duration_s", duration_s), rate_hz,
                    sample, position_tolerance_m=0.3,
                    options=(("leg_m", repr(leg_m)), ("spacing_m", repr(spacing_m)), ("legs", repr(legs)),
                             ("speed_ms", repr(speed_ms)), ("ramp_s", repr(ramp_s)), ("hold_s", repr(hold_s))))


SCENARIOS: Mapping[str, Callable[..., Scenario]] = {"paper": paper, "steps": steps, "roll180": roll180,
                                                    "lawnmower": lawnmower}


def _convert(name: str, text: str, default: object) -> object:
    try:
        if isinstance(default, tuple):
            values = tuple(float(v) for v in text.split(","))
            if len(values) != len(default):
                raise ValueError
            return values
        if isinstance(default, bool):
            raise ValueError
        if isinstance(default, int):
            return int(text)
        return float(text)
    except ValueError:
        shape = f"{len(default)} comma-separated numbers" if isinstance(default, tuple) else type(default).__name__
        raise ValueError(f"option {name}={text!r}: expected {shape}") from None


def build(name: str, rate_hz: float | None = None, duration_s: float | None = None,
          options: Sequence[str] = ()) -> Scenario:
    """A scenario by name with KEY=VALUE options (strings, as on the command line)."""
    factory = SCENARIOS.get(name)
    if factory is None:
        raise ValueError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    params = inspect.signature(factory).parameters
    kwargs: dict[str, object] = {}
    for item in options:
        key, sep, text = item.partition("=")
        if not sep or key not in params or key in ("rate_hz", "duration_s"):
            allowed = ", ".join(k for k in params if k not in ("rate_hz", "duration_s"))
            raise ValueError(f"scenario {name}: option {item!r} is not KEY=VALUE with KEY one of {allowed}")
        kwargs[key] = _convert(key, text, params[key].default)
    if rate_hz is not None:
        kwargs["rate_hz"] = rate_hz
    if duration_s is not None:
        kwargs["duration_s"] = duration_s
    return factory(**kwargs)


def describe_all() -> str:
    lines = []
    for name, factory in SCENARIOS.items():
        lines.append(f"{name}: {inspect.getdoc(factory).splitlines()[0]}")
        for key, p in inspect.signature(factory).parameters.items():
            if isinstance(p.default, tuple):
                default = ",".join(map(str, p.default))
            else:
                default = "the scenario's own" if p.default is None else p.default
            flag = {"rate_hz": "  (--rate)", "duration_s": "  (--duration)"}.get(key, "  (--option)")
            lines.append(f"    {key} = {default}{flag}")
        sets = factory().parameters
        if sets:
            lines.append("    sets on the vehicle first (--no-params: not): "
                         + ", ".join(f"{k}={v:g}" for k, v in sets))
    return "\n".join(lines)


# -- runner --------------------------------------------------------------------------------------------------


def _vec_distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def _angle_deg(q_ref: Sequence[float], q: Sequence[float]) -> float:
    return math.degrees(error_angle(error_quaternion(q_ref, q)))


def check_depths(scenario: Scenario, start: StartPose, min_depth_m: float = MIN_DEPTH_M) -> None:
    """ValueError when any setpoint on the grid would be shallower than min_depth_m (above the surface)."""
    for t in scenario.times():
        d = start.apply(scenario.sample(t)).position_m[2]
        if d < min_depth_m:
            raise ValueError(f"scenario {scenario.name} would take the vehicle to depth {d:.2f} m at t = {t:.1f} s "
                             f"(it must stay below {min_depth_m:g} m): start deeper")


@dataclass(frozen=True)
class RunResult:
    """How a scenario run went. Errors: vehicle reports against the setpoint at their own times.

    completed is False when the vehicle disarmed or left GUIDED during the run (``reason`` says how).
    """

    scenario: str
    completed: bool
    ticks_sent: int
    ticks_skipped: int
    vehicle_duration_s: float
    wall_duration_s: float
    rms_position_error_m: float
    max_position_error_m: float
    rms_attitude_error_deg: float
    max_attitude_error_deg: float
    start: StartPose
    csv_path: str | None
    reason: str = ""  # why it stopped early (empty when completed)
    statustexts: tuple[str, ...] = ()  # every STATUSTEXT the vehicle sent during the run


CSV_COLUMNS = (
    "time_s", "vehicle_time_s",
    "tgt_n_m", "tgt_e_m", "tgt_d_m", "tgt_vn_ms", "tgt_ve_ms", "tgt_vd_ms", "tgt_an_ms2", "tgt_ae_ms2", "tgt_ad_ms2",
    "tgt_q_w", "tgt_q_x", "tgt_q_y", "tgt_q_z", "tgt_p_rads", "tgt_q_rads", "tgt_r_rads",
    "pos_time_s", "pos_n_m", "pos_e_m", "pos_d_m", "att_time_s", "q_w", "q_x", "q_y", "q_z",
    "ref_n_m", "ref_e_m", "ref_d_m", "ref_q_w", "ref_q_x", "ref_q_y", "ref_q_z",
    "err_n_m", "err_e_m", "err_d_m", "err_pos_m", "err_angle_deg",
)


class _CsvLog:
    def __init__(self, path: str, metadata: Sequence[tuple[str, str]]) -> None:
        self.path = path
        self._file: TextIO | None = open(path, "w", newline="", encoding="utf-8")
        self._file.write(MAGIC + "\n")
        for key, value in metadata:
            self._file.write(f"# {key}: {value}\n")
        self._file.write(",".join(CSV_COLUMNS) + "\n")

    def write(self, row: Sequence[float]) -> None:
        self._file.write(",".join(repr(float(v)) for v in row) + "\n")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _send(gcs, sp: TrajectorySample, sample_time_s: float | None = None) -> None:
    """One tick's targets, stamped with the vehicle time they are samples of (default: the latest seen)."""
    gcs.send_position_target(sp.position_m, velocity_ned_ms=sp.velocity_ms, accel_ned_mss=sp.accel_ms2,
                             sample_time_s=sample_time_s)
    gcs.send_attitude_target(sp.q, body_rates_rads=sp.body_rates_rads, sample_time_s=sample_time_s)


def _ensure(what: str, ack) -> None:
    if not ack.accepted:
        raise ScenarioError(f"{what} refused ({ack.result_name}){': ' + ack.reason if ack.reason else ''}")


def prepare(gcs, *, arm: bool = True, telemetry_hz: float = 20.0, parameters: Sequence[tuple[str, float]] = (),
            progress: Callable[[str], None] | None = None) -> None:
    """Parameters set, telemetry at telemetry_hz, in GUIDED and armed (unless arm is False: then it must be)."""
    say = progress or (lambda line: None)
    for name, value in parameters:
        result = gcs.param_set(name, value)
        if not result.accepted:
            raise ScenarioError(f"parameter {name} = {value:g} refused (still {result.value.display})"
                                f"{': ' + result.reason if result.reason else ''}")
        say(f"  parameter {name} = {result.value.display}")
    for msg_id in (MsgId.LOCAL_POSITION_NED, MsgId.ATTITUDE_QUATERNION):
        ack = gcs.set_message_interval(int(msg_id), telemetry_hz)
        if not ack.accepted:
            say(f"warning: {msg_id.name} at {telemetry_hz:g} Hz refused ({ack.result_name}); ticks may be skipped")
    gcs.wait_telemetry()
    hb = gcs.telemetry().heartbeat
    if hb.mode != Mode.GUIDED:
        _ensure("mode GUIDED", gcs.set_mode(Mode.GUIDED))
        if gcs.wait_state(lambda h: h.mode == Mode.GUIDED, timeout_s=5.0) is None:
            raise ScenarioError("mode GUIDED was accepted but no heartbeat showed it within 5 s")
    if not gcs.telemetry().heartbeat.armed:
        if not arm:
            raise ScenarioError("the vehicle is disarmed (and --no-arm was given): arm it first")
        _ensure("arm", gcs.arm())
        if gcs.wait_state(lambda h: h.armed, timeout_s=5.0) is None:
            raise ScenarioError("arm was accepted but no heartbeat showed the vehicle armed within 5 s")


def run(gcs, scenario: Scenario, *, depth_m: float | None = 3.0, csv_path: str | None = None,
        arm: bool = True, set_parameters: bool = True, prepare_timeout_s: float = 60.0, settle_s: float = 1.0,
        telemetry_hz: float | None = None, progress: Callable[[str], None] | None = None) -> RunResult:
    """Fly scenario on the vehicle behind gcs (a tools.gcs_client.GcsClient that has heard its heartbeat).

    depth_m is the start depth (None: where the vehicle is). The scenario's
    parameters are set first unless set_parameters is False. ScenarioError
    when a command is refused or the start pose is not reached within
    prepare_timeout_s; NoVehicleError when the vehicle's telemetry stops.
    """
    say = progress or (lambda line: None)
    rate = scenario.rate_hz
    prepare(gcs, arm=arm, telemetry_hz=telemetry_hz or max(2.0 * rate, 10.0),
            parameters=scenario.parameters if set_parameters else (), progress=say)
    tel = gcs.telemetry()
    p0 = tel.position_ned_m
    start = StartPose((p0[0], p0[1], p0[2] if depth_m is None else float(depth_m)), to_euler(tel.q)[2])
    check_depths(scenario, start)

    first = start.apply(scenario.sample(0.0))
    say(f"{scenario.name}: to the start pose NED {first.position_m[0]:.2f} {first.position_m[1]:.2f} "
        f"{first.position_m[2]:.2f} m, heading {math.degrees(start.yaw_rad):.1f} deg")
    t_begin = gcs.vehicle_time_s
    settled_since: float | None = None
    while True:
        _send(gcs, first)
        vt = gcs.wait_vehicle_time(gcs.vehicle_time_s + 1.0 / rate)
        tel = gcs.telemetry()
        dp = _vec_distance(tel.position_ned_m, first.position_m)
        da = _angle_deg(first.q, tel.q)
        if dp <= scenario.position_tolerance_m and da <= scenario.attitude_tolerance_deg:
            settled_since = vt if settled_since is None else settled_since
            if vt - settled_since >= settle_s:
                break
        else:
            settled_since = None
        if vt - t_begin > prepare_timeout_s:
            raise ScenarioError(f"start pose not reached within {prepare_timeout_s:g} s of vehicle time: "
                                f"{dp:.2f} m and {da:.1f} deg away (tolerances {scenario.position_tolerance_m:g} m, "
                                f"{scenario.attitude_tolerance_deg:g} deg)")
        say(f"  approaching start: {dp:.2f} m, {da:.1f} deg")

    metadata = [("scenario", scenario.name), ("description", scenario.description), ("rate_hz", repr(rate)),
                ("duration_s", repr(scenario.duration_s)), ("cycle_s", repr(scenario.cycle_s or 0.0)),
                ("start_n_m", repr(start.position_ned_m[0])), ("start_e_m", repr(start.position_ned_m[1])),
                ("start_d_m", repr(start.position_ned_m[2])), ("start_yaw_deg", repr(math.degrees(start.yaw_rad)))]
    metadata += [(f"option {k}", v) for k, v in scenario.options]
    if set_parameters:
        metadata += [(f"param {k}", repr(v)) for k, v in scenario.parameters]
    log = _CsvLog(csv_path, metadata) if csv_path else None
    n_ticks = int(math.floor(scenario.duration_s * rate + 1e-9))
    wall0 = time.monotonic()
    t0 = gcs.vehicle_time_s
    last_k = -1
    sent = skipped = 0
    sq_p = sq_a = 0.0
    max_p = max_a = 0.0
    samples = 0
    texts: list[str] = []
    reason = ""
    try:
        while True:
            texts.extend(f"{s.severity_name}: {s.text}" for s in gcs.take_statustexts())
            hb = gcs.telemetry().heartbeat
            if not hb.armed or hb.mode != Mode.GUIDED:
                reason = (f"the vehicle left the run: {hb.mode_name}, {'armed' if hb.armed else 'disarmed'}"
                          f"{' (' + texts[-1] + ')' if texts else ''}")
                break
            t = gcs.vehicle_time_s - t0
            k = min(int(math.floor(t * rate + 1e-9)), n_ticks)
            if k > last_k:
                skipped += k - last_k - 1
                tick_t = k / rate
                sp = start.apply(scenario.sample(tick_t))
                _send(gcs, sp, t0 + tick_t)
                sent += 1
                last_k = k
                tel = gcs.telemetry()
                tp = tel.position_time_s - t0
                ta = tel.attitude_time_s - t0
                ref_p = start.apply(scenario.sample(max(tp, 0.0))).position_m
                ref_q = start.apply(scenario.sample(max(ta, 0.0))).q
                e = tuple(a - b for a, b in zip(tel.position_ned_m, ref_p))
                ep = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
                ea = _angle_deg(ref_q, tel.q)
                samples += 1
                sq_p += ep * ep
                sq_a += ea * ea
                max_p, max_a = max(max_p, ep), max(max_a, ea)
                if log is not None:
                    log.write((tick_t, t) + sp.position_m + sp.velocity_ms + sp.accel_ms2 + tuple(sp.q)
                              + sp.body_rates_rads + (tp,) + tuple(tel.position_ned_m) + (ta,) + tuple(tel.q)
                              + tuple(ref_p) + tuple(ref_q) + e + (ep, ea))
                if k % max(1, int(round(rate))) == 0:
                    say(f"  t {tick_t:7.1f} / {scenario.duration_s:g} s  |x~| {ep:6.3f} m  angle {ea:6.2f} deg"
                        f"  (wall {time.monotonic() - wall0:6.1f} s)")
                if k >= n_ticks:
                    break
            gcs.wait_vehicle_time(t0 + (last_k + 1) / rate)
    finally:
        if log is not None:
            log.close()
    texts.extend(f"{s.severity_name}: {s.text}" for s in gcs.take_statustexts())
    n = max(samples, 1)
    return RunResult(scenario.name, not reason, sent, skipped, gcs.vehicle_time_s - t0, time.monotonic() - wall0,
                     math.sqrt(sq_p / n), max_p, math.sqrt(sq_a / n), max_a, start, csv_path, reason, tuple(texts))


def summary(result: RunResult) -> str:
    lines = [f"{result.scenario}: {'completed' if result.completed else 'not completed'}: "
             f"{result.ticks_sent} targets sent, {result.ticks_skipped} ticks skipped, "
             f"{result.vehicle_duration_s:.1f} s vehicle time in {result.wall_duration_s:.1f} s wall "
             f"(x{result.vehicle_duration_s / max(result.wall_duration_s, 1e-9):.2f})",
             f"  position error RMS {result.rms_position_error_m:.3f} m, max {result.max_position_error_m:.3f} m; "
             f"attitude error RMS {result.rms_attitude_error_deg:.2f} deg, max {result.max_attitude_error_deg:.2f} deg"]
    if result.reason:
        lines.append(f"  stopped early: {result.reason}")
    ticks = result.ticks_sent + result.ticks_skipped
    speed = result.vehicle_duration_s / max(result.wall_duration_s, 1e-9)
    if ticks and result.ticks_skipped > 0.05 * ticks and speed > 1.5:
        lines.append(f"  {100.0 * result.ticks_skipped / ticks:.0f} % of the target ticks were skipped: "
                     f"the vehicle ran {speed:.1f}x real time and its telemetry comes on the wall clock; "
                     "hold a lockstep stack to real time (uuv-sim --speed 1, uuv-plant --max-speed 1) "
                     "to send every one")
    if result.csv_path:
        lines.append(f"  log: {result.csv_path} (figures and per-cycle metrics: uuv-plot {result.csv_path})")
    return "\n".join(lines)


# -- reading the CSV -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScenarioLog(CsvTable):
    """A scenario CSV read back: metadata and one float array per column."""


def is_scenario_log(path: str | os.PathLike) -> bool:
    return starts_with(path, MAGIC)


def read_scenario_log(path: str | os.PathLike) -> ScenarioLog:
    """Read a scenario CSV; ConfigError naming the file and line when it is not one."""
    path = os.fspath(path)
    return ScenarioLog(path, *read_commented_csv(path, MAGIC, "scenario log"))
