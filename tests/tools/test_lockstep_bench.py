"""uuv-bench's stack section: the processes' exit reports read back per tick, and a revision to race."""

import subprocess

import pytest

from tools.lockstep_bench import REPO, autopilot_budget, default_bus, plant_budget, revision_tree

PLANT_STDERR = """\
2026-12-25 11:00:00 INFO sitl: stopped at t = 12.000 s after 2.00 s wall (6.0x real time): 1200 RawCommands
2026-12-25 11:00:00 INFO sitl: lockstep tick budget over 100 ticks (us per tick): wait=40 physics=300 send=10 \
publish=150 total=500
2026-12-25 11:00:01 INFO sitl: lockstep tick budget over 1200 ticks (us per tick): wait=930 physics=272 send=143 \
publish=150 total=1495
"""

AUTOPILOT_STDERR = """\
2026-12-25 11:00:01 INFO uuv_autopilot.loop: task table:
sim_link_input  runs=1200 mean_us=7 worst_us=90 budget_us=500 over_budget=0 errors=0
mavlink_input   runs=2400 mean_us=10 worst_us=300 budget_us=1000 over_budget=0 errors=0
controller      runs=1200 mean_us=77 worst_us=900 budget_us=1500 over_budget=0 errors=0
telemetry       runs=60 mean_us=400 worst_us=2100 budget_us=2000 over_budget=1 errors=0
"""


def test_the_plants_last_report_is_read_phase_by_phase():
    assert plant_budget(PLANT_STDERR) == {"wait": 930.0, "physics": 272.0, "send": 143.0, "publish": 150.0,
                                          "total": 1495.0}
    assert plant_budget("no report here\n") is None


def test_the_autopilots_tasks_are_put_per_control_tick():
    per_tick = autopilot_budget(AUTOPILOT_STDERR)
    assert per_tick == {"sim_link_input": 7.0, "mavlink_input": 20.0, "controller": 77.0, "telemetry": 20.0}
    assert autopilot_budget("task table:\n") is None


def test_a_revision_is_checked_out_beside_the_repository_and_removed_after():
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    with revision_tree(head) as tree:
        assert (tree / "tools" / "lockstep_bench.py").exists() or (tree / "tools" / "bench.py").exists()
        assert default_bus(tree) in ("dronecan_mcast", "udp_multicast")
        listed = subprocess.run(["git", "-C", str(REPO), "worktree", "list"], capture_output=True, text=True).stdout
        assert str(tree) in listed
    listed = subprocess.run(["git", "-C", str(REPO), "worktree", "list"], capture_output=True, text=True).stdout
    assert str(tree) not in listed and not tree.exists()


def test_a_revision_git_does_not_know_is_refused_by_name():
    with pytest.raises(SystemExit, match="--against no-such-rev: git cannot check it out"):
        with revision_tree("no-such-rev"):
            pass
