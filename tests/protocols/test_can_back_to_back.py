"""Back-to-back CAN suite, one set of tests run on every bus: python-can ``virtual``
(both ends in this process), ``udp_multicast`` and our ``dronecan_mcast`` (ESC nodes in a child process).

The autopilot end (CanLink) runs here on wall-clock time; the ESC end is either
stepped in-process or runs tests/protocols/can_esc_script.py.
"""

import json
import os
import random
import selectors
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from protocols import canbus
from protocols.canbus import BusConfig, CanPort, open_bus
from protocols.dronecan import Decoder, service_frames
from protocols.dronecan_messages import GetNodeInfoRequest, GetNodeInfoResponse, NodeHealth, float16_round
from sitl.esc_node import EscNodes
from tests.protocols.can_autopilot_script import command_values
from tests.protocols.can_esc_script import RPM_PER_COMMAND, stand_in_thruster
from tests.protocols.dronecan_oracle import decode_candump_log
from uuv_autopilot.can_link import CanLink, EscLinkState

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
ESC_COUNT = 8
TOOL_NODE_ID = 100


class InProcessEscs:
    """ESC nodes on a second virtual bus of the same channel, stepped by the test."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.thrusters = [stand_in_thruster(0.0)] * ESC_COUNT
        self.nodes = EscNodes(self.bus, esc_indices=range(ESC_COUNT), state_provider=self.thrusters.__getitem__)
        self.running = True
        self.log_path = None

    def step(self, now_s: float) -> None:
        if self.running:
            self.nodes.poll(now_s)
            self.thrusters[:] = [stand_in_thruster(c) for c in self.nodes.commands(now_s)]
            self.nodes.publish(now_s)

    def stop(self) -> dict:
        self.running = False
        return {
            "raw_command_count": self.nodes.raw_command_count,
            "last_raw_command": list(self.nodes.last_raw_command.values),
            "protocol_errors": self.nodes.stats.protocol_errors,
        }

    def close(self) -> None:
        self.bus.shutdown()


class ChildProcessEscs:
    """can_esc_script.py in a child process on the bus of config; killed in close()."""

    def __init__(self, config: BusConfig, log_path: str) -> None:
        self.log_path = log_path
        cmd = [
            sys.executable, str(HERE / "can_esc_script.py"), "--can-interface", config.interface,
            "--can-channel", config.channel, "--can-port", str(config.port), "--can-log", log_path,
            "--esc-count", str(ESC_COUNT), "--duration", "30",
        ]
        env = dict(os.environ, PYTHONPATH=str(REPO))
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.summary = None
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            if not sel.select(timeout=20.0):
                raise AssertionError("ESC child did not print READY within 20 s")
        line = self.proc.stdout.readline().strip()
        assert line == "READY", f"ESC child said {line!r}; stderr: {self.proc.stderr.read()}"

    def step(self, now_s: float) -> None:
        """The child runs on its own clock."""

    def stop(self) -> dict:
        self.proc.terminate()
        out, err = self.proc.communicate(timeout=10.0)
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10.0)


@pytest.fixture(params=["virtual", "udp_multicast", "dronecan_mcast"])
def buses(request, tmp_path):
    """(autopilot bus, tool bus, ESC end) on one bus of the parametrised kind."""
    opened = []
    escs = None
    try:
        if request.param == "virtual":
            channel = f"b2b-{random.getrandbits(32)}"
            autopilot = can.Bus(interface="virtual", channel=channel)
            tool = can.Bus(interface="virtual", channel=channel)
            escs = InProcessEscs(channel)
            yield autopilot, tool, escs
            autopilot.shutdown()
            tool.shutdown()
        else:
            port = random.randint(20000, 60000)
            channel = canbus.MULTICAST_GROUP if request.param == "udp_multicast" else str(random.randrange(100, 256))
            config = BusConfig(request.param, channel, port=port)
            opened = [open_bus(config), open_bus(config)]
            escs = ChildProcessEscs(config, str(tmp_path / "esc.log"))
            yield opened[0].bus, opened[1].bus, escs
    finally:
        if escs is not None:
            escs.close()
        for o in opened:
            o.close()


def run(link: CanLink, escs, seconds: float, start_s: float = 0.0) -> float:
    """Send RawCommand at 100 Hz and poll for ``seconds`` of wall-clock time from ``start_s``; return the end time."""
    values = command_values(ESC_COUNT)
    t0 = time.monotonic() - start_s
    next_send = start_s
    while True:
        now = time.monotonic() - t0
        if now - start_s > seconds:
            return now
        if now >= next_send:
            link.send_command(values, now)
            next_send += 0.01
        escs.step(now)
        link.poll(now)
        time.sleep(0.001)


def ask_node_info(tool_bus, node_id: int, link: CanLink, escs, now_s: float) -> GetNodeInfoResponse:
    port = CanPort(tool_bus, own_node_ids=(TOOL_NODE_ID,))
    # The tool has not listened so far: empty its queue (a UDP socket buffer may be full and dropping).
    while port.receive() is not None:
        pass
    port.send(service_frames(GetNodeInfoRequest(), source_node_id=TOOL_NODE_ID, destination_node_id=node_id,
                             transfer_id=7, priority=30))
    decoder = Decoder(local_node_ids=(TOOL_NODE_ID,))
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        escs.step(now_s)
        link.poll(now_s)
        frame = port.receive()
        if frame is None:
            time.sleep(0.001)
            continue
        got = decoder.push(frame.can_id, frame.data, now_s)
        if got is not None and isinstance(got.message, GetNodeInfoResponse):
            assert got.transfer.source_node_id == node_id and got.transfer.transfer_id == 7
            return got.message
    raise AssertionError(f"no GetNodeInfo response from node {node_id}")


def test_commands_reach_every_esc_and_status_comes_back(buses, tmp_path):
    autopilot_bus, tool_bus, escs = buses
    log_path = str(tmp_path / "autopilot.log")
    recorder = can.Logger(log_path)
    link = CanLink(autopilot_bus, outputs=(), esc_count=ESC_COUNT, recorder=recorder)
    try:
        end = run(link, escs, 1.5)
        snapshots = link.escs(end)
        info = ask_node_info(tool_bus, 21, link, escs, end)
        own_info = ask_node_info(tool_bus, 10, link, escs, end)
        summary = escs.stop()
    finally:
        recorder.stop()
    values = command_values(ESC_COUNT)
    assert [s.state for s in snapshots] == [EscLinkState.ALIVE] * ESC_COUNT
    for s in snapshots:
        assert s.node_id == 20 + s.esc_index
        assert s.rpm == round(RPM_PER_COMMAND * values[s.esc_index] / 8191)
        assert (s.voltage_v, s.temperature_k, s.health) == (16.0, float16_round(293.15), NodeHealth.OK)
        assert s.current_a == float16_round(0.2 + 10.0 * abs(values[s.esc_index]) / 8191)
    assert summary["last_raw_command"] == list(values) and summary["protocol_errors"] == 0
    assert summary["raw_command_count"] >= 50  # about 150 sent; the child starts listening before we send
    assert link.stats.protocol_errors == 0
    assert (info.name, own_info.name) == ("org.uuv.sitl.esc1", "org.uuv.autopilot")
    for path in filter(None, (log_path, escs.log_path)):
        result = decode_candump_log(path)
        assert result.invalid == 0, result.errors[:5]
        types = {t.type_name for t in result.transfers}
        assert {"uavcan.equipment.esc.RawCommand", "uavcan.equipment.esc.Status",
                "uavcan.protocol.NodeStatus"} <= types, path


def test_escs_reported_lost_after_the_status_timeout_when_silent(buses):
    autopilot_bus, _, escs = buses
    link = CanLink(autopilot_bus, outputs=(), esc_count=ESC_COUNT, status_timeout_s=0.3)
    end = run(link, escs, 0.8)
    assert link.all_alive(end)
    escs.stop()
    later = run(link, escs, 0.6, start_s=end)
    assert link.lost_escs(later) == tuple(range(ESC_COUNT))
    assert all(s.state is EscLinkState.LOST for s in link.escs(later))
