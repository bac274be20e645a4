"""What the loop tells a ground station about refusals and failsafes: once, naming the failsafe and the awaited GCS.

The rig of test_loop (a real GroundStation link, a UDP client, a fake plant and bus, stepped wall time).
"""

import pytest

from protocols.ardusub import STATE_TEXT_MESSAGE, Mode, Result
from tests.uuv_autopilot.test_loop import Rig, arm_guided, target

REQUEST_MESSAGE = 512
ARM = 400


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def heartbeat(r):
    r.client.send(r.client.mav.heartbeat_encode(6, 8, 0, 0, 0, 3))  # MAV_TYPE_GCS from system 255


def velocity_target(r, vx):
    r.client.send(r.client.mav.set_position_target_local_ned_encode(
        0, 1, 1, 1, 0b110111000111, 0, 0, 0, vx, 0, 0, 0, 0, 0, 0, 0))


def run(r, ticks):
    """ticks control periods, the client draining as they go (its socket buffer would overflow otherwise)."""
    for _ in range(ticks // 50):
        r.tick(50)
        r.client.drain()
    r.tick(ticks % 50)


def state_text(r):
    """The STATUSTEXT answering REQUEST_MESSAGE(STATUSTEXT), its chunks joined."""
    before = len(r.client.of_type("STATUSTEXT"))
    assert r.command(REQUEST_MESSAGE, STATE_TEXT_MESSAGE) == Result.ACCEPTED
    new = r.client.of_type("STATUSTEXT")[before:]
    assert len({m.id for m in new}) == 1, [m.text for m in new]
    return "".join(m.text for m in new)


def test_a_refused_target_repeated_by_a_stream_is_said_once_and_again_after_a_pause(rig):
    arm_guided(rig)
    for _ in range(40):  # 4 s of a 10 Hz stream of one bad target
        target(rig, 0.0, 0.0, -5.0)
        rig.tick(10)
    refusals = [t for t in rig.texts() if t.startswith("Target refused: ")]
    assert refusals == ["Target refused: depth -5.0 m above surface 0.0"]
    run(rig, 300)  # a pause longer than the window: a new attempt is told again
    target(rig, 0.0, 0.0, -5.0)
    rig.tick()
    assert [t for t in rig.texts() if t.startswith("Target refused: ")] == refusals * 2


def test_a_one_shot_position_target_is_held_without_the_stream_failsafe(rig):
    arm_guided(rig)
    target(rig, 1.0, 0.0, 2.0)
    run(rig, 1000)  # 10 s, beyond UUV_TGT_TIMEOUT (3 s)
    assert not any("stream lost" in t for t in rig.texts())
    assert rig.ap.mode.target.x_t == (1.0, 0.0, 2.0) and rig.ap.armed


def test_a_velocity_stream_that_stops_is_held_with_the_failsafe_once(rig):
    arm_guided(rig)
    for _ in range(10):
        velocity_target(rig, 0.2)
        rig.tick(10)
    run(rig, 400)
    assert [t for t in rig.texts() if "stream lost" in t] == ["Failsafe: target stream lost, holding"]
    assert rig.ap.mode.target.v_t == (0.0, 0.0, 0.0) and not rig.ap.mode.target_moves


def test_the_state_text_says_which_failsafe_disarmed_the_vehicle_and_when(rig):
    assert state_text(rig) == "Disarmed since boot"
    heartbeat(rig)
    arm_guided(rig)
    assert state_text(rig).startswith("Armed in GUIDED")
    run(rig, 600)  # no heartbeat for 6 s: FS_GCS_TIMEOUT 5 s, FS_GCS_ENABLE 2 disarms
    assert not rig.ap.armed
    texts = rig.texts()
    assert "MYGCS: 255, heartbeat lost" in texts
    assert "Disarmed by failsafe: MYGCS 255 heartbeat lost" in texts
    heartbeat(rig)  # a ground station comes back and asks why
    run(rig, 200)
    assert state_text(rig) == "Disarmed by failsafe: MYGCS 255 heartbeat lost (3 s ago)"


def test_arming_after_mygcs_went_quiet_is_refused_naming_it_until_its_heartbeat_is_back():
    r = Rig(params=(("SYSID_MYGCS", 245),))
    try:
        r.client.send(r.client.mav.heartbeat_encode(6, 8, 0, 0, 0, 3))  # system 255, not SYSID_MYGCS
        arm_guided(r)  # 245 was never heard: no GCS failsafe (ArduSub)
        assert r.command(ARM, 0) == Result.ACCEPTED
        r.client.mav.srcSystem = 245  # the ground station SYSID_MYGCS names
        heartbeat(r)
        run(r, 600)  # 245 quiet for 6 s
        r.client.mav.srcSystem = 255
        assert r.command(176, 1, Mode.GUIDED) == Result.ACCEPTED
        assert r.command(ARM, 1) == Result.FAILED and not r.ap.armed
        assert "PreArm: MYGCS 245 heartbeat lost (SYSID_MYGCS)" in r.texts()
        r.client.mav.srcSystem = 245
        heartbeat(r)
        assert r.command(ARM, 1) == Result.ACCEPTED and r.ap.armed
    finally:
        r.close()


def test_the_status_line_names_the_last_failsafe(rig):
    assert "last_failsafe=-" in rig.ap.status_line()
    heartbeat(rig)
    arm_guided(rig)
    run(rig, 600)
    assert "last_failsafe=gcs" in rig.ap.status_line()
