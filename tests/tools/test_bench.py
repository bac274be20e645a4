"""uuv-bench runs every section and writes what it prints as JSON."""

import json
import math

from tools.bench import main


def test_every_section_prints_its_figures_and_writes_them_as_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--quick", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    sections = {f["section"] for f in doc["figures"]}
    assert {"gnc", "plant", "can", "stack", "realtime", "latency", "loop", "mission", "vehicles",
            "campaign"} <= sections
    # every figure is a finite, non-negative measurement; a cost in microseconds is never zero
    # (a rate held in real time, or a period error, may be 0 in --quick mode on a loaded machine)
    assert all(math.isfinite(f["value"]) and f["value"] >= 0 for f in doc["figures"])
    assert all(f["value"] > 0 for f in doc["figures"] if f["unit"] == "us")
    assert set(doc["reference_ms"]) == {"start", "end"} and all(v > 0 for v in doc["reference_ms"].values())
    printed = capsys.readouterr().out
    assert printed.count("reference: 1M Python integer additions take") == 2
    for f in doc["figures"]:
        assert f["name"] in printed


def test_the_stack_section_races_a_git_revision_and_says_where_a_tick_goes(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["--quick", "--only", "stack", "--against", "HEAD", "--json", str(out)]) == 0
    figures = {f["name"].strip(): f for f in json.loads(out.read_text())["figures"]}
    assert figures["speed-up against HEAD"]["value"] > 0
    assert figures["the same at HEAD (its default bus), in turn with this tree"]["value"] > 0
    for phase in ("wait", "physics", "send", "publish", "total"):
        assert figures[f"where a tick goes, uuv-plant: {phase}"]["value"] > 0
    for task in ("controller", "send_thrust", "shadow_navigation"):
        assert figures[f"where a tick goes, uuv-autopilot task: {task}"]["value"] > 0
    assert figures["CPU per tick, uuv-plant (utime + stime)"]["value"] > 0
