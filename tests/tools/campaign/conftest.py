"""A short campaign for the tests: one robustness move of 6 s under dispersions of every kind."""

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


@pytest.fixture
def short_spec(tmp_path):
    def make(runs: int = 4):
        path = tmp_path / "short.toml"
        path.write_text(SHORT.format(runs=runs))
        return path

    return make


def same_run(a, b) -> bool:
    """The same run, whoever ran it: everything but the wall time (repr: every bit of a float, NaN equal to NaN)."""
    return repr((a.index, a.seed, a.status, a.passed, a.sim_s, a.draws, a.metrics, a.failsafes, a.error)) == repr(
        (b.index, b.seed, b.status, b.passed, b.sim_s, b.draws, b.metrics, b.failsafes, b.error))
