"""The loop's navigation task: sensor readings from the sim link into the estimator, the state flown, the pre-arm
check on the estimator, EKF_STATUS_REPORT, the navigation log. The rig of test_loop (stepped lockstep clock, a
real GroundStation on loopback, in-process fakes of the sim and CAN links), with the plant's sensor models
reading a vehicle at rest 2 m deep."""

import math

import pytest
from test_loop import VEHICLE, Rig, odometry

from protocols.ardusub import EkfFlag, Mode, Result
from sitl.sensors import SensorBank, TrueMotion
from uuv_autopilot.clock import LockstepClock
from uuv_autopilot.estimation import StateSource
from uuv_autopilot.loop import Autopilot
from uuv_autopilot.nav_log import read_nav_log

DEPTH_M = 2.0
#: where ODOMETRY says the vehicle is: 3 m from where the estimator, starting at home with no GPS under water,
#: puts it, so that which of the two the loop flies on shows
TRUTH_NED_M = (3.0, 1.0, DEPTH_M)


class SensorRig(Rig):
    """Rig with the loop flying on ``source``; each tick queues the sensors' readings of its period first."""

    def __init__(self, source: StateSource, nav_log=None) -> None:
        super().__init__()
        wall = lambda: self.t[0]  # noqa: E731
        self.ap = Autopilot(vehicle=VEHICLE, params=self.store, gcs=self.gcs, sim=self.sim, can=self.can,
                            clock=LockstepClock(now=wall), rate_hz=100.0, wall=wall, unix=lambda: 1.7e9,
                            state_source=source, nav_log=nav_log)
        self.bank = SensorBank(VEHICLE.vehicle, floor_depth_m=10.0, seed=3)
        self.k = 0  # physics steps at 400 Hz read so far
        self.sensors_on = True

    def tick(self, n=1, position=TRUTH_NED_M, **kw):
        for _ in range(n):
            if self.sensors_on:
                while self.k <= round(self.sim_t * 400.0):
                    r = self.bank.update(TrueMotion(self.k / 400.0, (0.0, 0.0, DEPTH_M, 1.0, 0.0, 0.0, 0.0)
                                                    + (0.0,) * 6, (0.0,) * 6))
                    self.sim.queue += [s for s in (r.imu, r.magnetometer, r.pressure, r.dvl, r.gps) if s is not None]
                    self.k += 1
            else:
                self.k = round(self.sim_t * 400.0) + 1
            super().tick(1, position=position, **kw)


@pytest.fixture
def make_rig():
    made = []

    def make(source, **kw):
        r = SensorRig(source, **kw)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def test_on_the_estimate_arming_waits_for_the_alignment_then_the_controller_flies_the_estimate(make_rig):
    rig = make_rig(StateSource.ESTIMATE)
    rig.tick(50)
    assert rig.ap.pose() is None
    assert rig.command(176, 1, Mode.GUIDED) == Result.TEMPORARILY_REJECTED
    assert rig.command(400, 1) != Result.ACCEPTED
    assert "PreArm: EKF not ready (aligning, hold still)" in rig.texts()
    rig.tick(200)  # past the 2 s alignment
    assert rig.command(176, 1, Mode.GUIDED) == Result.ACCEPTED
    assert rig.command(400, 1) == Result.ACCEPTED
    rig.tick(20)
    pose = rig.ap.tick.pose
    assert pose.position_ned_m == pytest.approx((0.0, 0.0, DEPTH_M), abs=0.05)  # the estimate, not ODOMETRY's
    assert rig.ap.truth.position_ned_m == TRUTH_NED_M
    assert rig.ap.tick.output is not None and rig.ap.armed
    assert "EKF aligned, healthy" in rig.texts()


def test_on_the_truth_the_estimator_runs_in_the_shadow_and_reports_its_status(make_rig):
    rig = make_rig(StateSource.TRUTH)
    rig.client.send(rig.client.mav.heartbeat_encode(6, 8, 0, 0, 0))  # the link answers peers it has heard
    rig.tick(5)
    assert rig.ap.pose().position_ned_m == TRUTH_NED_M  # no alignment needed to fly on the truth
    rig.tick(300)
    assert rig.ap.estimation.usable
    assert rig.ap.pose().position_ned_m == TRUTH_NED_M
    reports = rig.client.of_type("EKF_STATUS_REPORT")
    assert reports, "no EKF_STATUS_REPORT streamed"
    flags = reports[-1].flags
    assert flags & EkfFlag.ATTITUDE and flags & EkfFlag.VELOCITY_HORIZ and flags & EkfFlag.POS_VERT_ABS
    assert not flags & EkfFlag.UNINITIALIZED
    assert 0.0 <= reports[-1].velocity_variance < 1.0


def test_an_imu_stream_that_stops_leaves_no_pose_and_the_stale_state_failsafe_disarms(make_rig):
    rig = make_rig(StateSource.ESTIMATE)
    rig.tick(300)
    assert rig.command(176, 1, Mode.GUIDED) == Result.ACCEPTED
    assert rig.command(400, 1) == Result.ACCEPTED
    rig.sensors_on = False  # ODOMETRY goes on, the readings stop
    rig.tick(100)  # 1 s of wall time: beyond UUV_SIM_TIMEOUT (0.5 s)
    assert not rig.ap.armed and rig.ap.pose() is None
    assert any("stale" in t for t in rig.texts())
    assert rig.can.sent[-1] == (0,) * 8


def test_the_navigation_log_holds_the_estimate_its_sigmas_and_the_truth_side_by_side(make_rig, tmp_path):
    from uuv_autopilot.nav_log import NavLogWriter

    path = tmp_path / "nav.csv"
    rig = make_rig(StateSource.ESTIMATE, nav_log=NavLogWriter(path, metadata={"vehicle": "bluerov2_heavy"}))
    rig.tick(300)
    rig.ap.shutdown()
    log = read_nav_log(path)
    assert len(log["time_s"]) == 300 and log["time_s"][-1] == pytest.approx(2.99)
    aligned = log["health"] == 1
    assert aligned.sum() > 50 and set(log["health"][~aligned]) == {0.0}
    assert all(log["flying_estimate"] == 1.0)
    assert log["true_n_m"][-1] == TRUTH_NED_M[0] and math.isnan(log["est_n_m"][0])
    # the estimate sits at home, ODOMETRY 3.2 m away: the error column is that distance
    assert log["err_pos_m"][-1] == pytest.approx(math.hypot(3.0, 1.0), abs=0.05)
    assert 0.0 < log["sd_pd_m"][-1] < 0.05 and log["sd_pn_m"][-1] > 0.5  # depth observed, north not


def test_readings_and_odometry_in_one_receive_belong_to_the_tick_they_precede(make_rig):
    rig = make_rig(StateSource.ESTIMATE)
    rig.tick(250)
    t_filter = rig.ap.estimation.time_s
    # two periods in one receive: each ODOMETRY ticks once, with the readings before it
    for _ in range(2):
        while rig.k <= round(rig.sim_t * 400.0):
            r = rig.bank.update(TrueMotion(rig.k / 400.0, (0.0, 0.0, DEPTH_M, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6,
                                           (0.0,) * 6))
            rig.sim.queue += [s for s in (r.imu, r.magnetometer, r.pressure, r.dvl, r.gps) if s is not None]
            rig.k += 1
        rig.sim.queue.append(odometry(rig.sim_t, TRUTH_NED_M))
        rig.sim_t += 0.01
    ticks = rig.ap.task_stats["navigation"].runs
    rig.ap.iterate()
    assert rig.ap.task_stats["navigation"].runs == ticks + 2
    assert rig.ap.estimation.time_s == pytest.approx(t_filter + 0.02)


def test_the_navigation_log_keeps_to_the_log_rate_and_stops_at_the_shared_cap(make_rig, tmp_path):
    from uuv_autopilot.log_budget import LogBudget
    from uuv_autopilot.nav_log import NavLogWriter

    thinned, capped = tmp_path / "thinned.csv", tmp_path / "capped.csv"
    rig = make_rig(StateSource.TRUTH, nav_log=NavLogWriter(thinned, min_period_s=0.1))
    rig.tick(100)
    rig.ap.shutdown()
    assert len(read_nav_log(thinned)["time_s"]) == 10  # 1 s at 10 rows/s
    budget = LogBudget(20_000)
    rig = make_rig(StateSource.TRUTH, nav_log=NavLogWriter(capped, budget=budget))
    rig.tick(100)
    rig.ap.shutdown()
    assert capped.stat().st_size <= 20_000 and budget.spent
    assert 0 < len(read_nav_log(capped)["time_s"]) < 100
