"""Campaigns on Dask: the same records as a serial run and as the process pool, and a worker killed
mid-campaign loses no run.

The LocalClusters here have two worker processes (one thread each) and are
closed by the test whatever happens; timeouts are generous wall limits for a
loaded 2-core machine, never what is judged.
"""

from __future__ import annotations

import os
import signal
import time

import pyarrow.parquet as pq
import pytest
from conftest import same_run

from tools.campaign import engine
from tools.campaign.cli import main
from tools.campaign.report import ResultsFile
from tools.campaign.spec import load_spec

dask_distributed = pytest.importorskip("dask.distributed")
pytestmark = pytest.mark.slow


@pytest.fixture
def client():
    cluster = dask_distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=50)
    c = dask_distributed.Client(cluster, timeout="120s")
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def test_a_campaign_on_two_dask_workers_gives_the_records_of_a_serial_run(short_spec, client):
    spec = load_spec(short_spec(4))
    serial, distributed = [], []
    engine.run_serial(spec, range(4), serial.append)
    engine.run_dask(spec, range(4), distributed.append, client=client)
    assert sorted(r.index for r in distributed) == [0, 1, 2, 3]
    by_index = {r.index: r for r in distributed}
    for r in serial:
        assert r.status == "ok", r.error
        assert same_run(r, by_index[r.index]), r.index


def test_the_same_50_runs_on_the_process_pool_and_on_a_two_worker_local_cluster_give_identical_tables(
        paper_spec, tmp_path, capsys):
    # the paper scenario cut to 2 s (10 s of simulation with the move to its start pose, ~1 s of CPU a run):
    # the shortest run that still flies the whole loop under every kind of dispersion, so 2 x 50 runs fit in
    # about 2 minutes of CPU
    path = paper_spec(50, duration_s=2.0)
    tables = {}
    for engine_args in (("--workers", "2"), ("--dask", "local", "--workers", "2")):
        out = tmp_path / engine_args[1]
        assert main([str(path), "--out", str(out), "--csv", *engine_args]) in (0, 1)
        tables[engine_args[1]] = (pq.read_table(out / "results.parquet"), pq.read_table(out / "series.parquet"))
    capsys.readouterr()
    (pool, pool_series), (dask, dask_series) = tables["2"], tables["local"]
    assert pool.num_rows == 50 and pool["index"].to_pylist() == list(range(50))
    assert pool["status"].to_pylist() == ["ok"] * 50, pool["error"].to_pylist()
    assert pool.schema == dask.schema
    compared = [n for n in pool.column_names if n != "wall_s"]
    assert "model_error.inertia[0]" in compared and "rms_position_m" in compared and "theta_ratio_max" in compared
    for name in compared:  # repr: every bit of each float, NaN equal to NaN
        assert repr(pool[name].to_pylist()) == repr(dask[name].to_pylist()), name
    assert len(set(pool["rms_position_m"].to_pylist())) == 50, "the runs differ from one another"
    assert pool_series.num_rows >= 50 * 10
    assert repr(pool_series.to_pylist()) == repr(dask_series.to_pylist())


def test_a_worker_killed_mid_campaign_loses_no_run(short_spec, client):
    spec = load_spec(short_spec(6))
    got = []
    killed = []

    def on_result(record):
        got.append(record)
        if not killed:
            busy = [addr for addr, keys in client.processing().items() if keys]
            pids = client.run(os.getpid, workers=busy[:1])
            for pid in pids.values():
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

    start = time.monotonic()
    engine.run_dask(spec, range(6), on_result, client=client)
    assert killed, "no worker was busy when the first run finished"
    assert sorted(r.index for r in got) == list(range(6)), f"{time.monotonic() - start:.0f} s"
    assert all(r.status == "ok" for r in got), [r.error for r in got]
    serial = []
    engine.run_serial(spec, range(6), serial.append)
    by_index = {r.index: r for r in got}
    assert all(same_run(r, by_index[r.index]) for r in serial), "a rescheduled run is the same run"


def test_the_command_line_writes_the_table_and_resumes_what_is_left(short_spec, tmp_path, capsys):
    path = short_spec(3)
    out = tmp_path / "out"
    assert main([str(path), "--serial", "--out", str(out), "--csv"]) in (0, 1)
    table = (out / "results.csv").read_text().splitlines()
    assert len(table) == 4 and table[0].startswith("index,seed,status,passed,wall_s,sim_s,model_error.inertia[0]")
    printed = capsys.readouterr().out
    assert "3 of 3 runs finished" in printed and "p50" in printed
    assert "worst runs" in printed and f"uuv-campaign {path} --replay 0" in printed
    assert pq.read_table(out / "results.parquet")["index"].to_pylist() == [0, 1, 2]
    assert main([str(path), "--serial", "--out", str(out)]) == 2
    assert "give --resume" in capsys.readouterr().err
    records = ResultsFile(out / "results.jsonl")
    kept = records.read()[:2]
    records.path.write_text("")
    for r in kept:
        records.append(r)
    assert main([str(path), "--serial", "--out", str(out), "--resume"]) in (0, 1)
    assert sorted(r.index for r in records.read()) == [0, 1, 2]
    assert main([str(path), "--replay", "2", "--out", str(out)]) in (0, 1)
    assert (out / "replay-2" / "truth.csv").exists() and (out / "replay-2" / "record.json").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace("runs = 3", "runs = -1"))
    assert main([str(bad), "--out", str(tmp_path / "never")]) == 2
    assert "bad.toml: campaign.runs" in capsys.readouterr().err
    bad.write_text(path.read_text().replace("uniform", "uniformly", 1))
    assert main([str(bad), "--out", str(tmp_path / "never")]) == 2
    assert ("bad.toml: dispersions.model_error.inertia.distribution: 'uniformly' is not a scipy.stats distribution"
            in capsys.readouterr().err)
    assert not (tmp_path / "never").exists(), "a bad spec started a campaign"
    assert main([str(path), "--runs", "4", "--out", str(tmp_path / "never")]) == 2
    assert "--runs 4: " in capsys.readouterr().err and not (tmp_path / "never").exists()
