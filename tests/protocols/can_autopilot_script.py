"""Autopilot-side test peer: a CanLink sending RawCommand for a few seconds (wall-clock time).

    python tests/protocols/can_autopilot_script.py --can-interface socketcan --can-channel vcan0 \
        --esc-count 8 --rate 50 --duration 5

Sends values[i] = (i + 1) * 500 * (-1)**i at ``--rate`` Hz (``command_values``), polls
the bus, prints ``READY`` once the bus is open and after ``--duration`` seconds one
JSON line: {"commands_sent", "escs": [{"esc_index", "state", "node_id", "rpm",
"voltage_v", "current_a", "temperature_k", "health"}...], "stats": {...}, "bus"}.
"""

import argparse
import json
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from protocols.canbus import add_bus_arguments, open_bus_from_args  # noqa: E402
from uuv_autopilot.can_link import CanLink  # noqa: E402


def command_values(esc_count: int) -> tuple[int, ...]:
    return tuple((i + 1) * 500 * (-1) ** i for i in range(esc_count))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_bus_arguments(parser)
    parser.add_argument("--esc-count", type=int, default=8)
    parser.add_argument("--rate", type=float, default=50.0, help="RawCommand rate, Hz")
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--status-timeout", type=float, default=0.5)
    args = parser.parse_args()

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    opened = open_bus_from_args(args)
    link = CanLink(opened.bus, outputs=(), esc_count=args.esc_count, status_timeout_s=args.status_timeout,
                   recorder=opened.recorder)
    values = command_values(args.esc_count)
    period = 1.0 / args.rate
    sent = 0
    print("READY", flush=True)
    t0 = time.monotonic()
    next_send = 0.0
    try:
        while not stop:
            now = time.monotonic() - t0
            if now > args.duration:
                break
            if now >= next_send:
                link.send_command(values, now)
                sent += 1
                next_send += period
            link.poll(now)
            time.sleep(min(0.002, period / 4))
        now = time.monotonic() - t0
        link.poll(now)
        escs = [
            {
                "esc_index": s.esc_index,
                "state": s.state.value,
                "node_id": s.node_id,
                "rpm": s.rpm,
                "voltage_v": s.voltage_v,
                "current_a": s.current_a,
                "temperature_k": s.temperature_k,
                "health": None if s.health is None else s.health.name,
            }
            for s in link.escs(now)
        ]
        stats = link.stats
        summary = {
            "commands_sent": sent,
            "escs": escs,
            "stats": {
                "frames_sent": stats.frames_sent,
                "frames_received": stats.frames_received,
                "transfers_received": stats.transfers_received,
                "protocol_errors": stats.protocol_errors,
            },
            "bus": opened.config.describe(),
        }
        link.close(now)
    finally:
        opened.close()
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
