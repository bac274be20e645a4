"""A tiny scripted autopilot for plant process tests: ODOMETRY in over UDP, RawCommand out on CAN.

It answers every ODOMETRY with exactly one RawCommand (the lockstep contract) from a
fixed, deterministic law of the received state, so a lockstep run is repeatable.
"""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

import can

from protocols.canbus import MULTICAST_GROUP, MULTICAST_HOP_LIMIT
from protocols.dronecan import AUTOPILOT_NODE_ID, Decoder, int14_from_command, raw_command_frames
from protocols.dronecan_messages import EscStatus
from protocols.simlink import OdometryDecoder, SimState

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def can_port() -> int:
    """A udp_multicast port of this test's own, so parallel tests never share a bus."""
    return random.SystemRandom().randrange(40000, 60000)


def multicast_bus(port: int) -> can.BusABC:
    return can.Bus(interface="udp_multicast", channel=MULTICAST_GROUP, port=port, hop_limit=MULTICAST_HOP_LIMIT)


def plant_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "sitl.main", *args]


def start_plant(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        plant_command(*args), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": REPO},
    )


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> tuple[str, str]:
    """SIGTERM, wait, SIGKILL if needed; return (stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate(timeout=timeout_s)


@dataclass
class FakeAutopilot:
    """Answers ODOMETRY with RawCommand: depth hold to ``depth_m`` and a constant surge command."""

    sim_port: int
    can_port: int
    thrusters: int = 8
    depth_m: float = 2.0
    surge: float = 0.1

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", self.sim_port))
        self.bus = multicast_bus(self.can_port)
        self.decoder = OdometryDecoder()
        self.transfer_id = 0
        self.states: list[SimState] = []
        self.silent = False
        self.duplicate_first = False
        self.can_decoder = Decoder(local_node_ids=(AUTOPILOT_NODE_ID,))
        self.esc_status: dict[int, EscStatus] = {}

    def law(self, s: SimState) -> tuple[int, ...]:
        """Horizontal thrusters: constant surge; vertical: PD on depth (BlueROV2 Heavy: they push up)."""
        down = max(-1.0, min(1.0, 2.0 * (self.depth_m - s.position_ned_m[2]) - 1.0 * s.velocity_body_ms[2]))
        h = [self.surge, self.surge, -self.surge, -self.surge]
        v = [-down] * 4
        return tuple(int14_from_command(c) for c in (h + v)[: self.thrusters])

    def answer_one(self, timeout_s: float = 5.0) -> SimState | None:
        """Wait for one ODOMETRY and answer it (unless silent); None on timeout."""
        self.sock.settimeout(timeout_s)
        try:
            data, _ = self.sock.recvfrom(4096)
        except TimeoutError:
            return None
        states = self.decoder.decode(data)
        for s in states:
            self.states.append(s)
            copies = 2 if self.duplicate_first and len(self.states) == 1 else 1
            for copy in range(0 if self.silent else copies):
                if copy:
                    time.sleep(0.005)  # a late second answer, as to a re-sent ODOMETRY
                frames = raw_command_frames(self.law(s), source_node_id=AUTOPILOT_NODE_ID, transfer_id=self.transfer_id)
                for f in frames:
                    self.bus.send(can.Message(arbitration_id=f.can_id, data=f.data, is_extended_id=True))
                self.transfer_id = (self.transfer_id + 1) & 0x1F
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            got = self.can_decoder.push(msg.arbitration_id, bytes(msg.data), time.monotonic())
            if got is not None and isinstance(got.message, EscStatus):
                self.esc_status[got.message.esc_index] = got.message
        return states[-1] if states else None

    def run_until(self, time_s: float, proc: subprocess.Popen, wall_timeout_s: float = 60.0) -> SimState | None:
        """Answer until an ODOMETRY at time_s or later arrives (returned) or the plant exits (None)."""
        deadline = time.monotonic() + wall_timeout_s
        while time.monotonic() < deadline:
            s = self.answer_one(timeout_s=0.2)
            if s is not None and s.time_s >= time_s - 1e-9:
                return s
            if s is None and proc.poll() is not None:
                return None
        raise AssertionError(f"plant did not reach t = {time_s} s within {wall_timeout_s} s")

    def close(self) -> None:
        self.sock.close()
        self.bus.shutdown()
