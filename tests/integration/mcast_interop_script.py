"""pydronecan's own ``mcast:`` driver against our dronecan_mcast bus and a real uuv-plant; run in a network
namespace of its own (tests/integration/test_dronecan_mcast_interop.py), because pydronecan joins on INADDR_ANY.

    python tests/integration/mcast_interop_script.py OUT.json

1. pydronecan broadcasts RawCommand; the plant's ESC nodes turn their thrusters and pydronecan decodes their
   esc.Status, NodeStatus and a GetNodeInfo answer.
2. our CanLink sends RawCommand on dronecan_mcast; pydronecan decodes it; CanLink decodes the plant's Status.
3. malformed datagrams on the group: our bus counts and drops them; pydronecan's node goes on.

Writes one JSON object of what was seen; the test judges it.
"""

import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import can  # noqa: E402
import dronecan  # noqa: E402

from protocols.dronecan_mcast import MAGIC, PORT  # noqa: E402
from uuv_autopilot.can_link import CanLink  # noqa: E402

PYDRONECAN_NODE_ID = 100
COMMAND = [2000, -2000, 0, 0, 4000, 0, 0, 0]
OURS = [1000, 0, -3000, 0, 0, 0, 0, 8191]


def spin_for(node, seconds: float, each=None) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if each is not None:
            each()
        node.spin(0.02)


def main() -> int:
    out_path = Path(sys.argv[1])
    err = open(out_path.with_suffix(".plant.err"), "w")
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where the plant's ODOMETRY goes, unread
    sink.bind(("127.0.0.1", 0))
    plant = subprocess.Popen(
        [sys.executable, "-m", "sitl.main", "--can-interface", "dronecan_mcast", "--can-channel", "0",
         "--clock", "realtime", "--sim-port", str(sink.getsockname()[1]), "--no-sensors", "--duration", "40"],
        cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=subprocess.DEVNULL, stderr=err)
    result: dict = {"status": {}, "node_status_from": [], "raw_commands": []}
    node = dronecan.make_node("mcast:0", node_id=PYDRONECAN_NODE_ID)
    ours = can.Bus(interface="dronecan_mcast", channel="0")
    try:
        def on_status(event):
            m = event.message
            result["status"][str(m.esc_index)] = [event.transfer.source_node_id, m.rpm, time.monotonic()]

        def on_node_status(event):
            if event.transfer.source_node_id not in result["node_status_from"]:
                result["node_status_from"].append(event.transfer.source_node_id)

        def on_raw_command(event):
            if event.transfer.source_node_id != PYDRONECAN_NODE_ID:
                result["raw_commands"].append([event.transfer.source_node_id, list(event.message.cmd)])

        node.add_handler(dronecan.uavcan.equipment.esc.Status, on_status)
        node.add_handler(dronecan.uavcan.protocol.NodeStatus, on_node_status)
        node.add_handler(dronecan.uavcan.equipment.esc.RawCommand, on_raw_command)

        def drive():
            node.broadcast(dronecan.uavcan.equipment.esc.RawCommand(cmd=COMMAND))

        spin_for(node, 3.0, drive)  # the plant starts, then two seconds of steady command
        start = time.monotonic()
        spin_for(node, 1.0, drive)
        result["driven_rpm"] = {k: v[1] for k, v in result["status"].items() if v[2] >= start}
        info = {}
        node.request(dronecan.uavcan.protocol.GetNodeInfo.Request(), 21,
                     lambda e: info.update(name=None if e is None else e.response.name.decode()))
        spin_for(node, 1.0, drive)
        result["node_info_21"] = info.get("name")

        link = CanLink(ours, outputs=(), esc_count=len(OURS))
        t0 = time.monotonic()

        def ours_drive():
            link.send_command(OURS, time.monotonic() - t0)
            link.poll(time.monotonic() - t0)

        spin_for(node, 1.5, ours_drive)
        result["our_escs"] = [[s.node_id, s.state.name] for s in link.escs(time.monotonic() - t0)]

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            for junk in (b"\x01\x02", struct.pack("<HHHI", MAGIC, 0xBEEF, 0, 1 << 31) + b"\x00"):
                raw.sendto(junk, ("239.65.82.0", PORT))
        count = len(result["raw_commands"])
        spin_for(node, 0.5, ours_drive)
        result["after_junk_raw_commands"] = len(result["raw_commands"]) - count
        result["our_errors"] = [ours.framing_errors, ours.crc_errors]
        result["raw_commands"] = result["raw_commands"][-3:]
    finally:
        ours.shutdown()
        node.close()
        plant.terminate()
        try:
            result["plant_exit"] = plant.wait(timeout=10)
        except subprocess.TimeoutExpired:
            plant.kill()
            result["plant_exit"] = plant.wait()
        err.close()
        sink.close()
        out_path.write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
