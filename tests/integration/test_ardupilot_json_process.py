"""uuv-plant --ardupilot-json as a process, driven by a client written from ArduPilot's JSON readme.

The client plays ArduPilot SITL (libraries/SITL/examples/JSON/readme.md): binary servo packets to the
plant's UDP port, one JSON line back per packet. The plant runs under ``timeout`` and is stopped in
``finally`` whatever happens; every wait has a deadline.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tools.stack import free_udp_port

pytestmark = pytest.mark.slow

REPO = str(Path(__file__).resolve().parents[2])
RATE = 400
NEUTRAL = [1500] * 16
# ArduSub vectored_6dof (AP_Motors6DOF.cpp): motors 5..8 have throttle factor -1 and nothing but roll/pitch
# besides, so climbing (throttle > 0) drives their outputs negative: PWM below 1500 on channels 5..8 is "up"
UP = [1500] * 4 + [1300] * 4 + [1500] * 8


def servo_packet(frame_count: int, pwm, rate: int = RATE, magic: int | None = None) -> bytes:
    if magic is None:
        magic = 18458 if len(pwm) == 16 else 29569
    return struct.pack("<HHI", magic, rate, frame_count) + struct.pack(f"<{len(pwm)}H", *pwm)


class Sitl:
    """The SITL side: one UDP socket, sends servo packets, reads the JSON answers."""

    def __init__(self, port: int) -> None:
        self.target = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))

    def close(self) -> None:
        self.sock.close()

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def receive(self, timeout_s: float = 5.0) -> dict | None:
        self.sock.settimeout(timeout_s)
        try:
            data, peer = self.sock.recvfrom(4096)
        except TimeoutError:
            return None
        assert peer == self.target
        text = data.decode("ascii")
        assert text.endswith("\n") and text.strip().count("\n") == 0, repr(text)
        return json.loads(text)

    def frame(self, frame_count: int, pwm=NEUTRAL, rate: int = RATE) -> dict:
        self.send(servo_packet(frame_count, pwm, rate))
        answer = self.receive()
        assert answer is not None, f"no answer to frame {frame_count}"
        return answer


def start(port: int, err: Path, *extra: str) -> subprocess.Popen:
    cmd = ["timeout", "-s", "KILL", "240", sys.executable, "-m", "sitl.main", "--ardupilot-json", str(port),
           "--vehicle", "bluerov2_heavy", *extra]
    with open(err, "w") as f:  # the child writes to its own copy of the descriptor
        return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=f,
                                env={**os.environ, "PYTHONPATH": REPO})


def wait_listening(proc: subprocess.Popen, err: Path, port: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if f"waiting for ArduPilot SITL servo packets on UDP 127.0.0.1:{port}" in err.read_text():
            return
        if proc.poll() is not None:
            raise AssertionError(f"uuv-plant exited {proc.returncode}: {err.read_text()}")
        time.sleep(0.1)
    raise AssertionError(f"uuv-plant never listened: {err.read_text()}")


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    return proc.returncode


def test_the_plant_serves_sitls_json_interface_in_lockstep(tmp_path):
    port = free_udp_port()
    err = tmp_path / "plant.err"
    proc = start(port, err, "--initial-depth", "3")
    sitl = Sitl(port)
    try:
        wait_listening(proc, err, port)
        # new frames: the timestamp advances by exactly 1/frame_rate each, from the start
        answers = [sitl.frame(k) for k in range(40)]
        t = [a["timestamp"] for a in answers]
        assert t[0] == pytest.approx(1 / RATE, abs=1e-12)
        assert all(b - a == pytest.approx(1 / RATE, abs=1e-12) for a, b in zip(t, t[1:]))
        for a in answers:
            assert set(a) >= {"timestamp", "imu", "position", "velocity", "quaternion"}
            assert math.fsum(q * q for q in a["quaternion"]) == pytest.approx(1.0, abs=1e-9)
        # at rest, level: the accelerometer reads "up", [0, 0, -g] (the heavy sinks slowly: 0.03 m/s^2 less)
        assert answers[-1]["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -9.81], abs=0.05)
        assert answers[-1]["imu"]["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
        assert answers[-1]["position"] == pytest.approx([0.0, 0.0, 3.0], abs=0.01)
        assert "rng_1" not in answers[-1]  # no --floor-depth: no sea floor to range

        # a repeated frame_count is answered again, not stepped
        again = sitl.frame(39)
        assert again["timestamp"] == t[-1] and again["position"] == answers[-1]["position"]

        # malformed datagrams: no answer, no crash; the next good packet is answered where the run was
        bad = [servo_packet(40, NEUTRAL, magic=12345), servo_packet(40, NEUTRAL)[:20], servo_packet(40, NEUTRAL, 0),
               servo_packet(40, NEUTRAL, magic=12345)]
        for datagram in bad:
            sitl.send(datagram)
        assert sitl.receive(timeout_s=0.5) is None
        assert sitl.frame(40)["timestamp"] == pytest.approx(t[-1] + 1 / RATE, abs=1e-12)
        # 32 channels (SERVO_32_ENABLE) are served as well
        assert sitl.frame(41, NEUTRAL * 2)["timestamp"] == pytest.approx(t[-1] + 2 / RATE, abs=1e-12)

        # SITL restarted (frame_count back to 0): the plant starts again; 1 s neutral, then 1 s of "up"
        z = {}
        for name, pwm in (("neutral", NEUTRAL), ("up", UP)):
            first = sitl.frame(0, pwm)
            assert first["timestamp"] == pytest.approx(1 / RATE, abs=1e-12)
            assert first["position"] == pytest.approx([0.0, 0.0, 3.0], abs=1e-4)
            for k in range(1, RATE):
                last = sitl.frame(k, pwm)
            assert last["timestamp"] == pytest.approx(1.0, abs=1e-9)
            z[name] = last["position"][2]
        assert z["up"] < z["neutral"] - 0.1, z
        assert last["velocity"][2] < -0.1  # rising: NED down velocity negative
        assert stop(proc) == 0
    finally:
        stop(proc)
        sitl.close()
    text = err.read_text()
    # each kind of bad datagram logged once, all counted in the stop line
    assert text.count("magic 12345 is not ArduPilot SITL's") == 1, text
    assert text.count("20 bytes") == 1 and text.count("frame_rate is 0") == 1, text
    assert "4 malformed datagrams dropped (frame_rate 1, magic 2, size 1)" in text, text
    assert "2 SITL restarts" in text and "1 repeated" in text, text


def test_a_floor_gives_rng_1_and_a_vehicle_of_another_layout_is_refused(tmp_path):
    port = free_udp_port()
    err = tmp_path / "plant.err"
    proc = start(port, err, "--initial-depth", "2", "--floor-depth", "12.5")
    sitl = Sitl(port)
    try:
        wait_listening(proc, err, port)
        a = sitl.frame(0)
        assert a["rng_1"] == pytest.approx(12.5 - a["position"][2], abs=1e-9)
        assert a["rng_1"] == pytest.approx(10.5, abs=1e-3)
    finally:
        stop(proc)
        sitl.close()
    # a vehicle file whose thrusters are not ArduSub's vectored_6dof: exit 2 naming the file
    heavy = (Path(REPO) / "uuv_autopilot" / "vehicles" / "bluerov2_heavy.toml").read_text()
    flipped = tmp_path / "flipped.toml"
    flipped.write_text(heavy.replace("direction = [0.0, 0.0, -1.0]                          # up [A]",
                                     "direction = [0.0, 0.0, 1.0]", 1))
    assert flipped.read_text() != heavy
    done = subprocess.run(["timeout", "-s", "KILL", "120", sys.executable, "-m", "sitl.main", "--ardupilot-json",
                           str(free_udp_port()), "--vehicle", str(flipped)],
                          cwd=REPO, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": REPO})
    assert done.returncode == 2, done.stderr
    assert f"{flipped}: vehicle bluerov2_heavy does not match ArduSub's vectored_6dof" in done.stderr
    assert "channel 5" in done.stderr
