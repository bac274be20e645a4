"""The whole stack over SocketCAN on a real vcan0, inside the QEMU VM of tools.vm.

One VM boot (module fixture) runs stack_vm_guest.py: uuv-plant and
uuv-autopilot in lockstep on vcan0 at 20 Hz with the paper vehicle, armed
and flown by a ground station through a position step and a 90 degree roll.
candump -L records vcan0 from before the stack starts until after it
stopped; on the host the independent ``dronecan`` package decodes the
recording (tests/protocols/dronecan_oracle.py) and must find not one invalid
transfer.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from protocols.dronecan import AUTOPILOT_NODE_ID, esc_node_id
from sitl.truth_log import read_truth_log
from tests.vm_support import require_vm
from tools import vm

pytestmark = [pytest.mark.vm, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
GUEST = REPO / "tests" / "integration" / "stack_vm_guest.py"
ORACLE = REPO / "tests" / "protocols" / "dronecan_oracle.py"
CANDUMP = "/usr/bin/candump"
VM_TIMEOUT_S = 600.0
RAW_COMMAND = "uavcan.equipment.esc.RawCommand"
ESC_STATUS = "uavcan.equipment.esc.Status"
NODE_STATUS = "uavcan.protocol.NodeStatus"
ESC_NODES = tuple(esc_node_id(i) for i in range(8))
# looser than on the host: 20 Hz control instead of 100 Hz; the settling bound of stack_harness
# for a 1 m step with 0.1 m tolerance is 16.8 s and for 90 deg with 5 deg 18.7 s, both within the 25 s hold
FINAL_POSITION_TOL_M = 0.05
FINAL_ATTITUDE_TOL_DEG = 3.0

GUEST_SCRIPT = """\
set -u
out=$1 python=$2 guest=$3
timeout 580 {candump} -L -d -r 8388608 vcan0 > /tmp/candump.log 2> "$out/candump.err" &
dump=$!
i=0
until grep -Eq '^ +vcan0 ' /proc/net/can/rcvlist_all || [ $i -ge 300 ]; do sleep 0.1; i=$((i + 1)); done
[ $i -lt 300 ] || echo "candump registered no receiver on vcan0 within 30 s" >> "$out/candump.err"
timeout 560 "$python" "$guest" --out "$out" > "$out/guest.out" 2>&1
echo $? > "$out/guest.rc"
sleep 0.5
kill -INT $dump
wait $dump
echo $? > "$out/candump.rc"
cp /tmp/candump.log "$out/candump.log"
"""


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


oracle = _load("dronecan_oracle", ORACLE)


def _read(path: Path) -> str:
    return path.read_text() if path.exists() else f"<{path.name} missing>"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    require_vm()
    out = tmp_path_factory.mktemp("stack_vm")
    result = vm.run_script_in_vm(GUEST_SCRIPT.format(candump=CANDUMP), REPO, {"PYTHONPATH": str(REPO)},
                                 timeout_s=VM_TIMEOUT_S, args=[str(out), sys.executable, str(GUEST)],
                                 writable_dirs=[out])
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {"outcome": "no summary.json"}

    def diagnosis() -> str:
        parts = [f"--- {n} ---\n{_read(out / n)[-3000:]}" for n in
                 ("guest.out", "autopilot.stderr", "plant.stderr", "candump.err")]
        return "\n".join(parts) + f"\n--- summary ---\n{summary}\n--- vm stderr ---\n{result.stderr[-2000:]}" \
            f"\n--- console ---\n{result.console[-1500:]}"

    log = out / "candump.log"
    frames = out / "frames.log"
    if log.exists():
        frames.write_text("".join(ln for ln in log.read_text().splitlines(True) if not ln.startswith("DROPCOUNT")))
    bus = oracle.decode_candump_log(str(frames)) if frames.exists() else None
    return {"out": out, "vm": result, "summary": summary, "bus": bus, "diagnosis": diagnosis}


def test_the_stack_flies_its_steps_over_socketcan_vcan0_in_the_vm(run, record_property):
    s = run["summary"]
    record_property("measured", {k: v for k, v in s.items() if k not in ("texts", "traceback")})
    assert run["vm"].returncode == 0 and s["outcome"] == "ok", run["diagnosis"]()
    assert _read(run["out"] / "guest.rc").strip() == "0", run["diagnosis"]()
    assert s["exits"] == [["uuv-autopilot", 0], ["uuv-plant", 0]], run["diagnosis"]()
    assert s["armed"] and s["mode"] == "GUIDED", s
    assert s["final_position_error_m"] <= FINAL_POSITION_TOL_M, s
    assert s["final_attitude_error_deg"] <= FINAL_ATTITUDE_TOL_DEG, s
    for name in ("plant.stderr", "autopilot.stderr"):
        assert "vcan0" in _read(run["out"] / name), f"{name} does not say it used vcan0"


def test_candump_recorded_the_whole_flight_without_a_drop(run):
    assert _read(run["out"] / "candump.rc").strip() == "0", run["diagnosis"]()
    assert not [ln for ln in _read(run["out"] / "candump.log").splitlines() if ln.startswith("DROPCOUNT")]


def test_dronecan_decodes_the_recording_without_one_invalid_transfer(run):
    bus = run["bus"]
    assert bus is not None, run["diagnosis"]()
    assert bus.invalid == 0, bus.errors[:10]
    assert (bus.incomplete, bus.orphans, bus.skipped) == (0, 0, 0)
    assert {t.type_name for t in bus.transfers} >= {RAW_COMMAND, ESC_STATUS, NODE_STATUS}
    assert {t.source_node_id for t in bus.transfers} == {AUTOPILOT_NODE_ID, *ESC_NODES}
    commands = [t for t in bus.of_type(RAW_COMMAND) if t.source_node_id == AUTOPILOT_NODE_ID]
    truth = read_truth_log(run["out"] / "truth.csv")
    # lockstep: every sim-link period was answered by one RawCommand on the bus
    assert len(commands) >= len(truth.time_s) - 1
    assert any(any(v != 0 for v in t.payload.cmd) for t in commands), "the flight never commanded thrust"
    for node in ESC_NODES:
        assert any(t.source_node_id == node for t in bus.of_type(ESC_STATUS)), node
