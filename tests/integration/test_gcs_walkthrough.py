"""The README's "Using it" walkthrough, its uuv-gcs commands run one at a time as a user types them, against a
real-time stack (the plant and the autopilot as uuv-sim starts them): a `uuv-gcs session` keeps the vehicle's GCS
heartbeat alive, so it stays armed across commands and pauses longer than FS_GCS_TIMEOUT; after
`uuv-gcs session stop` the GCS failsafe is back and names the ground station it waits for.

Judged on what the stack's own monitor link (system id 253, not SYSID_MYGCS) hears: every HEARTBEAT from the
first armed one to the session's stop, and every STATUSTEXT. Wall-clock limits are generous (a loaded
2-core machine); none of them is a measurement.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tools.gcs_client import session as sessions
from tools.stack import BusChoice, Stack, StackConfig, free_udp_port

REPO = Path(__file__).resolve().parents[2]
MARKER = "Then, from another terminal, one command at a time:"
FS_GCS_TIMEOUT_S = 5.0  # the parameter's default (README parameter table)
PAUSE_S = FS_GCS_TIMEOUT_S + 2.0  # a user's pause between two commands, longer than the failsafe's timeout
COMMAND_WALL_LIMIT_S = 240.0
REFUSAL_WALL_LIMIT_S = 20.0  # start-up, a heartbeat, one target and its answer: far from goto's 60 s timeout
# `run lawnmower` as written flies about 3.5 minutes of survey; the test flies its first 30 s
SHORTENED = {("run", "lawnmower"): ["--duration", "30"]}


def readme_walkthrough() -> list[list[str]]:
    """The uuv-gcs command lines of the README's walkthrough, in order, comments dropped."""
    block = (REPO / "README.md").read_text(encoding="utf-8").split(MARKER, 1)[1].split("\n\n")[1]
    commands = []
    for line in block.splitlines():
        words = line.split("#", 1)[0].split()
        if words and words[0] == "uuv-gcs":
            commands.append(words[1:])
    return commands


def test_the_readme_walkthrough_starts_a_session_and_stops_it():
    commands = readme_walkthrough()
    assert commands[0] == ["session", "start"] and commands[-1] == ["session", "stop"]
    assert commands.index(["mode", "GUIDED"]) < commands.index(["arm"]) < commands.index(["goto", "2", "0", "3",
                                                                                            "--yaw", "90"])


class Watcher:
    """The monitor's view while the commands run: armed heartbeats and the texts."""

    def __init__(self, stack: Stack) -> None:
        self.stack = stack
        self.texts: list[str] = []
        self.armed_seen = False
        self.disarmed_while_armed_expected: list[float] = []
        self.expect_armed = False

    def poll(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        monitor = self.stack.monitor
        while time.monotonic() < end:
            self.stack.poll_monitor(0.05)
            self.texts.extend(t.text for t in monitor.take_statustexts())
            hb = monitor.telemetry().heartbeat
            if hb is None:
                continue
            if hb.armed:
                self.armed_seen = True
            elif self.expect_armed and self.armed_seen:
                self.disarmed_while_armed_expected.append(monitor.vehicle_time_s or 0.0)
            assert self.stack.check() is None, self.stack.check().describe()

    def run(self, port: int, words: list[str]) -> subprocess.CompletedProcess:
        argv = [sys.executable, "-m", "tools.gcs", "--connect", f"udpin:127.0.0.1:{port}", *words,
                *SHORTENED.get(tuple(words), [])]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        with subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) as proc:
            deadline = time.monotonic() + COMMAND_WALL_LIMIT_S
            while proc.poll() is None:
                if time.monotonic() > deadline:
                    proc.kill()
                    raise AssertionError(f"uuv-gcs {' '.join(words)} still running after {COMMAND_WALL_LIMIT_S} s")
                self.poll(0.2)
            out, err = proc.communicate()
        return subprocess.CompletedProcess(argv, proc.returncode, out, err)


@pytest.mark.slow
def test_the_readme_walkthrough_works_one_command_at_a_time_armed_across_pauses_beyond_fs_gcs_timeout(tmp_path):
    port = free_udp_port()
    config = StackConfig(log_dir=tmp_path / "run", clock="realtime", bus=BusChoice.parse("udp_multicast"),
                         gcs_links=(f"udpout:127.0.0.1:{port}",), log_rate_hz=10.0)
    connect = f"udpin:127.0.0.1:{port}"
    with Stack(config) as stack:
        try:
            stack.wait_healthy(90.0)
            watch = Watcher(stack)
            outputs = []
            before_stop = 0
            for words in readme_walkthrough():
                if words == ["session", "stop"]:
                    watch.expect_armed = False
                    before_stop = len(watch.texts)
                result = watch.run(port, words)
                outputs.append((words, result))
                assert result.returncode == 0, (words, result.stdout[-2000:], result.stderr[-2000:])
                if words == ["arm"]:
                    watch.expect_armed = True
                    watch.poll(PAUSE_S)  # the user pauses: longer than FS_GCS_TIMEOUT without a command
                if words[0] == "goto":  # not in the README: a target the vehicle refuses ends the command at once
                    start = time.monotonic()
                    refused = watch.run(port, ["goto", "0", "0", "-3"])
                    took = time.monotonic() - start
                    assert refused.returncode == 1 and took < REFUSAL_WALL_LIMIT_S, (took, refused.stderr)
                    assert "stopped: Target refused: depth -3.0 m above surface 0.0" in refused.stderr
            assert watch.armed_seen and not watch.disarmed_while_armed_expected, watch.disarmed_while_armed_expected
            session_texts = watch.texts[:before_stop]
            assert not any(t.startswith("Failsafe: GCS lost") or "heartbeat lost" in t for t in session_texts), \
                session_texts
            # every command after the first went through the session
            pid = next(r.stdout for w, r in outputs if w == ["session", "start"]).split()[2]
            through = [w for w, r in outputs if f"(through uuv-gcs session pid {pid})" in r.stdout]
            assert len(through) == len(outputs) - 2, [w for w, _ in outputs]  # not session start and stop
            goto = next(r.stdout for w, r in outputs if w[0] == "goto")
            assert "reached: the vehicle is at NED" in goto and "from the target NED    2.00    0.00    3.00 m" in goto
            attitude = next(r.stdout for w, r in outputs if w[0] == "attitude")
            assert "then held 20.0 s" in attitude or "then held 20.1 s" in attitude, attitude
            # the session stopped: the GCS failsafe is back, naming the id it waits for
            deadline = time.monotonic() + FS_GCS_TIMEOUT_S + 30.0
            while "Disarmed by failsafe: MYGCS 255 heartbeat lost" not in watch.texts:
                assert time.monotonic() < deadline, watch.texts[-10:]
                watch.poll(0.5)
            assert "MYGCS: 255, heartbeat lost" in watch.texts
            assert stack.status().last_failsafe[1] == "GCS lost, disarming"
        finally:
            left = sessions.find_session(connect)
            if left is not None:
                sessions.stop_session(left)
