"""The process pool: a worker that dies has its run flown again by a fresh one, then the run is recorded lost;
a run that raises is recorded and the others fly on.

Every pool here has two spawned worker processes, ended by run_pool whatever
happens; the runs are the paper scenario cut to 2 s (about 1 s of CPU each).
"""

from __future__ import annotations

import multiprocessing

import dying
import pytest
from conftest import same_run

from tools.campaign import engine
from tools.campaign.runs import run_one
from tools.campaign.spec import load_spec

pytestmark = pytest.mark.slow


@pytest.fixture
def dying_dir(tmp_path, monkeypatch):
    folder = tmp_path / "dying"
    folder.mkdir()
    monkeypatch.setenv("UUV_TEST_DYING_DIR", str(folder))
    return folder


def _pool(spec, runs, task=run_one):
    got = []
    engine.run_pool(spec, range(runs), got.append, workers=2, task=task)
    assert not multiprocessing.active_children(), "the pool left a worker process behind"
    return {r.index: r for r in got}, [r.index for r in got]


def test_a_run_whose_worker_dies_is_flown_again_by_a_fresh_worker_and_is_the_same_run(paper_spec, dying_dir):
    spec = load_spec(paper_spec(4))
    by_index, order = _pool(spec, 4, dying.once)
    assert sorted(order) == [0, 1, 2, 3], "every run comes back once"
    assert (dying_dir / "died-1").exists(), "the worker flying run 1 did not die: nothing was tested"
    assert all(r.status == "ok" for r in by_index.values()), [r.error for r in by_index.values()]
    assert same_run(by_index[1], run_one(spec, 1))


def test_a_run_whose_worker_dies_twice_is_recorded_lost_with_the_reason_and_the_others_fly(paper_spec, dying_dir):
    spec = load_spec(paper_spec(4))
    by_index, order = _pool(spec, 4, dying.always)
    assert sorted(order) == [0, 1, 2, 3]
    lost = by_index[2]
    assert (lost.status, lost.passed, lost.seed) == ("lost", False, spec.seed)
    assert lost.error == "the worker process flying it died 2 times (signal 9 (SIGKILL), signal 9 (SIGKILL))"
    assert len(list(dying_dir.glob("died-2-*"))) == 2, "two different workers were given run 2"
    assert all(by_index[k].status == "ok" for k in (0, 1, 3))


def test_a_run_that_raises_on_the_pool_is_recorded_with_its_traceback_and_the_campaign_goes_on(paper_spec):
    # run k draws 0, 1 or 2 failed thrusters of which only thruster 0 may fail: drawing 2 raises in the run
    extra = ('[dispersions.thruster_failure]\ncount = { distribution = "randint", low = 0, high = 3 }\n'
             'time_s = 1.0\nthrusters = [0]\n')
    spec = load_spec(paper_spec(6, extra=extra))
    by_index, _ = _pool(spec, 6)
    statuses = {k: r.status for k, r in by_index.items()}
    assert sorted(statuses) == list(range(6))
    raised = [r for r in by_index.values() if r.status == "error"]
    assert raised and len(raised) < 6, f"the seed gives no mix of raising and flying runs: {statuses}"
    for r in raised:
        assert r.seed == spec.seed and "Traceback" in r.error and "run draws 2 thruster failures" in r.error
