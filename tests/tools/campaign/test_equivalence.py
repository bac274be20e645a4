"""The in-process run is the two-process stack: the same trajectory from the same inputs at the same ticks.

The stack (uuv-plant + uuv-autopilot in lockstep over udp_multicast, a ground
station over UDP) flies an arm, a hold and a goto with a yaw, under a water
current and seeded model error. Its ground station's messages reach the
autopilot at simulation times set by the wall clock (the machine's speed);
the in-process run is given the same messages at the same ticks, read off
the stack's own controller log (the first controlled tick = arming, the
first tick whose reference moves = the goto), with the plant built by the
same function from the same uuv-plant flags. Then both integrate the same
float operations in the same order: the truth logs agree to the last bit
(a difference is reported with its size and the time it starts).

What is left out, and why: state noise and CAN frame loss (the stack's plant
re-sends ODOMETRY(0) and its ESCs hear frames while it waits for the
autopilot to appear, each drawing from the seeded generators, as many times
as the wall clock allows); UUV_TGT_TIMEOUT is raised to 60 s in both, as
the target-stream failsafe is judged on the wall clock, which in the stack
runs some 20 times slower than simulation time (tools.campaign.inprocess).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.main import build_parser, plant_setup
from tools.campaign.inprocess import InProcessFlight, StackSetup
from tools.flight import Flight
from uuv_autopilot.controller_log import read_log
from uuv_autopilot.vehicles import load_vehicle

pytestmark = pytest.mark.slow

PLANT_ARGS = ("--current", "0.1", "0.05", "0", "--model-error", "0.2", "--seed", "5")
# the GCS failsafe is off in both: the stack's ground station beats on the wall clock and the in-process one
# on the stepped clock, so which of them misses FS_GCS_TIMEOUT depends on how fast the host runs the ticks
PARAMS = (("UUV_TGT_TIMEOUT", 60.0), ("FS_GCS_ENABLE", 0.0))
TARGET = ((2.0, 0.0, 3.0), math.radians(90.0))
MOVE_S = 8.0
DT_S = 0.01


def _events(controller) -> tuple[float, float]:
    """(first controlled tick, first tick whose reference moves) of a controller log."""
    t = controller["time_s"]
    moving = np.abs(controller["ref_vn_ms"]) + np.abs(controller["ref_ve_ms"]) + np.abs(controller["ref_vd_ms"])
    return float(t[0]), float(t[np.nonzero(moving > 0.0)[0][0]])


def _at(flight: InProcessFlight, t_s: float) -> None:
    """Run ticks until the autopilot's next pass is the one at t_s."""
    while flight.stack.time_s < t_s - 1e-9:
        flight.stack.tick()
    assert abs(flight.stack.time_s - t_s) < 1e-9, f"in-process run passed {t_s} s before the event"


def test_an_in_process_run_follows_the_two_process_stacks_trajectory_exactly(tmp_path):
    with Flight(tmp_path / "stack", plant_args=PLANT_ARGS, params=PARAMS) as stack:
        stack.run_for(0.5, wall_timeout_s=120.0)
        stack.arm_guided()
        stack.run_for(1.0, wall_timeout_s=120.0)
        stack.send_position(*TARGET, repeats=1)
        stack.run_for(MOVE_S, wall_timeout_s=300.0)
        stack_truth = stack.truth()
        stack_log = read_log(stack.stack.controller_log_path)
    t_arm, t_move = _events(stack_log)

    vehicle = load_vehicle("bluerov2_heavy")
    setup = StackSetup(plant=plant_setup(build_parser().parse_args(list(PLANT_ARGS)), vehicle), params=PARAMS)
    with InProcessFlight(setup, tmp_path / "inprocess") as flight:
        assert flight.gcs.set_mode("GUIDED").accepted
        _at(flight, t_arm)
        assert flight.gcs.arm().accepted
        _at(flight, t_move)
        flight.gcs.send_position_target(TARGET[0], yaw_rad=TARGET[1])
        flight.run_until(float(stack_truth.time_s[-1]))
        truth = flight.truth()
        log = read_log(flight.stack.controller_log_path)
    assert _events(log) == (t_arm, t_move)

    n = min(len(truth.time_s), len(stack_truth.time_s))
    assert n > (t_move + MOVE_S - 1.0) / DT_S
    np.testing.assert_array_equal(truth.time_s[:n], stack_truth.time_s[:n])
    moved = np.linalg.norm(stack_truth.position_ned_m[n - 1] - stack_truth.position_ned_m[0])
    assert moved > 1.0, "the stack did not fly the move: nothing to compare"
    for name in ("position_ned_m", "q", "velocity_body_ms", "rates_body_rads", "thrust_n"):
        a, b = getattr(truth, name)[:n], getattr(stack_truth, name)[:n]
        first = np.nonzero(np.any(a != b, axis=1))[0]
        assert not len(first), (f"{name} differs by up to {float(np.max(np.abs(a - b))):.3g}, first at "
                                f"t = {truth.time_s[first[0]]:.2f} s")
