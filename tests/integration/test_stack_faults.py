"""Faults through the whole stack: what must be seen, and how fast.

Closed-loop faults run in lockstep (repeatable, immune to this machine's
pauses); the two whose requirement is a wall-clock reaction (the plant killed:
the autopilot's clock would stop with it in lockstep; the autopilot killed:
the ESC command timeout) run in real time and are measured on the host's
CLOCK_MONOTONIC, shared by the processes, with a margin for the pauses of
this VM (10-200 ms several times every 10 s).

Bounds and why:

- plant killed: state stale after UUV_SIM_TIMEOUT (0.5 s) and then disarmed,
  every ESC lost after UUV_ESC_TIMEOUT (0.5 s) plus one Status period (50 ms),
  each checked with a 0.3 s margin for pauses, which keeps all of them inside
  the requirement's 1 s.
- autopilot killed: every ESC command zero within the plant's ESC command
  timeout (0.5 s, simulation time) plus one sim-link period after the last
  RawCommand; then, with thrust gone and g(q) = 0 (paper vehicle: CB = CG,
  neutrally buoyant), the kinetic energy T = 1/2 nu^T M nu obeys
  dT/dt = -nu^T D(nu) nu <= -2 alpha T, alpha = min_i d_lin,i / M_ii (C(nu)
  does no work), so T(t) <= T(t_z) e^{-2 alpha (t - t_z)}: checked as such,
  and the vehicle is at rest (every |nu_i| < 0.02) by the time that bound
  says.
- GCS silent: the FS_GCS_ENABLE action (SURFACE here) after FS_GCS_TIMEOUT
  (1 s here), no earlier than the timeout after the last heartbeat the ground
  station may have sent (it beats once a second) and no later than the
  timeout after it stopped, plus a 0.5 s margin.
- 20 % of CAN frames dropped: a RawCommand is 3 frames, so about half of them
  (0.8^3 = 51 % get through) reach the ESCs, which hold the last command: a
  mean extra hold of one control period (10 ms) against time constants of
  1 s, so the step still settles within the nominal time bound, with the
  tolerance doubled as margin.
- a thruster failing: until the autopilot declares its ESC lost (1 s of wall
  time, many seconds of lockstep time) the dead thruster is an unmodelled
  disturbance the feedback fights (position held within 0.3 m); after the
  re-allocation over the other seven, steps settle as nominal with the
  tolerance doubled.
- plant restarted: the same autopilot process (same pid) sees the new
  reset_counter, says so, becomes healthy again, arms and settles a step
  within the nominal bound.
- model error +-30 %, adaptation on: over identical repeated manoeuvres the
  RMS tracking error of the last cycle is below that of the first.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from stack_harness import (
    REF_ATT_BW_RADS,
    REF_POS_BW_RADS,
    Flight,
    attitude_errors_deg,
    settle_bound_s,
)

from protocols.ardusub import Mode, Sensor
from protocols.dronecan import ESC_STATUS_RATE_HZ
from uuv_autopilot.controller_log import read_log
from uuv_autopilot.gnc.model import Model
from uuv_autopilot.params import ParamStore
from uuv_autopilot.vehicles import load_vehicle

pytestmark = pytest.mark.slow

PAUSE_MARGIN_S = 0.3
ESC_STATUS_PERIOD_S = 1.0 / ESC_STATUS_RATE_HZ
PLANT_ESC_TIMEOUT_S = 0.5
DEFAULTS = ParamStore()  # no file: every parameter at its default
REST_SPEED = 0.02


def collect_texts(flight: Flight, seconds: float, *, source=None) -> dict[str, float]:
    """Every STATUSTEXT for seconds of wall time: text -> first arrival (CLOCK_MONOTONIC)."""
    gcs = source or flight.gcs
    out: dict[str, float] = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if source is None:
            flight.pump(0.02)
        else:
            flight.stack.poll_monitor(0.02)
        for st in gcs.take_statustexts():
            out.setdefault(st.text, st.time_s)
    return out


def step_error(flight: Flight, target, t0: float) -> tuple[np.ndarray, np.ndarray]:
    log = flight.truth()
    sel = log.time_s >= t0
    return log.time_s[sel], np.linalg.norm(log.position_ned_m[sel] - np.asarray(target), axis=1)


def settled_after(t: np.ndarray, err: np.ndarray, tol: float) -> float:
    bad = np.nonzero(err > tol)[0]
    return float(t[bad[-1]] - t[0]) if len(bad) else 0.0


def test_plant_killed_the_autopilot_reports_stale_state_every_esc_lost_and_disarms_within_1s(tmp_path, record_property):
    with Flight(tmp_path, clock="realtime", plant_args=("--initial-depth", "2")) as f:
        f.arm_guided()
        f.run_for(1.0)
        f.texts()
        escs = len(load_vehicle(f.config.vehicle).thrusters)
        t_kill = time.monotonic()
        f.stack.kill_plant()
        texts = collect_texts(f, 3.0)
        tel = f.gcs.telemetry()
        autopilot_alive = f.stack.autopilot.poll() is None
    delays = {text: round(t - t_kill, 3) for text, t in texts.items()}
    record_property("measured", delays)
    stale = delays.get("Failsafe: sim-link state stale, thrust zero")
    disarmed = delays.get("Disarmed by failsafe: sim-link state stale")
    lost = [delays.get(f"Failsafe: ESC {e} lost, thruster marked failed") for e in range(escs)]
    assert autopilot_alive, delays
    stale_bound = DEFAULTS.get("UUV_SIM_TIMEOUT") + PAUSE_MARGIN_S
    lost_bound = DEFAULTS.get("UUV_ESC_TIMEOUT") + ESC_STATUS_PERIOD_S + PAUSE_MARGIN_S
    assert max(stale_bound, lost_bound) <= 1.0, "the bounds must lie within the requirement's 1 s"
    assert stale is not None and stale <= stale_bound, delays
    assert disarmed is not None and disarmed <= stale_bound, delays
    assert all(d is not None for d in lost), delays
    assert max(lost) <= lost_bound, delays
    assert not tel.heartbeat.armed
    assert tel.sensors_health is not None and not tel.sensors_health & (Sensor.AHRS | Sensor.MOTOR_OUTPUTS)


def test_autopilot_killed_the_escs_zero_their_thrust_and_the_vehicle_comes_to_rest(tmp_path, record_property):
    vehicle = load_vehicle("paper")
    model = Model.from_vehicle(vehicle)
    m = np.array(model.M)
    alpha = min(model.d_lin[i] / m[i][i] for i in range(6))
    rest_energy = 0.5 * min(m[i][i] for i in range(6)) * REST_SPEED ** 2

    def kinetic_energy(log) -> np.ndarray:
        nu = np.hstack([log.velocity_body_ms, log.rates_body_rads])
        return 0.5 * np.einsum("ij,jk,ik->i", nu, m, nu)

    with Flight(tmp_path, vehicle="paper", clock="realtime", plant_args=("--initial-depth", "3")) as f:
        f.arm_guided()
        f.send_position((1.5, 1.0, 4.0))
        f.run_for(4.0)  # mid-move: the reference is near its peak speed
        f.stack.kill_autopilot()
        moving = f.truth().velocity_body_ms[-1]
        assert np.linalg.norm(moving) > 0.05, f"the vehicle should be moving when the autopilot dies: {moving}"
        # the ESCs hold the last command for their timeout, then the rotors spin down (lag 0.1 s): 1 s is 10 lags
        f.run_for(PLANT_ESC_TIMEOUT_S + 1.5, killed=("uuv-autopilot",))
        log = f.truth()
        t = log.time_s
        t_last = float(t[np.nonzero(np.diff(log.rawcommands) > 0)[0][-1] + 1])
        t_z = t_last + PLANT_ESC_TIMEOUT_S + 1.0 / log.header.odometry_rate_hz + 1.0
        energy_z = float(kinetic_energy(log)[np.searchsorted(t, t_z)])
        rest_in = max(0.0, math.log(energy_z / rest_energy)) / (2.0 * alpha)
        f.run_until(t_z + rest_in + 1.0, wall_timeout_s=60.0 + rest_in, killed=("uuv-autopilot",))
        log = f.truth()
    t = log.time_s
    period = 1.0 / log.header.odometry_rate_hz
    zero_by = t_last + PLANT_ESC_TIMEOUT_S + period + 1e-9
    after = t >= zero_by
    energy = kinetic_energy(log)
    nu = np.hstack([log.velocity_body_ms, log.rates_body_rads])
    report = (f"last RawCommand at {t_last:.3f} s, commands zero from {zero_by:.3f} s; energy {energy_z:.2f} J at "
              f"{t_z:.2f} s, rest (|nu_i| < {REST_SPEED}) due {rest_in:.1f} s later; final max |nu_i| "
              f"{np.abs(nu[-1]).max():.4f}")
    record_property("measured", report)
    assert after.any(), report
    assert np.all(log.commands[after] == 0.0), report
    before = np.abs(log.thrust_n[t <= t_last]).max()
    spun_down = t >= zero_by + 0.5  # five rotor lags: under 1 %
    assert np.abs(log.thrust_n[spun_down]).max() <= 0.01 * before + 1e-6, report
    i_z = int(np.searchsorted(t, t_z))
    bound = energy[i_z] * np.exp(-2.0 * alpha * (t[i_z:] - t[i_z]))
    assert np.all(energy[i_z:] <= bound * 1.001 + 1e-9), report
    assert np.abs(nu[-1]).max() < REST_SPEED, report


def test_gcs_silent_the_configured_failsafe_acts_after_fs_gcs_timeout(tmp_path, record_property):
    timeout_s = 1.0
    params = (("FS_GCS_ENABLE", 4.0), ("FS_GCS_TIMEOUT", timeout_s))  # 4: SURFACE
    with Flight(tmp_path, params=params, plant_args=("--initial-depth", "3")) as f:
        f.arm_guided()
        f.run_for(2.0)
        f.stack.monitor.take_statustexts()
        f.pump(0.0)  # the last chance for the ground station to beat
        t_silent = time.monotonic()
        depth_before = f.truth().position_ned_m[-1][2]
        texts = collect_texts(f, timeout_s + 2.0, source=f.stack.monitor)
        f.stack.poll_monitor(1.2)  # a heartbeat after the change
        hb = f.stack.monitor.telemetry().heartbeat
        t_now = f.sim_time()
        while f.sim_time() < t_now + 10.0:
            f.stack.poll_monitor(0.05)
        depth_after = f.truth().position_ned_m[-1][2]
    acted = texts.get("Failsafe: GCS lost, surfacing")
    report = f"texts {[(k, round(v - t_silent, 3)) for k, v in texts.items()]}"
    record_property("measured", f"{report}; depth {depth_before:.2f} -> {depth_after:.2f} m")
    assert acted is not None, report
    assert timeout_s - 1.0 - 0.05 <= acted - t_silent <= timeout_s + 0.5, report
    assert hb.mode == Mode.SURFACE and hb.armed, (hb, report)
    assert depth_after < depth_before - 1.0, (depth_before, depth_after)


def test_with_20_percent_of_can_frames_dropped_steps_still_settle_within_the_looser_bound(tmp_path, record_property):
    target = (2.0, 0.0, 3.0)
    with Flight(tmp_path, plant_args=("--can-drop", "0.2", "--seed", "3")) as f:
        f.arm_guided()
        f.run_for(1.0)
        start = f.truth().position_ned_m[-1]
        t0 = f.send_position(target)
        f.run_until(t0 + 35.0)
        t, err = step_error(f, target, t0)
        q_t = (0.0, 1.0, 0.0, 0.0)
        t1 = f.send_attitude(q_t)
        f.run_until(t1 + 35.0)
        log = f.truth()
    step = float(np.linalg.norm(np.asarray(target) - start))
    bound = settle_bound_s(step, 0.1, REF_POS_BW_RADS)
    sel = log.time_s >= t1
    att = attitude_errors_deg(q_t, log.q[sel])
    att_bound = settle_bound_s(180.0, 5.0, REF_ATT_BW_RADS)
    report = (f"position settled (0.2 m) after {settled_after(t, err, 0.2):.1f} s (bound {bound:.1f}), final "
              f"{err[-1]:.3f} m; attitude settled (10 deg) after {settled_after(log.time_s[sel], att, 10.0):.1f} s "
              f"(bound {att_bound:.1f}), final {att[-1]:.2f} deg")
    record_property("measured", report)
    assert settled_after(t, err, 0.2) <= bound, report
    assert err[-1] <= 0.06, report
    assert settled_after(log.time_s[sel], att, 10.0) <= att_bound, report
    assert att[-1] <= 4.0, report


def test_a_thruster_failing_mid_run_is_seen_as_esc_lost_and_reallocation_keeps_tracking(tmp_path, record_property):
    hold, first, second = (0.0, 0.0, 3.0), (2.0, 1.0, 3.0), (0.0, 0.0, 3.0)
    fail_at = 150.0  # after the stack is up and armed even at 25x real time (lockstep runs while it starts)
    lost = "Failsafe: ESC 0 lost, thruster marked failed"
    with Flight(tmp_path, plant_args=("--fail-thruster", f"0@{fail_at:g}", "--initial-depth", "3")) as f:
        assert f.sim_time() < fail_at - 15.0, "the stack came up too late for the scheduled failure"
        f.arm_guided()
        f.send_position(hold)
        f.run_until(fail_at - 5.0)
        t_a = f.send_position(first)  # the failure comes mid-move, near the reference's peak speed
        f.run_until(fail_at)
        texts: dict[str, float] = {}
        deadline = time.monotonic() + 10.0
        while lost not in texts and time.monotonic() < deadline:
            texts.update(collect_texts(f, 0.2))
        t_seen = f.sim_time()
        f.run_until(max(t_seen, t_a + 30.0) + 1.0)
        t_b = f.send_position(second)
        f.run_until(t_b + 30.0)
        texts.update(collect_texts(f, 0.2))
        hb = f.gcs.telemetry().heartbeat
        log = f.truth()
    t = log.time_s
    sel_a, sel_b = (t >= t_a) & (t < t_b), t >= t_b
    err_a = np.linalg.norm(log.position_ned_m[sel_a] - np.asarray(first), axis=1)
    err_b = np.linalg.norm(log.position_ned_m[sel_b] - np.asarray(second), axis=1)
    bound = settle_bound_s(float(np.linalg.norm(np.subtract(first, hold))), 0.1, REF_POS_BW_RADS)
    settled_a, settled_b = settled_after(t[sel_a], err_a, 0.2), settled_after(t[sel_b], err_b, 0.2)
    report = (f"failed at {fail_at:g} s, ESC 0 lost seen at t = {t_seen:.1f} s; first step settled (0.2 m) after "
              f"{settled_a:.1f} s, final {err_a[-1]:.3f} m; second step (re-allocated) after {settled_b:.1f} s, final "
              f"{err_b[-1]:.3f} m; bound {bound:.1f} s; texts {sorted(texts)}")
    record_property("measured", report)
    assert lost in texts, report
    assert not any(x.startswith("Failsafe: ESC") and x != lost for x in texts), report
    assert hb.armed and hb.mode == Mode.GUIDED, report
    assert np.all(log.thrust_n[t > fail_at + 0.01, 0] == 0.0), report
    assert np.all(log.commands[t > t_seen + 0.1, 0] == 0.0), "the autopilot should stop commanding the lost thruster"
    assert settled_a <= bound and err_a[-1] <= 0.1, report
    assert settled_b <= bound and err_b[-1] <= 0.06, report


def test_plant_restarted_the_autopilot_recovers_without_a_restart_of_its_own(tmp_path, record_property):
    target = (1.0, 1.0, 2.0)
    with Flight(tmp_path, plant_args=("--initial-depth", "1")) as f:
        pid = f.stack.autopilot.pid
        f.arm_guided()
        f.run_for(2.0)
        f.stack.kill_plant()
        before = collect_texts(f, 1.5)
        f.stack.start_plant()
        f.stack.wait_healthy(30.0)
        after = collect_texts(f, 1.0)
        hb = f.gcs.telemetry().heartbeat
        assert not hb.armed, "the autopilot must not stay armed across a plant restart"
        f.arm_guided()
        t0 = f.send_position(target)
        f.run_until(t0 + 30.0)
        t, err = step_error(f, target, t0)
        same_process = f.stack.autopilot.pid == pid and f.stack.autopilot.poll() is None
        start = f.truth().position_ned_m[0]
    texts = {**before, **after}
    report = f"texts {sorted(texts)}"
    record_property("measured", f"{report}; step settled (0.1 m) after {settled_after(t, err, 0.1):.1f} s")
    assert "Failsafe: sim-link state stale, thrust zero" in texts, report
    assert "Sim-link state fresh again" in texts and "Sim link: plant restarted" in texts, report
    assert same_process, report
    bound = settle_bound_s(float(np.linalg.norm(np.subtract(target, start))), 0.1, REF_POS_BW_RADS)
    assert settled_after(t, err, 0.1) <= bound, f"{report}; settled after {settled_after(t, err, 0.1):.1f} s"


def test_model_error_30_percent_with_adaptation_errors_at_the_end_below_those_at_the_start(tmp_path, record_property):
    a, b = (0.0, 0.0, 3.0), (2.0, 2.0, 4.0)
    half_s = 10.0
    cycles = 6
    with Flight(tmp_path, vehicle="paper", plant_args=("--model-error", "0.3", "--seed", "5",
                                                        "--initial-depth", "3")) as f:
        f.arm_guided()
        f.send_position(a)
        f.run_for(5.0)
        starts = []
        for _ in range(cycles):
            starts.append(f.send_position(b))
            f.run_until(starts[-1] + half_s)
            f.send_position(a)
            f.run_until(starts[-1] + 2 * half_s)
        end = f.sim_time()
    log = read_log(f.stack.controller_log_path)
    t = log["time_s"]
    err = np.linalg.norm(np.stack([log[n] for n in ("err_n_m", "err_e_m", "err_d_m")], axis=1), axis=1)
    bounds = starts + [end]
    rms = [float(np.sqrt(np.mean(err[(t >= lo) & (t < hi)] ** 2))) for lo, hi in zip(bounds[:-1], bounds[1:])]
    record_property("measured", f"RMS |x - x_d| per cycle: {[round(r, 4) for r in rms]}")
    assert rms[-1] < rms[0], f"RMS |x - x_d| per cycle: {rms}"
