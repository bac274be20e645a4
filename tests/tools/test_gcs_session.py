"""uuv-gcs session: a background process that keeps the GCS heartbeat going between one-shot commands.

Against the fake vehicle (the autopilot's own GCS link on a real UDP socket); the session is a real child
process, found through its file in the test's own session folder (tests/conftest.py).
"""

from __future__ import annotations

import json
import os
import socket
import time

import pytest
from fake_vehicle import FakeVehicle

from tools.gcs import main
from tools.gcs_client import session as sessions
from tools.stack import free_udp_port

HEARTBEAT_MARGIN = 1  # one heartbeat more: the counts are taken at arbitrary phases of the 1 Hz beat


@pytest.fixture
def port():
    return free_udp_port()


@pytest.fixture
def cleanup():
    """Stops every session a test started, whatever happened."""
    started = []
    yield started
    for connect in started:
        info = sessions.find_session(connect)
        if info is not None:
            sessions.stop_session(info)


def connect(port):
    return ["--connect", f"udpin:127.0.0.1:{port}"]


def wait_for(predicate, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_the_heartbeat_goes_on_between_commands_and_stops_with_the_session(port, cleanup, capsys):
    cleanup.append(f"udpin:127.0.0.1:{port}")
    with FakeVehicle(port) as fake:
        assert main(connect(port) + ["session", "start"]) == 0
        info = sessions.find_session(f"udpin:127.0.0.1:{port}")
        assert info is not None and info.system_id == 255
        assert main(connect(port) + ["arm"]) == 0
        assert main(connect(port) + ["mode", "GUIDED"]) == 0
        out = capsys.readouterr().out
        assert out.count(f"(through uuv-gcs session pid {info.pid})") == 2
        # no command runs now: the session's own heartbeat, once a second
        before = fake.state.gcs_heartbeats
        time.sleep(4.0)
        beats = fake.state.gcs_heartbeats - before
        assert 2 <= beats <= 4 + HEARTBEAT_MARGIN, beats  # 1 Hz; a loaded machine may delay one or two
        assert main(connect(port) + ["session", "status"]) == 0
        assert f"session pid {info.pid}: vehicle link udpin:127.0.0.1:{port}" in capsys.readouterr().out
        assert main(connect(port) + ["session", "stop"]) == 0
        assert wait_for(lambda: not os.path.exists(f"/proc/{info.pid}"), 5.0)
        assert sessions.find_session(f"udpin:127.0.0.1:{port}") is None
        after = fake.state.gcs_heartbeats
        time.sleep(2.0)
        assert fake.state.gcs_heartbeats == after  # the GCS failsafe counts from the stop
        # a command now talks to the vehicle directly again
        assert main(connect(port) + ["disarm"]) == 0
    assert "through uuv-gcs session" not in capsys.readouterr().out


def test_start_without_a_vehicle_fails_like_a_command_and_leaves_nothing_running(port, cleanup, capsys):
    cleanup.append(f"udpin:127.0.0.1:{port}")
    assert main(connect(port) + ["--wait", "1", "session", "start"]) == 3
    assert "no vehicle heartbeat" in capsys.readouterr().err
    assert sessions.find_session(f"udpin:127.0.0.1:{port}") is None
    assert not list(sessions.session_dir().glob("session-*.json"))


def test_a_port_already_taken_is_said_at_start(port, cleanup, capsys):
    cleanup.append(f"udpin:127.0.0.1:{port}")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(("127.0.0.1", port))
        assert main(connect(port) + ["session", "start"]) == 3
    err = capsys.readouterr().err
    assert "the session could not start" in err and "is another ground station using that port?" in err


def test_a_stale_session_file_is_removed_and_commands_go_direct(port, capsys):
    path = sessions.session_path(f"udpin:127.0.0.1:{port}")
    path.parent.mkdir(parents=True, exist_ok=True)
    dead = os.fork()
    if dead == 0:
        os._exit(0)
    os.waitpid(dead, 0)  # a pid that is surely gone
    path.write_text(json.dumps({"pid": dead, "connect": f"udpin:127.0.0.1:{port}", "relay_port": 1,
                                "system_id": 255, "started_unix_s": 0.0, "log_path": "x"}))
    with FakeVehicle(port):
        assert main(connect(port) + ["mode", "GUIDED"]) == 0
    assert not path.exists() and "through uuv-gcs session" not in capsys.readouterr().out


def test_a_second_start_finds_the_running_session(port, cleanup, capsys):
    cleanup.append(f"udpin:127.0.0.1:{port}")
    with FakeVehicle(port):
        assert main(connect(port) + ["session", "start"]) == 0
        pid = sessions.find_session(f"udpin:127.0.0.1:{port}").pid
        assert main(connect(port) + ["session", "start"]) == 0
    assert f"session pid {pid} already runs" in capsys.readouterr().out


def test_a_signing_vehicle_hears_the_sessions_signed_heartbeat_and_the_commands_signed_through_it(
        port, cleanup, tmp_path, capsys):
    cleanup.append(f"udpin:127.0.0.1:{port}")
    key = bytes(range(32))
    key_file = tmp_path / "key"
    key_file.write_text(key.hex() + "\n")
    signed = connect(port) + ["--signing-key", str(key_file)]
    with FakeVehicle(port, signing_key=key) as fake:
        assert main(signed + ["session", "start"]) == 0
        before = fake.state.gcs_heartbeats
        time.sleep(2.5)
        assert fake.state.gcs_heartbeats - before >= 1  # signed: the vehicle takes them
        assert main(signed + ["arm"]) == 0 and fake.state.armed
        assert main(connect(port) + ["--retries", "0", "--reply-timeout", "0.3", "disarm"]) == 3  # unsigned
        assert fake.state.armed
    assert "give its key with --signing-key" in capsys.readouterr().err
