"""pydronecan's own mcast: driver, the independent peer, against our dronecan_mcast bus and a real uuv-plant.

pydronecan joins its group on INADDR_ANY, which on a host with a network would announce the membership on
it; so the peers run in a network namespace of their own (``unshare -n``: only loopback, with the multicast
route on it) and nothing can leave the machine.
"""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent / "mcast_interop_script.py"
NAMESPACE = "ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\""


def namespace_problem() -> str | None:
    try:
        done = subprocess.run(["unshare", "-n", "sh", "-c", NAMESPACE, "true"], capture_output=True, text=True,
                              timeout=20)
    except (OSError, subprocess.TimeoutExpired) as ex:
        return str(ex)
    return None if done.returncode == 0 else (done.stderr.strip() or f"exit {done.returncode}")


@pytest.fixture(scope="module")
def interop(tmp_path_factory):
    problem = namespace_problem()
    if problem is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true, so the pydronecan interop test must run, but no network namespace: {problem}")
        pytest.skip(f"cannot make a network namespace here (needs root or user namespaces): {problem}")
    out = tmp_path_factory.mktemp("mcast") / "interop.json"
    proc = subprocess.Popen(["unshare", "-n", "sh", "-c", NAMESPACE, sys.executable, str(SCRIPT), str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        output, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0 and out.exists(), output[-3000:]
    result = json.loads(out.read_text())
    result["plant_stderr"] = out.with_suffix(".plant.err").read_text()
    return result


def test_pydronecan_raw_commands_turn_our_esc_nodes_thrusters(interop):
    rpm = interop["driven_rpm"]
    assert rpm["0"] > 0 and rpm["1"] < 0 and rpm["4"] > rpm["0"], rpm  # commands 2000, -2000 and 4000
    assert rpm["1"] == -rpm["0"]
    assert all(rpm[k] == 0 for k in "2356"), rpm
    assert interop["plant_exit"] == 0, interop["plant_stderr"]


def test_pydronecan_decodes_our_status_node_status_and_node_info(interop):
    assert {interop["status"][str(i)][0] for i in range(8)} == set(range(20, 28))
    assert set(range(20, 28)) | {10} <= set(interop["node_status_from"])
    assert interop["node_info_21"] == "org.uuv.sitl.esc1"


def test_pydronecan_decodes_our_raw_command_and_we_decode_the_plant(interop):
    assert interop["raw_commands"] and all(c == [10, [1000, 0, -3000, 0, 0, 0, 0, 8191]]
                                           for c in interop["raw_commands"])
    assert interop["our_escs"] == [[20 + i, "ALIVE"] for i in range(8)]


def test_malformed_datagrams_are_counted_and_dropped_by_every_node(interop):
    assert interop["our_errors"] == [1, 1]  # one short datagram, one bad CRC
    assert interop["after_junk_raw_commands"] > 5  # pydronecan kept decoding
    assert "dropped a datagram: 2 bytes, shorter than the 10-byte header" in interop["plant_stderr"]
