"""Short campaigns for the tests: one robustness move of 6 s under dispersions of every kind, and the paper
scenario cut to a few seconds (about 1 s of CPU a run, 10 s of simulation with the move to its start pose)."""

from __future__ import annotations

import pytest

SHORT = """
[campaign]
scenario = "robustness"
runs = {runs}
seed = 20261218

[scenario]
moves = ["goto 2 0 3 yaw 90"]
move_s = 6
reach_s = 6
hold_s = 2
settle_s = 1

[dispersions.model_error]
inertia = {{ distribution = "uniform", loc = -0.3, scale = 0.6 }}
damping_quadratic = {{ distribution = "truncnorm", a = -3.0, b = 3.0, loc = 0.0, scale = 0.1 }}
[dispersions.current]
speed_ms = {{ distribution = "uniform", loc = 0.0, scale = 0.5 }}
direction_deg = {{ distribution = "uniform", loc = 0.0, scale = 360.0 }}
[dispersions.sensor_noise]
position_m = {{ distribution = "uniform", loc = 0.0, scale = 0.003 }}
[dispersions.thruster_failure]
count = 1
time_s = {{ distribution = "uniform", loc = 2.0, scale = 4.0 }}
[dispersions.initial_state]
yaw_deg = {{ distribution = "uniform", loc = -20.0, scale = 40.0 }}
[dispersions.can]
drop = 0.02
"""


PAPER = """
[campaign]
scenario = "paper"
runs = {runs}
seed = 1996

[scenario]
duration_s = {duration_s}

[dispersions.model_error]
inertia = {{ distribution = "uniform", loc = -0.3, scale = 0.6 }}
thrust = {{ distribution = "truncnorm", a = -3.0, b = 3.0, loc = 0.0, scale = 0.05 }}
[dispersions.current]
speed_ms = {{ distribution = "uniform", loc = 0.0, scale = 0.2 }}
direction_deg = {{ distribution = "uniform", loc = 0.0, scale = 360.0 }}
[dispersions.sensor_noise]
position_m = 0.002
[dispersions.can]
drop = 0.01
"""


@pytest.fixture
def paper_spec(tmp_path):
    def make(runs: int = 4, duration_s: float = 2.0, extra: str = ""):
        path = tmp_path / "paper.toml"
        path.write_text(PAPER.format(runs=runs, duration_s=duration_s) + extra)
        return path

    return make


@pytest.fixture
def short_spec(tmp_path):
    def make(runs: int = 4):
        path = tmp_path / "short.toml"
        path.write_text(SHORT.format(runs=runs))
        return path

    return make


def same_run(a, b) -> bool:
    """The same run, whoever ran it: everything but the wall time (repr: every bit of a float, NaN equal to NaN)."""
    def key(r):
        return (r.index, r.seed, r.status, r.passed, r.sim_s, r.draws, r.metrics, r.failsafes, r.failure, r.error,
                r.phases, r.series_bin_s, r.series_position_m, r.series_angle_deg)

    return repr(key(a)) == repr(key(b))
