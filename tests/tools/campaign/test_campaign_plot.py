"""uuv-plot on a campaign folder: the distributions, the scatter plots against the draws, the percentile bands
of the error over time; and each run's error series that the bands are drawn from."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq

from tools.campaign.cli import main as campaign
from tools.campaign.report import ResultsFile
from tools.campaign.runs import error_series
from tools.plot import main as plot


def test_an_error_series_keeps_the_largest_error_of_each_bin_and_nan_where_a_bin_has_no_sample():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.9, 1.0])
    e = np.array([1.0, 3.0, 2.0, 0.5, 4.0, 7.0, 9.0])
    bin_s, pos, ang = error_series(t, e, 2.0 * e, span_s=1.0, sample_s=0.2)
    assert bin_s == 0.2 and len(pos) == 5
    # bins start at 0, 0.2, 0.4, 0.6, 0.8; a sample at a bin's start is in it; the last bin takes the span's end
    assert repr(pos) == repr((3.0, 2.0, 4.0, math.nan, 9.0)) and ang[4] == 18.0
    assert len(error_series(t, e, e, span_s=1.0, sample_s=0.001)[1]) == 100, "SERIES_BINS when samples allow"


def test_uuv_plot_draws_a_campaigns_figures_and_writes_its_statistics(paper_spec, tmp_path, capsys):
    out = tmp_path / "campaign"
    assert campaign([str(paper_spec(5)), "--serial", "--out", str(out)]) in (0, 1)
    for r in ResultsFile(out / "results.jsonl").read():  # a failed run says what it exceeded
        assert r.status == "ok" and r.passed == (r.failure == ""), r.error
        assert r.passed or " deg > 3 deg" in r.failure or " m > 0.2 m" in r.failure, r.failure
    series = pq.read_table(out / "series.parquet")
    assert sorted(set(series["index"].to_pylist())) == [0, 1, 2, 3, 4]
    capsys.readouterr()
    assert plot([str(out), "--json", str(tmp_path / "stats.json")]) == 0
    printed = capsys.readouterr().out
    assert "5 of 5 runs finished" in printed
    for name in ("distributions", "scatter_position", "scatter_attitude", "bands"):
        png = out / f"campaign_{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, name
        assert f"figure: {png}" in printed
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["flown"] == 5 and stats["metrics"]["rms_position_m"]["p50"] > 0.0


def test_uuv_plot_on_a_folder_without_a_campaign_says_what_it_expected(tmp_path, capsys):
    assert plot([str(tmp_path)]) == 1
    assert "is not a campaign folder: uuv-campaign --out writes results.jsonl" in capsys.readouterr().err
