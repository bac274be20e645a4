"""The autopilot loop with stepped clocks: a real GroundStation on loopback UDP, in-process fakes of the
sim link and the CAN link (the loop's contract with them is small: receive/wait,
send_thrust/send_zero/resend/lost_escs)."""

import itertools
import math
import random
import socket

import can
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocols.ardusub import FORCE_ARM_MAGIC, Mode, Result
from protocols.errors import LinkError
from protocols.simlink import OdometryEncoder, SimState
from sitl.simlink_sender import SimLinkSender
from uuv_autopilot.can_link import CanLink
from uuv_autopilot.clock import LockstepClock, LockstepEvent, WallClock
from uuv_autopilot.escs import EscLinkState, EscSnapshot
from uuv_autopilot.loop import Autopilot
from uuv_autopilot.mavlink_gcs import GroundStation
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import VehicleContext, param_defs_for
from uuv_autopilot.sim_link import SimLinkReceiver
from uuv_autopilot.vehicles import load_vehicle

VEHICLE = VehicleContext.of(load_vehicle("bluerov2_heavy"))
LEVEL = (1.0, 0.0, 0.0, 0.0)
_fake_can_channels = itertools.count()


def odometry(t_s, position=(0.0, 0.0, 2.0), q=LEVEL, reset_counter=7):
    return SimState(int(round(t_s * 1e6)), position, q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), reset_counter)


class FakeSim:
    def __init__(self):
        self.queue = []

    def wait(self, timeout_s):
        return bool(self.queue)

    def receive(self):
        out, self.queue = self.queue, []
        return out


class FakeCan:
    """The real CanLink's sending side on a private virtual bus (so thrust goes through the vehicle's curves to
    int14 per ESC index as it flies), with the ESCs' health scripted by the test; ``sent`` holds every RawCommand."""

    def __init__(self, vehicle):
        self._bus = can.Bus(interface="virtual", channel=f"fake-can-{next(_fake_can_channels)}")
        self._link = CanLink(self._bus, outputs=tuple((t.esc_index, t.curve) for t in vehicle.thrusters),
                             esc_count=max(t.esc_index for t in vehicle.thrusters) + 1)
        self.esc_count = self._link.esc_count
        self.alive = [True] * self.esc_count
        self.sent = []
        self.closed = False

    def poll(self, now_s):
        return 0

    def _record(self):
        self.sent.append(self._link.last_values)

    def send_thrust(self, command_n, failed, now_s):
        self._link.send_thrust(command_n, failed, now_s)
        self._record()

    def send_zero(self, now_s):
        self._link.send_zero(now_s)
        self._record()

    def resend(self, now_s):
        self._link.resend(now_s)
        self._record()

    @property
    def last_values(self):
        return self._link.last_values

    def lost_escs(self, now_s):
        return tuple(i for i, a in enumerate(self.alive) if not a)

    def escs(self, now_s):
        return tuple(
            EscSnapshot(i, EscLinkState.ALIVE if a else EscLinkState.LOST, 20 + i, 100, 16.0, 1.0, 300.0, 0, 0,
                        None, None, now_s, now_s)
            for i, a in enumerate(self.alive)
        )

    def close(self, now_s=None):
        self._link.close(now_s)
        self._bus.shutdown()
        self.closed = True


class Client:
    """A ground station in the test process: MAVLink 2 over a UDP socket to the link's port."""

    def __init__(self, address):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = address
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.received = []

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.address)

    def drain(self):
        while True:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                break
            self.received.extend(self.parser.parse_buffer(data) or [])
        return self.received

    def of_type(self, name):
        return [m for m in self.drain() if m.get_type() == name]

    def close(self):
        self.sock.close()


class Rig:
    def __init__(self, *, lockstep=True, params=()):
        self.t = [100.0]
        self.store = ParamStore(param_defs_for(VEHICLE))
        for name, value in params:
            assert self.store.set(name, value).accepted
        self.gcs = GroundStation(["udpin:127.0.0.1:0"], self.store, 0.0)
        self.client = Client(self.gcs.links[0].local_address)
        self.sim = FakeSim()
        self.can = FakeCan(VEHICLE.vehicle)
        wall = lambda: self.t[0]  # noqa: E731
        if lockstep:
            clock = LockstepClock(now=wall)
        else:
            clock = WallClock(100.0, now=wall, sleep=self.sleep)
        self.ap = Autopilot(vehicle=VEHICLE, params=self.store, gcs=self.gcs, sim=self.sim, can=self.can,
                            clock=clock, rate_hz=100.0, wall=wall, unix=lambda: 1.7e9)
        self.sim_t = 0.0
        self.position = (0.0, 0.0, 2.0)

    def sleep(self, dt):
        self.t[0] += dt

    def tick(self, n=1, position=None, q=LEVEL, dt=0.01, reset_counter=7):
        """n ODOMETRY at the sim-link period (at self.position unless given), wall time moving with them."""
        position = self.position if position is None else position
        for _ in range(n):
            self.sim.queue.append(odometry(self.sim_t, position, q, reset_counter))
            self.ap.iterate()
            self.sim_t += dt
            self.t[0] += dt

    def command(self, command, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.client.send(self.client.mav.command_long_encode(1, 1, command, 0, *p))
        self.tick()
        acks = [m for m in self.client.of_type("COMMAND_ACK") if m.command == command]
        return acks[-1].result

    def texts(self):
        return [m.text for m in self.client.of_type("STATUSTEXT")]

    def close(self):
        self.gcs.close()
        self.client.close()
        self.can.close()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def arm_guided(rig):
    rig.tick(3)
    assert rig.command(176, 1, Mode.GUIDED) == Result.ACCEPTED
    assert rig.command(400, 1) == Result.ACCEPTED
    assert rig.ap.armed


def target(rig, x, y, z):
    rig.client.send(rig.client.mav.set_position_target_local_ned_encode(
        0, 1, 1, 1, 0b110111111000, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0))


def test_lockstep_answers_every_odometry_with_exactly_one_zero_rawcommand_while_disarmed(rig):
    rig.tick(25)
    assert len(rig.can.sent) == 25 and set(rig.can.sent) == {(0,) * 8}


def test_arm_is_refused_with_the_failed_check_then_accepted(rig):
    rig.ap.iterate()  # idle pass: no state yet
    rig.client.send(rig.client.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    rig.ap.iterate()
    ack = rig.client.of_type("COMMAND_ACK")[-1]
    assert ack.command == 400 and ack.result == Result.FAILED
    assert any(t.startswith("PreArm: no sim-link state") for t in rig.texts())
    rig.tick(2)
    assert rig.command(400, 1) == Result.ACCEPTED and rig.ap.armed


def test_dead_esc_refuses_arming_unless_forced(rig):
    rig.can.alive[3] = False
    rig.tick(2)
    assert rig.command(400, 1) == Result.FAILED
    assert any("ESC 3 not alive" in t for t in rig.texts())
    assert rig.command(400, 1, FORCE_ARM_MAGIC) == Result.ACCEPTED


def test_guided_target_drives_thrust_and_disarm_zeroes_it(rig):
    arm_guided(rig)
    target(rig, 2.0, 0.0, 2.0)
    rig.tick(50)
    assert any(v != 0 for v in rig.can.sent[-1])
    assert rig.command(400, 0) == Result.ACCEPTED and not rig.ap.armed
    rig.tick()
    assert rig.can.sent[-1] == (0,) * 8


def test_lockstep_run_is_deterministic():
    runs = []
    for _ in range(2):
        r = Rig()
        try:
            arm_guided(r)
            target(r, 1.0, -1.0, 3.0)
            for k in range(60):
                r.tick(position=(0.01 * k, -0.01 * k, 2.0 + 0.005 * k))
            runs.append(r.can.sent)
        finally:
            r.close()
    assert runs[0] == runs[1] and any(any(v) for v in runs[0])


def test_plant_restart_disarms_and_recovers_without_restarting(rig):
    arm_guided(rig)
    rig.sim_t = 0.0  # time goes backwards, new reset counter
    rig.tick(reset_counter=8)
    assert not rig.ap.armed
    assert "Sim link: plant restarted" in rig.texts()
    rig.tick(3, reset_counter=8)
    assert rig.command(400, 1) == Result.ACCEPTED


def test_vfr_hud_throttle_is_the_vertical_thrust_with_50_neutral_and_upward_above(rig):
    from uuv_autopilot.status import status

    assert status(rig.ap.snapshot()).throttle_pct == 50  # not controlling
    arm_guided(rig)
    target(rig, 0.0, 0.0, 0.0)  # 2 m up from the rig's depth: thrust upwards
    rig.tick(30)
    assert rig.ap.tick.output.tau_achieved[2] < 0.0 and status(rig.ap.snapshot()).throttle_pct > 50
    target(rig, 0.0, 0.0, 4.0)
    rig.tick(300)
    assert rig.ap.tick.output.tau_achieved[2] > 0.0 and 0 <= status(rig.ap.snapshot()).throttle_pct < 50
    vfr = rig.client.of_type("VFR_HUD")
    assert vfr and all(0 <= m.throttle <= 100 for m in vfr)
    assert rig.ap.errors == 0


def test_repeated_odometry_is_answered_without_a_control_step(rig):
    arm_guided(rig)
    target(rig, 2.0, 0.0, 2.0)
    rig.tick(10)
    steps = rig.ap.task_stats["controller"].runs
    sent = len(rig.can.sent)
    rig.sim_t -= 0.01
    rig.tick()  # same time_usec again
    assert len(rig.can.sent) == sent + 1 and rig.can.sent[-1] == rig.can.sent[-2]
    assert rig.ap.clock.repeats == 1 and rig.ap.armed
    assert rig.ap.task_stats["controller"].runs == steps + 1  # the task ran, the controller did not step
    assert rig.ap.tick.output is not None


def test_stale_state_disarms_in_an_idle_pass_and_answers_with_zeros(rig):
    arm_guided(rig)
    target(rig, 2.0, 0.0, 2.0)
    rig.tick(20)
    rig.t[0] += 1.0  # the plant went quiet for a second
    rig.ap.iterate()
    assert not rig.ap.armed
    assert any("stale" in t for t in rig.texts())
    rig.tick()
    assert rig.can.sent[-1] == (0,) * 8


def test_controller_dt_follows_the_lockstep_period(rig):
    rig.tick(4, dt=0.02)
    assert rig.ap.dt_s == pytest.approx(0.02)
    assert rig.ap.controller.settings.dt_s == pytest.approx(0.02)


def test_realtime_sends_a_rawcommand_every_period_even_without_state():
    r = Rig(lockstep=False)
    try:
        start = r.t[0]
        for _ in range(20):
            r.ap.iterate()
        assert len(r.can.sent) == 20 and set(r.can.sent) == {(0,) * 8}
        assert r.t[0] == pytest.approx(start + 0.2)
    finally:
        r.close()


def test_realtime_controls_on_the_newest_state():
    r = Rig(lockstep=False)
    try:
        r.sim.queue.extend([odometry(0.0), odometry(0.01, position=(0.0, 0.0, 3.0))])
        r.ap.iterate()
        assert r.ap.state.position_ned_m == (0.0, 0.0, 3.0)
    finally:
        r.close()


def test_an_exception_in_a_control_task_fails_safe_and_the_loop_goes_on(rig):
    arm_guided(rig)
    target(rig, 2.0, 0.0, 2.0)
    rig.tick(10)

    def broken(*args, **kwargs):
        raise ArithmeticError("injected")

    rig.ap.controller.update = broken
    rig.tick()
    assert not rig.ap.armed and rig.ap.errors >= 1
    assert rig.can.sent[-1] == (0,) * 8
    assert any("controller failed" in t for t in rig.texts())
    n = len(rig.can.sent)
    rig.tick(3)
    assert len(rig.can.sent) == n + 3


def test_lost_esc_is_left_out_of_the_allocation(rig):
    arm_guided(rig)
    target(rig, 0.0, 0.0, 4.0)  # a depth change needs the vertical thrusters
    rig.tick(30)
    rig.can.alive[4] = False
    rig.tick(30)
    last = rig.can.sent[-1]
    assert last[4] == 0 and any(last[i] for i in (5, 6, 7))
    assert 4 in rig.ap.failed
    assert "Failsafe: ESC 4 lost, thruster marked failed" in rig.texts()


def test_heartbeat_reflects_mode_and_armed(rig):
    arm_guided(rig)
    rig.t[0] += 1.1
    rig.tick()
    hb = rig.client.of_type("HEARTBEAT")[-1]
    assert hb.type == 12 and hb.autopilot == 3 and hb.custom_mode == 4
    assert hb.base_mode & 128 and hb.base_mode & 1


def test_set_mode_to_acro_is_refused_with_a_reason(rig):
    rig.tick(2)
    rig.client.send(rig.client.mav.set_mode_encode(1, 1, 1))
    rig.tick()
    ack = rig.client.of_type("COMMAND_ACK")[-1]
    assert ack.command == 11 and ack.result == Result.UNSUPPORTED
    assert any("ACRO not available" in t for t in rig.texts())
    assert rig.ap.mode.number is Mode.MANUAL


def test_bad_target_is_rejected_with_text_and_the_previous_target_kept(rig):
    arm_guided(rig)
    target(rig, 2.0, 0.0, 2.0)
    rig.tick()
    before = rig.ap.mode.target.x_t
    target(rig, math.nan, 0.0, 2.0)
    rig.tick()
    target(rig, 0.0, 0.0, -5.0)
    rig.tick()
    texts = rig.texts()
    assert "Target refused: x/y/z is not finite" in texts and "Target refused: depth -5.0 m above surface 0.0" in texts
    assert rig.ap.mode.target.x_t == pytest.approx(before, abs=0.05)


def test_gcs_heartbeat_loss_surfaces_with_fs_gcs_enable_4():
    r = Rig(params=(("FS_GCS_ENABLE", 4), ("FS_GCS_TIMEOUT", 2.0)))
    try:
        r.client.send(r.client.mav.heartbeat_encode(6, 8, 0, 0, 0, 3))
        arm_guided(r)
        r.tick(150)  # 1.5 s
        assert r.ap.mode.number is Mode.GUIDED
        r.tick(100)
        assert r.ap.mode.number is Mode.SURFACE and r.ap.armed
        assert "Failsafe: GCS lost, surfacing" in r.texts()
    finally:
        r.close()


def test_pilot_input_loss_in_manual_disarms():
    r = Rig(params=(("FS_PILOT_TIMEOUT", 1.0),))
    try:
        r.tick(3)
        assert r.command(400, 1) == Result.ACCEPTED
        r.client.send(r.client.mav.manual_control_encode(1, 500, 0, 500, 0, 0))
        r.tick(50)
        assert r.ap.armed and r.ap.pilot.forward == 0.5
        r.tick(60)
        assert not r.ap.armed and "Failsafe: lost manual control, disarming" in r.texts()
    finally:
        r.close()


def test_param_set_of_gains_rebuilds_the_controller_and_unusable_values_block_arming(rig):
    rig.tick(2)
    rig.client.send(rig.client.mav.param_set_encode(1, 1, b"UUV_LAMBDA", 2.0, 9))
    rig.tick()
    assert rig.ap.controller.settings.gains.lambda_ == pytest.approx(2.0)
    rig.client.send(rig.client.mav.param_set_encode(1, 1, b"UUV_ADAPT_GROUPS", 0, 6))
    rig.tick()
    assert rig.ap.params_problem is not None
    assert rig.command(400, 1) == Result.FAILED
    assert any(t.startswith("PreArm: UUV_ADAPT is 1 but UUV_ADAPT_GROUPS") for t in rig.texts())
    rig.client.send(rig.client.mav.param_set_encode(1, 1, b"UUV_ADAPT_GROUPS", 15, 6))
    rig.client.send(rig.client.mav.param_set_encode(1, 1, b"UUV_P", 1.5, 2))  # not a whole number: refused
    rig.tick()
    assert rig.ap.params_problem is None and rig.ap.controller.settings.gains.w.p == 1
    assert any("UUV_P is INT8: give an integer" in t for t in rig.texts())
    rig.client.send(rig.client.mav.param_set_encode(1, 1, b"UUV_P", 2.0, 2))
    rig.tick()
    assert rig.ap.params_problem is None and rig.ap.controller.settings.gains.w.p == 2


def test_wall_clock_keeps_absolute_deadlines_and_counts_overruns():
    t = [0.0]
    rng = random.Random(1)
    clock = WallClock(100.0, now=lambda: t[0], sleep=lambda dt: t.__setitem__(0, t[0] + dt))
    for _k in range(1000):
        clock.wait_next()
        t[0] += rng.uniform(0.0, 0.008)  # work shorter than a period
    assert clock.overruns == 0
    assert t[0] == pytest.approx(10.0, abs=0.01)  # no drift after 1000 periods
    t[0] += 0.025  # one stall of 2.5 periods
    clock.wait_next()
    assert clock.overruns == 1 and clock.resyncs == 0
    t[0] += 2.0  # a stall longer than max_lag: re-anchored, no burst
    clock.wait_next()
    clock.wait_next()
    assert clock.resyncs == 1 and clock.remaining() > 0.0


def test_lockstep_clock_classifies_ticks_repeats_and_restarts():
    clock = LockstepClock(now=lambda: 0.0)
    assert clock.observe(0, 3) is LockstepEvent.FIRST
    assert clock.observe(10000, 3) is LockstepEvent.TICK and clock.period_s == pytest.approx(0.01)
    assert clock.observe(10000, 3) is LockstepEvent.REPEAT
    assert clock.observe(5000, 3) is LockstepEvent.RESTART
    assert clock.observe(6000, 4) is LockstepEvent.RESTART
    assert clock.time_s == pytest.approx(0.006) and clock.restarts == 2


def test_shutdown_sends_zero_thrust_and_closes_the_can_link(rig):
    arm_guided(rig)
    target(rig, 2.0, 0.0, 2.0)
    rig.tick(20)
    rig.ap.shutdown()
    assert rig.can.sent[-1] == (0,) * 8 and rig.can.closed


def test_sim_link_receiver_decodes_odometry_and_counts_garbage():
    rx = SimLinkReceiver(0)
    tx = SimLinkSender(rx.address)
    try:
        encoder = OdometryEncoder()
        tx.send(b"\x00garbage that is not mavlink")
        tx.send(encoder.encode(odometry(0.5, position=(1.0, 2.0, 3.0))))
        assert rx.wait(2.0)
        deadline = 50
        states = []
        while not states and deadline:
            states = rx.receive()
            deadline -= 1
            rx.wait(0.05)
        assert [s.time_usec for s in states] == [500000] and states[0].position_ned_m == (1.0, 2.0, 3.0)
        assert rx.skipped >= 1 and rx.received == 1
        assert rx.receive() == [] and not rx.wait(0.0)
    finally:
        tx.close()
        rx.close()


def test_sim_link_port_in_use_is_a_link_error_that_says_so():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        with pytest.raises(LinkError, match="another process uses that port"):
            SimLinkReceiver(busy.getsockname()[1])


def test_guided_target_given_while_disarmed_stands_after_arming(rig):
    rig.tick(3)
    assert rig.command(176, 1, Mode.GUIDED) == Result.ACCEPTED
    target(rig, 3.0, 0.0, 2.0)
    rig.tick()
    assert rig.command(400, 1) == Result.ACCEPTED
    rig.tick(5)
    assert rig.ap.mode.target.x_t == (3.0, 0.0, 2.0)
    # the references started at the pose at arming, not at an older one
    assert rig.ap.tick.reference.position_ref.x_d[0] < 0.01


def test_arming_in_a_holding_mode_holds_the_pose_at_arming(rig):
    rig.tick(3)
    assert rig.command(176, 1, Mode.POSHOLD) == Result.ACCEPTED
    rig.tick(5)
    rig.position = (0.0, 0.0, 2.5)  # sinking while disarmed
    rig.tick(5)
    assert rig.command(400, 1) == Result.ACCEPTED
    rig.tick(2)
    assert rig.ap.mode.target.x_t == (0.0, 0.0, 2.5)


def test_realtime_detects_a_plant_restart_between_ticks():
    r = Rig(lockstep=False)
    try:
        r.sim_t = 1.0
        r.tick()
        assert r.command(400, 1) == Result.ACCEPTED and r.ap.armed
        r.sim.queue.extend([odometry(r.sim_t), odometry(0.0, reset_counter=9)])
        r.ap.iterate()
        assert not r.ap.armed and "Sim link: plant restarted" in r.texts()
    finally:
        r.close()


def test_status_line_says_healthy_only_with_fresh_state_and_every_esc_alive(rig):
    def fields():
        return dict(item.split("=", 1) for item in rig.ap.status_line().split()[2:])

    assert fields()["healthy"] == "0" and fields()["state_age_ms"] == "inf"
    rig.tick(2)
    assert fields()["healthy"] == "1" and fields()["escs_alive"] == "8/8"
    rig.can.alive[0] = False
    assert fields()["healthy"] == "0" and fields()["escs_alive"] == "7/8"



def test_lockstep_telemetry_is_stamped_with_simulation_time_and_paced_by_the_wall():
    r = Rig()
    try:
        r.tick(2)
        r.client.send(r.client.mav.heartbeat_encode(6, 8, 0, 0, 4))  # become a peer of the udpin link
        r.t[0] += 5.0
        # an idle pass after five wall seconds with the plant silent: vehicle time follows the wall from the
        # moment the state went stale (UUV_SIM_TIMEOUT, 0.5 s, after the last tick)
        r.ap.iterate()
        r.tick(1)
        assert r.ap.vehicle_time_s == pytest.approx(4.53, abs=0.02)
        r.client.drain()
        before = len(r.client.of_type("HEARTBEAT"))
        for _ in range(1200):  # 12 s of simulation time in 1.2 s of wall time: 10x real time
            r.tick(1)
            r.t[0] -= 0.009
        assert len(r.client.of_type("HEARTBEAT")) - before <= 2  # 1 Hz of wall time, not of sim time
        times = [m.time_boot_ms for m in r.client.of_type("SYSTEM_TIME")]
        assert times and times[-1] >= 13500  # stamped with vehicle time: 9 s or more past 4.53 s
        assert r.ap.vehicle_time_s == pytest.approx(16.53, abs=0.02)
    finally:
        r.close()


def test_lockstep_vehicle_time_is_simulation_time_while_the_plant_paces_itself():
    # GIVEN a plant held to real time: a tick every 10 ms, the autopilot's idle wake in between
    r = Rig()
    try:
        r.tick(1)
        start = r.ap.vehicle_time_s
        for _ in range(300):
            r.t[0] += 0.009
            r.ap.iterate()  # no ODOMETRY yet: an idle pass
            r.tick(1, dt=0.01)
            r.t[0] -= 0.01  # tick() moves the wall by the period; the idle wait above already took most of it
        # THEN vehicle time advanced by the simulation time only, not by the wall time of the idle passes too
        assert r.ap.vehicle_time_s - start == pytest.approx(3.0, abs=1e-6)
    finally:
        r.close()


def test_a_state_aging_out_within_one_pass_leaves_every_task_of_that_pass_agreeing(rig):
    # a machine stall between the control task and the log task of one tick: the log task must see the
    # pose the control task used, not a None that fails the task (and disarms for an error)
    rows = []

    class RowLog:
        def write(self, **row):
            rows.append(row)

        def close(self):
            pass

    rig.ap.controller_log = RowLog()
    arm_guided(rig)
    rig.tick(5)
    update = rig.ap.controller.update

    def stalling(*args, **kwargs):
        out = update(*args, **kwargs)
        rig.t[0] += 1.0
        return out

    rig.ap.controller.update = stalling
    n = len(rows)
    rig.tick()
    assert rig.ap.errors == 0 and not any("failed" in t for t in rig.texts())
    assert len(rows) == n + 1
    rig.ap.controller.update = update
    rig.ap.iterate()  # the next pass judges the state stale and disarms for that
    assert not rig.ap.armed and any("stale" in t for t in rig.texts())


@pytest.mark.parametrize("keep", [1, 0])
def test_theta_is_kept_across_re_arming_or_reset_to_the_nominal_model_by_uuv_adapt_keep(keep):
    r = Rig(params=(("UUV_ADAPT_KEEP", keep),))
    try:
        arm_guided(r)
        target(r, 2.0, 0.0, 2.0)
        r.tick(100)  # the scripted vehicle does not move: the law's errors grow and theta^ learns
        learned = r.ap.cstate.adaptive.theta_hat
        nominal = r.ap.controller.settings.adaptation.theta0
        assert learned != tuple(nominal)
        assert r.command(400, 0) == Result.ACCEPTED and not r.ap.armed
        assert r.command(400, 1) == Result.ACCEPTED
        assert r.ap.cstate.adaptive.theta_hat == (learned if keep else tuple(nominal))
    finally:
        r.close()


def test_message_interval_commands_drive_the_links_stream(rig):
    rig.tick(2)
    assert rig.command(511, 30, 20000) == Result.ACCEPTED  # SET_MESSAGE_INTERVAL ATTITUDE 50 Hz
    before = len(rig.client.of_type("ATTITUDE"))
    rig.tick(100)  # one second of the rig's wall clock
    assert 49 <= len(rig.client.of_type("ATTITUDE")) - before <= 51
    assert rig.command(510, 30) == Result.ACCEPTED  # GET_MESSAGE_INTERVAL
    assert rig.client.of_type("MESSAGE_INTERVAL")[-1].interval_us == 20000
    assert rig.command(512, 148) == Result.ACCEPTED  # REQUEST_MESSAGE AUTOPILOT_VERSION
    rig.tick(2)
    assert rig.client.of_type("AUTOPILOT_VERSION")
    assert rig.command(511, math.nan, 1000) == Result.DENIED
    assert rig.command(512, 2.5) == Result.DENIED
