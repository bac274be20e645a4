"""The two peers of the VM CAN test, run as separate processes on one bus.

    python can_vm_peer.py autopilot --summary FILE --stop-file FILE [--ready-file FILE] [--steps N] [--rate-hz R]
                                    [--timeout-s T] [CAN flags]
    python can_vm_peer.py esc --summary FILE --stop-file FILE [--ready-file FILE] [--timeout-s T] [CAN flags]

``autopilot`` is a CanLink (node 10): once the ready file exists, it broadcasts
all-zero RawCommands (disarmed), at least ``MIN_ZEROS`` of them (however slow its loop),
for ``--arm-after-s`` and until all ESCs are alive,
then ``command_pattern(k)`` for k = 0..N-1 at ``rate_hz``, polling ESC Status and
NodeStatus; it records every ESC Status update it sees, creates the stop file,
announces MODE_OFFLINE and writes its JSON summary.
``esc`` is EscNodes for esc indices 0..7 (nodes 20..27) whose fake thrusters spin at
``rpm_for_value(raw value)`` of the command each ESC applies (0 after the command
timeout); it creates the ready file once its bus is open, records every RawCommand
it receives and stops when the stop file appears. ``--timeout-s`` is the ESC command
timeout, or the autopilot's Status timeout (an emulated guest stalls for most of a
second at times). Both stop with exit status 2 after ``--max-s`` or on SIGTERM/SIGINT.

Each peer measures its own stalls: of every gap between two passes of its loop, what
goes beyond ``PASS_S`` (a normal pass with its sleep), as [start, end] on the guest's
CLOCK_REALTIME, the clock candump stamps the recording with, so the host can tell a
pause (or a crawl) of the guest from a defect.

The bus is the project's default (socketcan on vcan0 where it exists) unless the
CAN flags of protocols.canbus say otherwise. The host test imports the pattern
functions from here, so both sides agree on what was sent.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sys
import time

from protocols import canbus
from protocols.canbus import OpenedBus, add_bus_arguments, open_bus_from_args
from protocols.dronecan import AUTOPILOT_NODE_ID, NODE_OFFLINE_TIMEOUT_S, command_from_int14
from sitl.esc_node import EscNodes, ThrusterState
from uuv_autopilot.can_link import CanLink

ESC_COUNT = 8
RPM_AT_FULL_COMMAND = 12000  # > 8191, so distinct raw values give distinct rpm
VOLTAGE_V = 16.0
CURRENT_AT_FULL_COMMAND_A = 20.0
TEMPERATURE_BASE_K = 293.0
# The loops pass every 10-20 ms: time between two passes beyond this is a stall (the process could not run).
PASS_S = 0.05
# A stalled peer must not lose frames in the kernel: its socket holds seconds of the bus, as candump's does.
SOCKET_BUFFER_BYTES = 8 * 1024 * 1024
MIN_ZEROS = 2
SO_RCVBUFFORCE = 33  # Linux asm-generic/socket.h; Python's socket module does not name it

# Edge values first (full scale both ways, zero, +-1), then a triangle wave per thruster.
_EDGE_COMMANDS = (
    (8191, -8191, 0, 1, -1, 4096, -4096, 8190),
    (-8191, 8191, 1, 0, 8190, -1, 4095, -4095),
)
_TRIANGLE_STEP = 331
_TRIANGLE_PHASE = 4096


def command_pattern(k: int) -> tuple[int, ...]:
    """The k-th RawCommand the autopilot sends (k >= 0), one int14 per esc index."""
    if k < len(_EDGE_COMMANDS):
        return _EDGE_COMMANDS[k]
    values = []
    for i in range(ESC_COUNT):
        t = (k * _TRIANGLE_STEP + i * _TRIANGLE_PHASE) % 32764
        values.append(t - 8191 if t <= 16382 else 24573 - t)
    return tuple(values)


def rpm_for_value(value: int) -> int:
    """The rpm the fake thruster reports while its ESC applies raw command ``value``."""
    return round(command_from_int14(value) * RPM_AT_FULL_COMMAND)


class _Stop(Exception):
    pass


def _on_signal(signum, frame):
    raise _Stop(f"signal {signum}")


def _write_json(path: str, data: dict) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f)
    os.replace(tmp, path)


class Stalls:
    """Where one loop could not run: of each gap between passes, the part beyond PASS_S, on the guest's
    CLOCK_REALTIME (candump's clock)."""

    def __init__(self) -> None:
        self.gaps: list[list[float]] = []
        self._last: float | None = None

    def tick(self) -> float:
        """Mark a pass of the loop; return the wall time of it."""
        now = time.time()
        if self._last is not None and now - self._last > PASS_S:
            self.gaps.append([self._last + PASS_S, now])
        self._last = now
        return now


def _sleep_until(deadline_s: float) -> None:
    delay = deadline_s - time.monotonic()
    if delay > 0:
        time.sleep(delay)


def run_autopilot(args: argparse.Namespace, opened: OpenedBus) -> dict:
    start_s = time.monotonic()
    while args.ready_file and not os.path.exists(args.ready_file):
        if time.monotonic() - start_s > args.max_s:
            return {"outcome": f"no ready file {args.ready_file} after {args.max_s} s"}
        time.sleep(0.05)
    link = CanLink(opened.bus, outputs=(), esc_count=ESC_COUNT, status_timeout_s=args.timeout_s,
                   node_offline_timeout_s=max(args.timeout_s, NODE_OFFLINE_TIMEOUT_S))
    stalls = Stalls()
    start_wall = stalls.tick()
    period_s = 1.0 / args.rate_hz
    start_s = time.monotonic()
    seen_status_s = [None] * ESC_COUNT
    observed_rpm = [[] for _ in range(ESC_COUNT)]
    zeros = sent = polls = 0
    lost_during_pattern = []
    armed_after_s = None
    next_s = start_s
    outcome = "ok"

    def poll(now_s: float) -> None:
        link.poll(now_s)
        for snap in link.escs(now_s):
            if snap.last_status_s is not None and snap.last_status_s != seen_status_s[snap.esc_index]:
                seen_status_s[snap.esc_index] = snap.last_status_s
                observed_rpm[snap.esc_index].append(snap.rpm)

    while sent < args.steps:
        wall = stalls.tick()
        now_s = time.monotonic()
        if now_s - start_s > args.max_s:
            outcome = f"gave up after {args.max_s} s: {zeros} zeros and {sent} pattern commands sent"
            break
        poll(now_s)
        if armed_after_s is None:
            if zeros >= MIN_ZEROS and now_s - start_s >= args.arm_after_s and link.all_alive(now_s):
                armed_after_s = now_s - start_s
            else:
                link.send_zero(now_s)
                zeros += 1
        if armed_after_s is not None:
            polls += 1
            lost = link.lost_escs(now_s)
            if lost:
                lost_during_pattern.append([sent, round(now_s - start_s, 3), list(lost), wall])
            link.send_command(command_pattern(sent), now_s)
            sent += 1
        # A late loop (guest pauses) skips ahead instead of bursting to catch up.
        next_s = next_s + period_s if next_s + period_s > now_s else now_s + period_s
        _sleep_until(next_s)
    end_wall = stalls.tick()
    end_s = time.monotonic()
    poll(end_s)
    escs = [
        {
            "esc_index": s.esc_index,
            "state": s.state.value,
            "node_id": s.node_id,
            "rpm": s.rpm,
            "voltage_v": s.voltage_v,
            "health": None if s.health is None else s.health.name,
            "mode": None if s.mode is None else s.mode.name,
        }
        for s in link.escs(end_s)
    ]
    open(args.stop_file, "w").close()
    link.close(end_s)
    stats = link.stats
    return {
        "outcome": outcome,
        "bus": opened.config.describe(),
        "interface": opened.config.interface,
        "channel": opened.config.channel,
        "zeros_sent": zeros,
        "pattern_sent": sent,
        "armed_after_s": armed_after_s,
        "pattern_duration_s": end_s - start_s - (armed_after_s or 0.0),
        "start_wall": start_wall,
        "end_wall": end_wall,
        "stalls": stalls.gaps,
        "polls_during_pattern": polls,
        "lost_during_pattern": lost_during_pattern,
        "escs": escs,
        "observed_rpm": observed_rpm,
        "frames_sent": stats.frames_sent,
        "frames_received": stats.frames_received,
        "transfers_received": stats.transfers_received,
        "protocol_errors": stats.protocol_errors,
        "last_protocol_error": stats.last_protocol_error,
        "foreign_esc_status": stats.foreign_esc_status,
    }


def run_esc(args: argparse.Namespace, opened: OpenedBus) -> dict:
    clock = [time.monotonic()]
    received: list[list[int]] = []
    status_counts = [0] * ESC_COUNT

    def thruster_state(esc_index: int) -> ThrusterState:
        snap = nodes.snapshot(esc_index, clock[0])
        value = 0 if snap.timed_out or snap.raw_value is None else snap.raw_value
        status_counts[esc_index] += 1
        return ThrusterState(
            rpm=rpm_for_value(value),
            voltage_v=VOLTAGE_V,
            current_a=abs(snap.command) * CURRENT_AT_FULL_COMMAND_A,
            temperature_k=TEMPERATURE_BASE_K + esc_index,
        )

    nodes = EscNodes(
        opened.bus,
        esc_indices=range(ESC_COUNT),
        state_provider=thruster_state,
        command_source_node_id=AUTOPILOT_NODE_ID,
        command_timeout_s=args.timeout_s,
        on_raw_command=lambda message, now_s: received.append(list(message.values)),
    )
    stalls = Stalls()
    if args.ready_file:
        open(args.ready_file, "w").close()
    start_s = clock[0]
    start_wall = stalls.tick()
    outcome = "ok"
    while not os.path.exists(args.stop_file):
        stalls.tick()
        now_s = clock[0] = time.monotonic()
        if now_s - start_s > args.max_s:
            outcome = f"no stop file after {args.max_s} s"
            break
        nodes.poll(now_s)
        nodes.publish(now_s)
        _sleep_until(now_s + args.loop_s)
    end_wall = stalls.tick()
    end_s = time.monotonic()
    nodes.poll(end_s)  # the last RawCommands may have arrived with the stop file
    return {
        "outcome": outcome,
        "bus": opened.config.describe(),
        "node_ids": list(nodes.node_ids),
        "esc_indices": list(nodes.esc_indices),
        "received": received,
        "raw_command_count": nodes.raw_command_count,
        "status_published": status_counts,
        "error_counts": [nodes.snapshot(i, end_s).error_count for i in range(ESC_COUNT)],
        "run_s": end_s - start_s,
        "start_wall": start_wall,
        "end_wall": end_wall,
        "stalls": stalls.gaps,
        "frames_sent": nodes.stats.frames_sent,
        "protocol_errors": nodes.stats.protocol_errors,
        "last_protocol_error": nodes.stats.last_protocol_error,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("role", choices=("autopilot", "esc"))
    parser.add_argument("--summary", required=True, help="JSON summary written at the end")
    parser.add_argument("--stop-file", required=True, help="the autopilot creates it when done; the ESCs stop on it")
    parser.add_argument("--ready-file", help="the ESCs create it once their bus is open; the autopilot waits for it")
    parser.add_argument("--timeout-s", type=float, default=0.5,
                        help="ESC command timeout (esc) or ESC Status timeout (autopilot)")
    parser.add_argument("--steps", type=int, default=200, help="pattern commands to send (autopilot)")
    parser.add_argument("--arm-after-s", type=float, default=0.3, help="send zeros at least this long (autopilot)")
    parser.add_argument("--rate-hz", type=float, default=50.0, help="RawCommand rate (autopilot)")
    parser.add_argument("--loop-s", type=float, default=0.01, help="poll/publish period (esc)")
    parser.add_argument("--max-s", type=float, default=40.0, help="give up after this long (exit status 2)")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    opened = open_bus_from_args(args)
    if opened.config.interface == "socketcan":
        # root in the guest: SO_RCVBUFFORCE goes past net.core.rmem_max, as candump -r does
        opened.bus.socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, SOCKET_BUFFER_BYTES)
    try:
        summary = (run_autopilot if args.role == "autopilot" else run_esc)(args, opened)
    except _Stop as ex:
        summary = {"outcome": f"stopped by {ex}"}
    finally:
        opened.close()
    # the checkout whose code ran: the host checks it is its own (the guest sees the host's whole root)
    summary["repo"] = os.path.dirname(os.path.dirname(os.path.abspath(canbus.__file__)))
    _write_json(args.summary, summary)
    return 0 if summary["outcome"] == "ok" else 2


if __name__ == "__main__":
    sys.exit(main())
