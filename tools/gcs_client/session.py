"""A background ground-station session: keeps the vehicle's GCS heartbeat alive between one-shot uuv-gcs commands.

Why. With FS_GCS_ENABLE 2 (disarm, ArduSub's behaviour) a vehicle disarms
FS_GCS_TIMEOUT after the last heartbeat of SYSID_MYGCS; each one-shot
``uuv-gcs`` command sends heartbeats only while it runs, so a walkthrough
typed one command at a time loses the vehicle between commands. A real
ground station stays connected; the session is that, in the background, for
commands that stay one-shot (each with its own exit code, scriptable).

What it is. One process (``python -m tools.gcs_client.session``) that owns
the vehicle link (the user's ``--connect``, default udpin:127.0.0.1:14550),
sends the GCS HEARTBEAT (MAV_TYPE_GCS, the given system id; signed with a key
when given, on its own signing link id) once per wall second, and relays
MAVLink datagrams unchanged: from the vehicle to every command heard within
:data:`CLIENT_TIMEOUT_S`, from each command to the vehicle. Commands find it
through its session file (:func:`find_session`) and talk to it as to a vehicle
on ``udpout:127.0.0.1:PORT``, so nothing else in the client changes. The
vehicle sees one ground station whose heartbeat never stops while the
session runs: ``uuv-gcs session stop`` gives the GCS failsafe back.

Files, in :func:`session_dir` (``$UUV_GCS_SESSION_DIR``, else
``$XDG_RUNTIME_DIR/uuv-gcs``, else ``~/.local/state/uuv-gcs``), one pair per
--connect: ``session-<connect>.json`` (pid, the relay port, ...), written
atomically once the sockets are bound and removed at exit, and
``session-<connect>.log`` (the session's stderr). A file whose process is gone
is stale and removed when found.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS, MavState
from protocols.errors import ConfigError, LinkError
from protocols.mavlink_signing import read_key_file, signing_timestamp_now
from tools.gcs_client.connection import GCS_COMPONENT_ID, GCS_SYSTEM_ID, MAX_DATAGRAM_BYTES
from uuv_autopilot.gcs_link import LinkSpec

HEARTBEAT_PERIOD_S = 1.0
CLIENT_TIMEOUT_S = 10.0  # a command sends its own heartbeat every second: quiet this long, it is gone
SIGNING_LINK_ID = 2  # the commands sign on link id 1: separate timestamp streams at the vehicle
START_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 5.0
MODULE = "tools.gcs_client.session"


@dataclass(frozen=True)
class SessionInfo:
    """What a session file says."""

    pid: int
    connect: str  # the vehicle link the session owns
    relay_port: int  # commands send to 127.0.0.1:relay_port
    system_id: int
    started_unix_s: float
    log_path: str

    @property
    def relay(self) -> str:
        """The --connect a command uses to talk through the session."""
        return f"udpout:127.0.0.1:{self.relay_port}"


def session_dir() -> Path:
    override = os.environ.get("UUV_GCS_SESSION_DIR")
    if override:
        return Path(override)
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        return Path(runtime) / "uuv-gcs"
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "uuv-gcs"


def _slug(connect: str) -> str:
    return str(_parse(connect)).replace(":", "_")


def session_path(connect: str) -> Path:
    return session_dir() / f"session-{_slug(connect)}.json"


def log_path(connect: str) -> Path:
    return session_dir() / f"session-{_slug(connect)}.log"


def _parse(connect: str) -> LinkSpec:
    try:
        return LinkSpec.parse(connect)
    except ConfigError as ex:
        raise ValueError(str(ex).replace("GCS link", "--connect")) from None


def _is_session_process(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # alive, another user's
    cmdline = Path(f"/proc/{pid}/cmdline")
    if cmdline.exists():  # a reused pid is not our session
        try:
            return MODULE.encode() in cmdline.read_bytes()
        except OSError:
            return False
    return True


def read_session(path: Path) -> SessionInfo | None:
    try:
        return SessionInfo(**json.loads(path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, TypeError) as ex:
        raise ConfigError(f"session file {path} is damaged ({ex}); remove it") from None


def find_session(connect: str) -> SessionInfo | None:
    """The running session that owns connect, None when there is none (a stale file is removed)."""
    path = session_path(connect)
    info = read_session(path)
    if info is None:
        return None
    if _is_session_process(info.pid):
        return info
    path.unlink(missing_ok=True)
    return None


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def start_session(connect: str, *, system_id: int = GCS_SYSTEM_ID, signing_key_path: str | None = None,
                  timeout_s: float = START_TIMEOUT_S) -> SessionInfo:
    """Start a session process for connect and return it once its sockets are bound.

    LinkError (with the session's own error) when it cannot bind or dies first.
    """
    _parse(connect)
    directory = session_dir()
    directory.mkdir(parents=True, exist_ok=True)
    path, log = session_path(connect), log_path(connect)
    argv = [sys.executable, "-m", MODULE, "--connect", connect, "--sysid", str(system_id), "--file", str(path)]
    if signing_key_path:
        argv += ["--signing-key", signing_key_path]
    with open(log, "wb") as err:
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=err, stderr=err, start_new_session=True,
                                cwd=str(directory))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        info = read_session(path)
        if info is not None and info.pid == proc.pid:
            # a long-lived caller (a test, a script's own process) reaps it when it ends: no zombie
            threading.Thread(target=proc.wait, name="uuv-gcs session reaper", daemon=True).start()
            return info
        if proc.poll() is not None:
            tail = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()[-1:] or ["no output"]
            raise LinkError(f"the session could not start: {tail[0]} (log {log})")
        time.sleep(0.02)
    proc.kill()
    proc.wait(timeout=5.0)
    raise LinkError(f"the session did not start within {timeout_s:g} s (log {log})")


def stop_session(info: SessionInfo, timeout_s: float = STOP_TIMEOUT_S) -> bool:
    """SIGTERM the session and wait until it is gone; True when it stopped (False: it was gone already)."""
    try:
        os.kill(info.pid, signal.SIGTERM)
    except ProcessLookupError:
        return False
    deadline = time.monotonic() + timeout_s
    while _is_session_process(info.pid):
        if time.monotonic() > deadline:
            os.kill(info.pid, signal.SIGKILL)
            break
        time.sleep(0.02)
    session_path(info.connect).unlink(missing_ok=True)
    return True


class Relay:
    """The session's sockets and loop (module docstring); :meth:`run` until :attr:`stop` is set."""

    def __init__(self, connect: str, *, system_id: int = GCS_SYSTEM_ID, signing_key: bytes | None = None) -> None:
        self.spec = _parse(connect)
        self.vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.spec.mode == "udpin":
                self.vehicle_sock.bind((self.spec.host, self.spec.port))
                self.vehicle: tuple[str, int] | None = None
            else:
                self.vehicle_sock.bind(("127.0.0.1", 0))
                self.vehicle = (self.spec.host, self.spec.port)
            self.client_sock.bind(("127.0.0.1", 0))
        except OSError as ex:
            self.close()
            raise LinkError(f"cannot open {self.spec}: {ex} (is another ground station using that port?)") from ex
        for s in (self.vehicle_sock, self.client_sock):
            s.setblocking(False)
        self.clients: dict[tuple[str, int], float] = {}
        self.mav = mavlink.MAVLink(self, system_id, GCS_COMPONENT_ID)
        if signing_key is not None:
            self.mav.signing.secret_key = bytes(signing_key)
            self.mav.signing.link_id = SIGNING_LINK_ID
            self.mav.signing.timestamp = signing_timestamp_now(time.time())
            self.mav.signing.sign_outgoing = True
        self.signing = signing_key is not None
        self.stop = False
        self._last_heartbeat = -HEARTBEAT_PERIOD_S

    @property
    def relay_port(self) -> int:
        return self.client_sock.getsockname()[1]

    def write(self, data: bytes) -> None:
        """File interface for pymavlink: the session's own packets go to the vehicle."""
        if self.vehicle is None:
            return
        if self.signing:
            self.mav.signing.timestamp = max(self.mav.signing.timestamp, signing_timestamp_now(time.time()))
        try:
            self.vehicle_sock.sendto(data, self.vehicle)
        except OSError:
            pass  # the vehicle is not there (yet): the next heartbeat tries again

    def step(self, timeout_s: float) -> None:
        """Wait up to timeout_s for datagrams, relay them, send the heartbeat when due."""
        ready, _, _ = select.select([self.vehicle_sock, self.client_sock], [], [], max(0.0, timeout_s))
        now = time.monotonic()
        if self.vehicle_sock in ready:
            self._from_vehicle(now)
        if self.client_sock in ready:
            self._from_clients(now)
        if now - self._last_heartbeat >= HEARTBEAT_PERIOD_S:
            self._last_heartbeat = now
            self.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MavState.ACTIVE)

    def _from_vehicle(self, now: float) -> None:
        self.clients = {a: t for a, t in self.clients.items() if now - t <= CLIENT_TIMEOUT_S}
        for data, addr in _datagrams(self.vehicle_sock):
            if self.spec.mode == "udpin":
                self.vehicle = addr  # where the vehicle sends from (a restarted autopilot has a new port)
            for client in self.clients:
                try:
                    self.client_sock.sendto(data, client)
                except OSError:
                    pass  # a command that just exited

    def _from_clients(self, now: float) -> None:
        for data, addr in _datagrams(self.client_sock):
            self.clients[addr] = now
            if self.vehicle is not None:
                try:
                    self.vehicle_sock.sendto(data, self.vehicle)
                except OSError:
                    pass

    def run(self) -> None:
        while not self.stop:
            self.step(0.2)

    def close(self) -> None:
        for s in (self.vehicle_sock, self.client_sock):
            s.close()


def _datagrams(sock: socket.socket):
    while True:
        try:
            yield sock.recvfrom(MAX_DATAGRAM_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except ConnectionRefusedError:  # ICMP port unreachable from an earlier send: the peer went away
            continue
        except OSError:
            return


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.gcs_client.session",
                                description="The uuv-gcs session process (uuv-gcs session start runs it).")
    p.add_argument("--connect", required=True)
    p.add_argument("--sysid", type=int, default=GCS_SYSTEM_ID)
    p.add_argument("--file", required=True, help="the session file to write once ready")
    p.add_argument("--signing-key", default=None)
    args = p.parse_args(argv)
    try:
        key = read_key_file(args.signing_key) if args.signing_key else None
        relay = Relay(args.connect, system_id=args.sysid, signing_key=key)
    except (ValueError, ConfigError, LinkError) as ex:
        print(f"uuv-gcs session: error: {ex}", file=sys.stderr, flush=True)
        return 1
    path = Path(args.file)

    def stop(signum, frame):
        relay.stop = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    info = SessionInfo(os.getpid(), str(relay.spec), relay.relay_port, args.sysid, time.time(),
                       str(path.with_suffix(".log")))
    try:
        _write_atomic(path, json.dumps(asdict(info)))
        print(f"uuv-gcs session: pid {info.pid}, vehicle link {info.connect}, commands on 127.0.0.1:{info.relay_port}",
              file=sys.stderr, flush=True)
        relay.run()
    finally:
        relay.close()
        if (read_session(path) or info).pid == info.pid:
            path.unlink(missing_ok=True)
    print("uuv-gcs session: stopped", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
