"""Mission clients users run, driven as their users drive them: a pymavlink script and MAVProxy's console.

- :func:`pymavlink_upload` is the loop a pymavlink script runs to upload a
  :class:`pymavlink.mavwp.MAVWPLoader` (a QGC WPL 110 file as mavwp reads
  it): MISSION_COUNT, then each MISSION_REQUEST_INT (answered with
  MISSION_ITEM_INT, x and y in 1e-7 degrees for a command with a location) or
  legacy MISSION_REQUEST (answered with the file's MISSION_ITEM), until the
  MISSION_ACK. :func:`pymavlink_download` reads the mission back
  (MISSION_REQUEST_LIST, MISSION_REQUEST_INT for each seq, MISSION_ACK) into a
  MAVWPLoader, which ``save`` writes as WPL 110 again.
- :class:`MavproxyConsole` is ``mavproxy.py`` as a child process whose stdin
  is its console: a command is a line written to it, as a user types it, and
  what MAVProxy prints is read line by line with the time each line arrived.

tests/integration/test_mission_clients.py and uuv-bench's mission section
(tools.mission_bench) use them against a running stack. Every wait has a
deadline and raises :class:`MissionClientError` saying what did not come.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocols.errors import LinkError

ITEM_TIMEOUT_S = 5.0  # a client waits this long for the vehicle's next request before giving up
MISSION_TYPE_MISSION = 0


class MissionClientError(LinkError):
    """A mission client did not get what it waited for; the message says what and after how long."""


def has_location(command: int) -> bool:
    """pymavlink's own word on whether a command carries a location (as MAVProxy asks it)."""
    from pymavlink import mavutil

    entry = mavutil.mavlink.enums["MAV_CMD"].get(command)
    return bool(getattr(entry, "has_location", True)) if entry is not None else False


@dataclass(frozen=True)
class Upload:
    """How an upload ended: the MISSION_ACK's result, wall seconds from MISSION_COUNT to it, requests answered."""

    result: int
    seconds: float
    requests: int
    legacy_requests: int


def _mission_item_int(mav: Any, w: Any, target: tuple[int, int]) -> Any:
    scale = 1e7 if has_location(w.command) else 1.0
    return mav.mission_item_int_encode(target[0], target[1], w.seq, w.frame, w.command, w.current, w.autocontinue,
                                       w.param1, w.param2, w.param3, w.param4, round(w.x * scale), round(w.y * scale),
                                       w.z, MISSION_TYPE_MISSION)


def _for_us(conn: Any, msg: Any, target: tuple[int, int]) -> bool:
    return (msg.get_srcSystem() == target[0] and getattr(msg, "target_system", conn.source_system)
            == conn.source_system)


def drain(conn: Any) -> int:
    """Drop what waits in conn's socket (telemetry since it was last read, a request or ACK of an earlier
    transfer), so that a full receive buffer does not drop the answer to what is sent next; how many dropped."""
    dropped = 0
    while conn.recv_match(blocking=False) is not None:
        dropped += 1
    return dropped


def pymavlink_upload(conn: Any, loader: Any, target: tuple[int, int] = (1, 1), *,
                     item_timeout_s: float = ITEM_TIMEOUT_S) -> Upload:
    """Upload every item of loader through conn (a mavutil connection), answering the vehicle's requests."""
    kinds = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]
    drain(conn)
    t0 = time.monotonic()
    conn.mav.mission_count_send(target[0], target[1], loader.count(), MISSION_TYPE_MISSION)
    requests = legacy = 0
    last = time.monotonic()
    while True:
        msg = conn.recv_match(type=kinds, blocking=True, timeout=0.2)
        if msg is None or not _for_us(conn, msg, target):
            if time.monotonic() - last > item_timeout_s:
                raise MissionClientError(f"upload of {loader.count()} items: no request or MISSION_ACK from system "
                                         f"{target[0]} for {item_timeout_s:g} s after {requests} requests")
            continue
        last = time.monotonic()
        if msg.get_type() == "MISSION_ACK":
            return Upload(msg.type, last - t0, requests, legacy)
        if not 0 <= msg.seq < loader.count():
            raise MissionClientError(f"the vehicle asked for item {msg.seq} of {loader.count()}")
        requests += 1
        w = loader.wp(msg.seq)
        if msg.get_type() == "MISSION_REQUEST":
            legacy += 1
            w.target_system, w.target_component = target
            conn.mav.send(w)
        else:
            conn.mav.send(_mission_item_int(conn.mav, w, target))


def pymavlink_download(conn: Any, target: tuple[int, int] = (1, 1), *, timeout_s: float = ITEM_TIMEOUT_S) -> Any:
    """The vehicle's mission as a MAVWPLoader of MISSION_ITEMs (degrees for a location, as mavwp keeps them)."""
    from pymavlink import mavutil, mavwp

    def wait(kind: str, seq: int | None = None) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = conn.recv_match(type=[kind, "MISSION_ACK"], blocking=True, timeout=0.2)
            if msg is None or not _for_us(conn, msg, target):
                continue
            if msg.get_type() == "MISSION_ACK":
                raise MissionClientError(f"download: the vehicle answered MISSION_ACK {msg.type} instead of {kind}")
            if seq is None or msg.seq == seq:
                return msg
        raise MissionClientError(f"download: no {kind}" + (f" {seq}" if seq is not None else "") +
                                 f" within {timeout_s:g} s")

    drain(conn)
    conn.mav.mission_request_list_send(target[0], target[1], MISSION_TYPE_MISSION)
    count = wait("MISSION_COUNT").count
    loader = mavwp.MAVWPLoader(target_system=target[0], target_component=target[1])
    for seq in range(count):
        conn.mav.mission_request_int_send(target[0], target[1], seq, MISSION_TYPE_MISSION)
        m = wait("MISSION_ITEM_INT", seq)
        scale = 1e-7 if has_location(m.command) else 1.0
        loader.add(mavutil.mavlink.MAVLink_mission_item_message(
            target[0], target[1], m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
            m.param4, m.x * scale, m.y * scale, m.z, m.mission_type))
    conn.mav.mission_ack_send(target[0], target[1], 0, MISSION_TYPE_MISSION)
    return loader


def mavproxy_argv(master: str, state_dir: Path) -> list[str]:
    """mavproxy.py as a user starts it, run by this interpreter; logs and state under state_dir."""
    script = Path(sys.executable).parent / "mavproxy.py"
    found = str(script) if script.exists() else shutil.which("mavproxy.py")
    if found is None:
        raise MissionClientError("mavproxy.py not found: pip install MAVProxy (the test extras have it)")
    return [sys.executable, found, f"--master={master}", f"--state-basedir={state_dir}", "--aircraft=uuv"]


class MavproxyConsole:
    """mavproxy.py with its console on a pipe: :meth:`command` types a line, :meth:`wait` reads what it printed."""

    def __init__(self, master: str, state_dir: Path) -> None:
        state_dir.mkdir(parents=True, exist_ok=True)
        self.transcript_path = state_dir / "console.txt"
        self._transcript = open(self.transcript_path, "w", encoding="utf-8")
        self.lines: list[tuple[float, str]] = []
        self._queue: queue.Queue[tuple[float, str] | None] = queue.Queue()
        env = dict(os.environ, PYTHONUNBUFFERED="1")  # lines as they are printed, so their times are true
        self.proc = subprocess.Popen(mavproxy_argv(master, state_dir), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, cwd=state_dir, env=env,
                                     start_new_session=True)
        self._reader = threading.Thread(target=self._read, name="mavproxy-console", daemon=True)
        self._reader.start()
        self._seen = 0

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._queue.put((time.monotonic(), line.rstrip("\n")))
        self._queue.put(None)

    def _take(self, timeout_s: float) -> bool:
        try:
            got = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return True
        if got is None:
            return False
        self.lines.append(got)
        self._transcript.write(f"{got[0]:.3f} {got[1]}\n")
        self._transcript.flush()
        return True

    def command(self, text: str) -> float:
        """Type one console command; the time it was sent."""
        if self.proc.poll() is not None or self.proc.stdin is None:
            raise MissionClientError(f"MAVProxy exited ({self.proc.returncode}) before {text!r}; see "
                                     f"{self.transcript_path}")
        t = time.monotonic()
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        return t

    def wait(self, pattern: str, timeout_s: float = 30.0, *, anywhere: bool = False) -> tuple[float, re.Match[str]]:
        """The next printed line (after the last one a wait returned) matching pattern: (arrival time, match).

        anywhere: any line printed since the start, and the place of the next wait stays where it was.
        """
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        scanned = 0 if anywhere else self._seen
        while True:
            while scanned < len(self.lines):
                t, line = self.lines[scanned]
                scanned += 1
                m = rx.search(line)
                if m is not None:
                    if not anywhere:
                        self._seen = scanned
                    return t, m
            left = deadline - time.monotonic()
            if left <= 0:
                tail = "\n  ".join(line for _, line in self.lines[-15:])
                raise MissionClientError(f"MAVProxy printed nothing matching {pattern!r} within {timeout_s:g} s; "
                                         f"last lines:\n  {tail}")
            if not self._take(min(0.2, left)):
                raise MissionClientError(f"MAVProxy exited ({self.proc.poll()}) waiting for {pattern!r}; see "
                                         f"{self.transcript_path}")

    def printed(self, pattern: str) -> list[str]:
        """Every line printed so far that matches pattern."""
        while not self._queue.empty() and self._take(0.0):
            pass
        rx = re.compile(pattern)
        return [line for _, line in self.lines if rx.search(line)]

    def close(self) -> None:
        """Stop MAVProxy (its process group: it is the only member) and close the transcript."""
        try:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGTERM)
                try:
                    self.proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                    self.proc.wait(timeout=5.0)
        finally:
            if self.proc.stdin is not None:
                try:
                    self.proc.stdin.close()
                except OSError:
                    pass
            self._transcript.close()

    def __enter__(self) -> MavproxyConsole:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
