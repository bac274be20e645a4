"""The robustness matrix: combined manoeuvres under faults, each through the whole stack in lockstep.

``uuv-sim --scenario robustness`` flies it and prints one row per case and
move. Each case is a fresh stack (uuv-plant +
uuv-autopilot, CAN over udp_multicast, the sim link, a ground station of its
own), started with the plant's fault flags of the case; the ground station
arms in GUIDED and sends the moves one after the other, each held for
MOVE_S of simulation time:

    1. goto 2 0 3 --yaw 90        the README's example: translation and a quarter turn together
    2. goto 0 0 2 --yaw -90       a half turn while translating back
    3. attitude 0 1 0 0           upside down where it stands
    4. goto 2 1 3                 a move while upside down (the attitude is kept)
    5. attitude 1 0 0 0           level again

Cases: nominal; a 0.3 m/s water current (north-east); +-30 % model error of
the plant against the autopilot's vehicle file (mass, inertia, damping,
buoyancy, thrust: sitl.physics.perturb_model, seeded); one horizontal
thruster failed before the first move.

What each move must show, from the plant's ground truth (truth.csv) and the
controller log, with the autopilot's default parameters for the vehicle:

- reached: within POSITION_TOL_M and ANGLE_TOL_DEG of the move's target pose
  within REACH_S of the move's start, and held within them for the last
  HOLD_S of the move;
- no sustained saturation: the allocator saturated in no control period of
  the hold window;
- theta^ inside its bounds (the projection box of gnc.tuning) in every row.

Tolerances. REACH_S is the issue's 45 s. The reference models bring a 3.6 m
move at the BlueROV2 Heavy's 0.54 m/s speed limit (0.5 m/s^2, 0.5 rad/s
bandwidth) to within 5 cm in about 15 s and a half turn (30 deg/s) to
within a degree in about 12 s, and the tracking law removes what is left at
lambda = c = 1/s: 45 s is twice what a nominal move needs, the margin being
for the cases where the adaptation has to learn the current or the model
error first. POSITION_TOL_M and ANGLE_TOL_DEG (0.1 m, 3 deg) are half of the
issue's 0.2 m / 5 deg for the Heavy: the steady-state error is bounded by the
adaptation's dead zone (UUV_ADAPT_DZ_V / lambda = 5 mm, UUV_ADAPT_DZ_W / c =
0.3 deg), so the tolerances leave room for the plant's own surface and
current effects and for a disturbance still being learned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tools.flight import Flight
from tools.stack import BusChoice
from uuv_autopilot.controller_log import read_log
from uuv_autopilot.gnc.attitude import error_angle, error_quaternion, from_euler
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import VehicleContext, build_controller, param_defs_for
from uuv_autopilot.vehicles import load_vehicle

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

MOVE_S = 45.0
REACH_S = 45.0
HOLD_S = 10.0
POSITION_TOL_M = 0.1
ANGLE_TOL_DEG = 3.0
ARM_DEPTH_M = 1.0  # where the vehicle is held before the first move
SETTLE_S = 10.0  # how long it is held there


@dataclass(frozen=True)
class Timing:
    """How long each move lasts, by when it must be reached, the hold window it is judged on, the first hold."""

    move_s: float = MOVE_S
    reach_s: float = REACH_S
    hold_s: float = HOLD_S
    settle_s: float = SETTLE_S

    def __post_init__(self) -> None:
        if not (0.0 < self.hold_s <= self.move_s and 0.0 < self.reach_s and self.settle_s >= 0.0):
            raise ValueError(f"robustness timing needs 0 < hold_s <= move_s, reach_s > 0, settle_s >= 0; got {self}")


@dataclass(frozen=True)
class Move:
    """One target: a position (with a yaw, or keeping the attitude), or an attitude where the vehicle is."""

    name: str
    position_ned_m: Vec3 | None = None
    yaw_deg: float | None = None
    q: Quat | None = None


MOVES = (
    Move("goto 2 0 3 yaw 90", (2.0, 0.0, 3.0), 90.0),
    Move("goto 0 0 2 yaw -90", (0.0, 0.0, 2.0), -90.0),
    Move("upside down", q=(0.0, 1.0, 0.0, 0.0)),
    Move("goto 2 1 3 upside down", (2.0, 1.0, 3.0)),
    Move("level", q=(1.0, 0.0, 0.0, 0.0)),
)


@dataclass(frozen=True)
class Case:
    name: str
    plant_args: tuple[str, ...]
    description: str


CASES = (
    Case("nominal", (), "no fault"),
    Case("current", ("--current", "0.212", "0.212", "0"), "0.3 m/s water current toward north-east"),
    Case("model error", ("--model-error", "0.3", "--seed", "3"), "+-30 % plant model error (seed 3)"),
    Case("thruster failed", ("--fail-thruster", "2@1"), "thruster 3 (rear right horizontal) failed"),
)


@dataclass(frozen=True)
class MoveResult:
    case: str
    move: str
    reached_s: float | None  # time from the move's start to within tolerance for good; None: never
    hold_position_m: float  # worst position error over the hold window
    hold_angle_deg: float  # worst attitude error over the hold window
    saturated_share: float  # fraction of the move's control periods the allocator saturated
    hold_saturated: int  # saturated control periods in the hold window
    theta_in_bounds: bool
    theta_excursion: float  # largest |theta^ / nominal| of the inertias in the move (how far adaptation went)
    rms_position_m: float = math.nan  # over the whole move
    rms_angle_deg: float = math.nan
    max_position_m: float = math.nan
    max_angle_deg: float = math.nan
    reach_limit_s: float = REACH_S

    @property
    def passed(self) -> bool:
        return (self.reached_s is not None and self.reached_s <= self.reach_limit_s and self.hold_saturated == 0
                and self.theta_in_bounds)


def _target_poses(start_q: Quat, moves: Sequence[Move] = MOVES) -> list[tuple[Vec3, Quat]]:
    """The pose each move asks for: positions carry over, attitudes carry over unless a move sets them."""
    poses = []
    position: Vec3 = (0.0, 0.0, ARM_DEPTH_M)
    q = start_q
    for m in moves:
        if m.position_ned_m is not None:
            position = m.position_ned_m
        if m.yaw_deg is not None:
            q = from_euler(0.0, 0.0, math.radians(m.yaw_deg))
        if m.q is not None:
            q = m.q
        poses.append((position, q))
    return poses


def theta_bounds(vehicle: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """theta^'s names and projection box with the autopilot's defaults for the vehicle."""
    ctx = VehicleContext.of(load_vehicle(vehicle))
    law = build_controller(ParamStore(param_defs_for(ctx)).snapshot(), ctx, 0.01).adaptive_law
    return law.regressor.names, np.array(law.lower_bounds), np.array(law.upper_bounds)


def fly_case(vehicle: str, case: Case, log_dir: Path, *, wall_timeout_s: float = 600.0) -> list[MoveResult]:
    """One case through a fresh stack; the results of its moves."""
    flight = Flight(log_dir, vehicle=vehicle, clock="lockstep", plant_args=case.plant_args,
                    bus=BusChoice.parse("udp_multicast"))
    with flight:
        starts = fly_moves(flight, wall_timeout_s=wall_timeout_s)
        truth = flight.truth()
        controller = read_log(flight.stack.controller_log_path)
    return evaluate(case.name, vehicle, truth, controller, starts)


def fly_moves(flight, moves: Sequence[Move] = MOVES, timing: Timing = Timing(), *,
              wall_timeout_s: float = 600.0) -> list[float]:
    """Arm in GUIDED, hold at ARM_DEPTH_M, then each move for timing.move_s; the simulation time each move began.

    flight: a tools.flight.Flight (the two-process stack) or a tools.campaign.inprocess.InProcessFlight.
    """
    starts: list[float] = []
    flight.run_for(0.5, wall_timeout_s=wall_timeout_s)
    flight.arm_guided()
    hold = flight.sim_time()
    for _ in range(3):
        flight.gcs.send_position_target((0.0, 0.0, ARM_DEPTH_M), yaw_rad=0.0)
        flight.pump(0.02)
    flight.run_until(hold + timing.settle_s, wall_timeout_s=wall_timeout_s)
    for move in moves:
        starts.append(flight.sim_time())
        for _ in range(3):
            if move.q is not None:
                flight.gcs.send_attitude_target(move.q)
            else:
                yaw = None if move.yaw_deg is None else math.radians(move.yaw_deg)
                flight.gcs.send_position_target(move.position_ned_m, yaw_rad=yaw)
            flight.pump(0.02)
        flight.run_until(starts[-1] + timing.move_s, wall_timeout_s=wall_timeout_s)
    return starts


def move_errors(truth, starts: Sequence[float], moves: Sequence[Move] = MOVES, timing: Timing = Timing()
                ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per move (started at starts, simulation time): the time since its start (s) and the position (m) and
    attitude (deg) errors of the truth against its target pose, over its move_s."""
    out = []
    for (position, q), t0 in zip(_target_poses((1.0, 0.0, 0.0, 0.0), moves), starts):
        sel = (truth.time_s >= t0) & (truth.time_s <= t0 + timing.move_s)
        e_pos = np.linalg.norm(truth.position_ned_m[sel] - np.array(position), axis=1)
        e_ang = np.array([math.degrees(error_angle(error_quaternion(q, tuple(row)))) for row in truth.q[sel]])
        out.append((truth.time_s[sel] - t0, e_pos, e_ang))
    return out


def evaluate(case: str, vehicle: str, truth, controller, starts: Sequence[float], moves: Sequence[Move] = MOVES,
             timing: Timing = Timing()) -> list[MoveResult]:
    """The results of the moves started at starts (simulation time), from the truth and controller logs."""
    names, lower, upper = theta_bounds(vehicle)
    theta = np.column_stack([controller[f"theta_{n}"] for n in names])
    inertia = [i for i, n in enumerate(names) if n.startswith("m_") and not n.startswith("m_dist_")]
    nominal = theta[0, inertia]
    slack = 1e-9 * np.maximum(1.0, np.abs(upper - lower))
    move_s, hold_s = timing.move_s, timing.hold_s
    out: list[MoveResult] = []
    for t0, move, (t, e_pos, e_ang) in zip(starts, moves, move_errors(truth, starts, moves, timing)):
        outside = np.nonzero((e_pos > POSITION_TOL_M) | (e_ang > ANGLE_TOL_DEG))[0]
        if not len(outside):
            reached = 0.0
        elif outside[-1] + 1 < len(t):
            reached = float(t[outside[-1] + 1])
        else:
            reached = None
        hold = t >= move_s - hold_s
        csel = (controller["time_s"] >= t0) & (controller["time_s"] <= t0 + move_s)
        chold = csel & (controller["time_s"] >= t0 + move_s - hold_s)
        rows = theta[csel]
        in_bounds = bool(np.all(rows >= lower - slack) and np.all(rows <= upper + slack))
        out.append(MoveResult(
            case, move.name, reached, float(e_pos[hold].max()), float(e_ang[hold].max()),
            float(controller["saturated"][csel].mean()), int(controller["saturated"][chold].sum()), in_bounds,
            float(np.max(np.abs(rows[:, inertia] / nominal))),
            float(np.sqrt(np.mean(e_pos ** 2))), float(np.sqrt(np.mean(e_ang ** 2))), float(e_pos.max()),
            float(e_ang.max()), timing.reach_s,
        ))
    return out


def table(vehicle: str, results: Sequence[MoveResult]) -> str:
    lines = [
        f"robustness matrix, {vehicle} (lockstep, the autopilot's defaults; pass: within {POSITION_TOL_M:g} m and "
        f"{ANGLE_TOL_DEG:g} deg by {REACH_S:g} s and held for the last {HOLD_S:g} s of {MOVE_S:g} s, no saturation "
        "while holding, theta^ within its bounds):",
        f"  {'case':<16} {'move':<24} {'reached s':>9} {'hold m':>8} {'hold deg':>8} {'sat %':>6} "
        f"{'max m^/m':>8}  result",
    ]
    for r in results:
        reached = "never" if r.reached_s is None else f"{r.reached_s:.1f}"
        lines.append(
            f"  {r.case:<16} {r.move:<24} {reached:>9} {r.hold_position_m:8.3f} {r.hold_angle_deg:8.2f} "
            f"{100.0 * r.saturated_share:6.1f} {r.theta_excursion:8.2f}  {'pass' if r.passed else 'FAIL'}"
        )
    return "\n".join(lines)


def run_matrix(vehicle: str, log_dir: Path, cases: Sequence[Case] = CASES, say=print) -> list[MoveResult]:
    results: list[MoveResult] = []
    for case in cases:
        say(f"robustness: {vehicle}, {case.name} ({case.description})")
        results += fly_case(vehicle, case, Path(log_dir) / case.name.replace(" ", "_"))
    return results
