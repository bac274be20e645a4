"""Runs: independent seeded streams per run, and any run replayed alone bit for bit."""

from __future__ import annotations

import math

import numpy as np
from conftest import same_run

from tools.campaign.draws import draw, run_seed
from tools.campaign.runs import run_one
from tools.campaign.spec import load_spec


def test_run_k_has_the_kth_child_of_the_root_seed_whatever_the_number_of_runs(short_spec):
    spec = load_spec(short_spec(4))
    children = np.random.SeedSequence(spec.seed).spawn(4)
    for k in range(4):
        assert run_seed(spec, k).generate_state(8).tolist() == children[k].generate_state(8).tolist()
    bigger = load_spec(short_spec(400))
    assert draw(bigger, 3) == draw(spec, 3)


def test_runs_draw_independently_and_each_dispersion_from_its_own_distribution(short_spec):
    spec = load_spec(short_spec(200))
    draws = [dict(draw(spec, k).values) for k in range(200)]
    inertia = np.array([d["model_error.inertia[0]"] for d in draws])
    speed = np.array([d["current.speed_ms"] for d in draws])
    assert len(set(inertia.tolist())) == 200
    assert -0.3 <= inertia.min() and inertia.max() <= 0.3 and abs(inertia.mean()) < 0.05
    assert 0.0 <= speed.min() and speed.max() <= 0.5
    # independent across runs: no correlation between run k and run k + 1 beyond chance (|r| < 4/sqrt(n))
    assert abs(np.corrcoef(inertia[:-1], inertia[1:])[0, 1]) < 4.0 / math.sqrt(199)
    failed = {d["thruster_failure.thruster[0]"] for d in draws}
    assert failed == set(range(8)), "every thruster is the failed one in some run"
    assert all(d["can.drop"] == 0.02 for d in draws)


def test_the_noise_stream_does_not_move_when_a_dispersion_is_added(short_spec, tmp_path):
    spec = load_spec(short_spec(4))
    text = short_spec(4).read_text().replace("[dispersions.can]", "[dispersions.can]\n").replace(
        "[dispersions.initial_state]", "[dispersions.initial_state]\nnorth_m = { distribution = \"norm\", scale = 1 }")
    other = tmp_path / "other.toml"
    other.write_text(text)
    a, b = draw(spec, 2), draw(load_spec(other), 2)
    assert (a.noise_seed, a.drop_seed) == (b.noise_seed, b.drop_seed)
    assert a.values != b.values


def test_a_run_replayed_alone_is_the_same_run_bit_for_bit(short_spec, tmp_path):
    spec = load_spec(short_spec(4))
    first = run_one(spec, 1, tmp_path / "a")
    again = run_one(spec, 1, tmp_path / "b")
    assert first.status == "ok", first.error
    assert same_run(first, again)
    assert (tmp_path / "a" / "truth.csv").read_bytes() == (tmp_path / "b" / "truth.csv").read_bytes()
    assert (tmp_path / "a" / "controller.csv").read_bytes() == (tmp_path / "b" / "controller.csv").read_bytes()
    other = run_one(spec, 2)
    assert other.draws != first.draws and other.metrics != first.metrics


def test_a_run_that_raises_is_recorded_with_its_traceback_and_seed(short_spec, tmp_path):
    path = short_spec(4)
    path.write_text(path.read_text().replace("count = 1", "count = 7").replace(
        "[dispersions.thruster_failure]", "[dispersions.thruster_failure]\nthrusters = [0, 1]"))
    record = run_one(load_spec(path), 0)
    assert (record.status, record.passed, record.index, record.seed) == ("error", False, 0, 20261218)
    assert "Traceback" in record.error and "only 2 thrusters may fail" in record.error
