"""Plant-side test peer: ESC nodes on a CAN bus for a few seconds (wall-clock time).

    python tests/protocols/can_esc_script.py --can-interface socketcan --can-channel vcan0 \
        --esc-count 8 --duration 5

Prints ``READY`` once the bus is open, then after ``--duration`` seconds (or SIGTERM)
one JSON line: {"raw_command_count", "last_raw_command", "commands", "protocol_errors",
"frames_sent", "bus"}. Its thruster model is a stand-in for the plant's: rpm =
3000 * command, current = 0.2 + 10 |command| A, 16 V, 293.15 K.
"""

import argparse
import json
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from protocols.canbus import add_bus_arguments, open_bus_from_args  # noqa: E402
from sitl.esc_node import EscNodes, ThrusterState  # noqa: E402

RPM_PER_COMMAND = 3000.0


def stand_in_thruster(cmd: float) -> ThrusterState:
    return ThrusterState(RPM_PER_COMMAND * cmd, 16.0, 0.2 + 10.0 * abs(cmd), 293.15)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_bus_arguments(parser)
    parser.add_argument("--esc-count", type=int, default=8)
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--status-rate", type=float, default=20.0)
    parser.add_argument("--command-timeout", type=float, default=0.5)
    parser.add_argument("--period", type=float, default=0.002, help="loop sleep, s")
    args = parser.parse_args()

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    opened = open_bus_from_args(args)
    thrusters = [stand_in_thruster(0.0)] * args.esc_count
    nodes = EscNodes(
        opened.bus,
        esc_indices=range(args.esc_count),
        state_provider=thrusters.__getitem__,
        status_rate_hz=args.status_rate,
        command_timeout_s=args.command_timeout,
        recorder=opened.recorder,
    )
    print("READY", flush=True)
    t0 = time.monotonic()
    try:
        while not stop:
            now = time.monotonic() - t0
            if now > args.duration:
                break
            nodes.poll(now)
            thrusters[:] = [stand_in_thruster(cmd) for cmd in nodes.commands(now)]
            nodes.publish(now)
            time.sleep(args.period)
        now = time.monotonic() - t0
        summary = {
            "raw_command_count": nodes.raw_command_count,
            "last_raw_command": list(nodes.last_raw_command.values) if nodes.last_raw_command else None,
            "commands": list(nodes.commands(now)),
            "protocol_errors": nodes.stats.protocol_errors,
            "frames_sent": nodes.stats.frames_sent,
            "bus": opened.config.describe(),
        }
    finally:
        opened.close()
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
