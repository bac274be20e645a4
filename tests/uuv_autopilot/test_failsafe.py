"""Failsafe decisions with stepped time: each trigger, its action, its announcement, its recovery."""

import dataclasses

import pytest

from protocols.ardusub import FsGcsAction, FsPilotAction, Mode
from uuv_autopilot.failsafe import Failsafe, FailsafeInputs, FailsafeMonitor, FailsafeSettings

ALIVE = (True,) * 4
BASE = FailsafeInputs(
    now_s=10.0, armed=True, mode=Mode.GUIDED, pilot_mode=False, last_state_s=10.0, esc_alive=ALIVE,
    last_gcs_heartbeat_s=10.0, last_pilot_s=None, last_target_s=None,
)


def at(**changes):
    return dataclasses.replace(BASE, **changes)


def texts(decision):
    return [a.text for a in decision.announcements]


def test_all_fresh_means_nothing_active():
    d = FailsafeMonitor().update(BASE)
    assert not d.any_active and not d.disarm and not d.zero_thrust and d.set_mode is None and not d.announcements


def test_stale_state_zeroes_thrust_and_disarms_and_announces_once():
    m = FailsafeMonitor(FailsafeSettings(state_timeout_s=0.5))
    m.update(BASE)
    fresh = m.update(at(now_s=10.5))
    assert not fresh.zero_thrust
    stale = m.update(at(now_s=10.51))
    assert stale.zero_thrust and stale.disarm and Failsafe.SIM_STATE in stale.active
    assert any("stale" in t for t in texts(stale))
    again = m.update(at(now_s=10.6, armed=False))
    assert again.zero_thrust and not again.disarm and not again.announcements
    back = m.update(at(now_s=10.7, last_state_s=10.7, armed=False))
    assert not back.zero_thrust and texts(back) == ["Sim-link state fresh again"]


def test_no_state_at_boot_is_active_but_quiet():
    d = FailsafeMonitor().update(at(last_state_s=None, armed=False))
    assert d.zero_thrust and Failsafe.SIM_STATE in d.active and not d.announcements and not d.disarm


def test_lost_esc_is_marked_failed_and_announced_only_after_it_was_alive():
    m = FailsafeMonitor()
    boot = m.update(at(esc_alive=(False,) * 4, armed=False))
    assert boot.failed_escs == frozenset({0, 1, 2, 3}) and not boot.announcements
    m.update(at(esc_alive=ALIVE))
    lost = m.update(at(esc_alive=(True, True, False, True)))
    assert lost.failed_escs == frozenset({2}) and Failsafe.ESC in lost.active and not lost.disarm
    assert texts(lost) == ["Failsafe: ESC 2 lost, thruster marked failed"]
    back = m.update(at(esc_alive=ALIVE))
    assert not back.failed_escs and texts(back) == ["ESC 2 alive again"]


@pytest.mark.parametrize(
    "action,disarm,mode",
    [
        (FsGcsAction.WARN_ONLY, False, None),
        (FsGcsAction.DISARM, True, None),
        (FsGcsAction.DEPTH_HOLD, False, Mode.ALT_HOLD),
        (FsGcsAction.SURFACE, False, Mode.SURFACE),
    ],
)
def test_gcs_heartbeat_loss_acts_once_after_the_timeout(action, disarm, mode):
    m = FailsafeMonitor(FailsafeSettings(gcs_action=action, gcs_timeout_s=5.0))
    assert not m.update(at(now_s=15.0, last_state_s=15.0)).active
    d = m.update(at(now_s=15.01, last_state_s=15.01))
    assert d.disarm == disarm and d.set_mode == mode and Failsafe.GCS in d.active
    assert "MYGCS: 255, heartbeat lost" in texts(d)
    later = m.update(at(now_s=16.0, last_state_s=16.0))
    assert not later.disarm and later.set_mode is None and Failsafe.GCS in later.active
    back = m.update(at(now_s=16.5, last_state_s=16.5, last_gcs_heartbeat_s=16.4))
    assert Failsafe.GCS not in back.active and "GCS heartbeat back" in texts(back)


def test_gcs_failsafe_waits_for_a_first_heartbeat_and_respects_disabled():
    never = FailsafeMonitor().update(at(now_s=100.0, last_state_s=100.0, last_gcs_heartbeat_s=None))
    assert not never.active
    disabled = FailsafeMonitor(FailsafeSettings(gcs_action=FsGcsAction.DISABLED))
    assert not disabled.update(at(now_s=100.0, last_state_s=100.0)).active


def test_gcs_loss_while_disarmed_warns_but_does_not_trigger_until_armed():
    m = FailsafeMonitor()
    d = m.update(at(now_s=20.0, last_state_s=20.0, armed=False))
    assert "MYGCS: 255, heartbeat lost" in texts(d) and not d.disarm and Failsafe.GCS not in d.active
    armed = m.update(at(now_s=21.0, last_state_s=21.0))
    assert armed.disarm


def test_gcs_lost_warning_repeats_every_30_s():
    m = FailsafeMonitor(FailsafeSettings(gcs_action=FsGcsAction.WARN_ONLY))
    warnings = 0
    for k in range(0, 700):
        now = 16.0 + 0.1 * k
        warnings += texts(m.update(at(now_s=now, last_state_s=now))).count("MYGCS: 255, heartbeat lost")
    assert warnings == 3  # at 16 s, 46 s and 76 s


def test_pilot_input_loss_in_pilot_modes_disarms_and_centres_sticks():
    m = FailsafeMonitor(FailsafeSettings(pilot_action=FsPilotAction.DISARM, pilot_timeout_s=3.0))
    ok = m.update(at(mode=Mode.MANUAL, pilot_mode=True, last_pilot_s=7.0))
    assert not ok.pilot_neutral
    lost = m.update(at(now_s=10.01, last_state_s=10.01, mode=Mode.MANUAL, pilot_mode=True, last_pilot_s=7.0))
    assert lost.pilot_neutral and lost.disarm and Failsafe.PILOT_INPUT in lost.active
    assert texts(lost) == ["Failsafe: lost manual control, disarming"]


def test_pilot_input_warn_only_and_not_in_guided():
    m = FailsafeMonitor(FailsafeSettings(pilot_action=FsPilotAction.WARN_ONLY))
    d = m.update(at(mode=Mode.STABILIZE, pilot_mode=True, last_pilot_s=0.0))
    assert d.pilot_neutral and not d.disarm and d.announcements
    guided = FailsafeMonitor().update(at(last_pilot_s=None))
    assert not guided.pilot_neutral and Failsafe.PILOT_INPUT not in guided.active


def test_a_moving_target_whose_stream_stops_is_held_once():
    m = FailsafeMonitor(FailsafeSettings(target_timeout_s=3.0))
    assert not m.update(at(last_target_s=7.0, target_moves=True)).hold_target
    d = m.update(at(now_s=10.01, last_state_s=10.01, last_target_s=7.0, target_moves=True))
    assert d.hold_target and Failsafe.TARGET in d.active and texts(d) == ["Failsafe: target stream lost, holding"]
    # held: the target no longer moves, the failsafe stays active until a fresh target
    again = m.update(at(now_s=11.0, last_state_s=11.0, last_target_s=7.0, target_moves=False))
    assert not again.hold_target and Failsafe.TARGET in again.active and not again.announcements
    fresh = m.update(at(now_s=11.1, last_state_s=11.1, last_target_s=11.05))
    assert Failsafe.TARGET not in fresh.active


def test_a_target_that_does_not_move_is_held_without_a_failsafe():
    m = FailsafeMonitor(FailsafeSettings(target_timeout_s=3.0))
    for now in (10.01, 20.0, 60.0):  # a one-shot goto, long after
        d = m.update(at(now_s=now, last_state_s=now, last_gcs_heartbeat_s=now, last_target_s=7.0))
        assert not d.hold_target and Failsafe.TARGET not in d.active and not d.announcements


def test_a_disarming_failsafe_names_itself_and_the_awaited_gcs():
    m = FailsafeMonitor(FailsafeSettings(gcs_timeout_s=5.0, gcs_sysid=245))
    d = m.update(at(now_s=15.01, last_state_s=15.01))
    assert d.disarm and d.disarm_reason == "MYGCS 245 heartbeat lost"
    assert "MYGCS: 245, heartbeat lost" in texts(d) and m.last_triggered is Failsafe.GCS
    stale = FailsafeMonitor().update(at(last_state_s=9.0))
    assert stale.disarm and stale.disarm_reason == "sim-link state stale"
    pilot = FailsafeMonitor().update(at(mode=Mode.MANUAL, pilot_mode=True, last_pilot_s=1.0))
    assert pilot.disarm and pilot.disarm_reason == "lost manual control"
    assert FailsafeMonitor().update(BASE).disarm_reason is None


def test_settings_refuse_non_positive_timeouts():
    with pytest.raises(ValueError, match="gcs_timeout_s"):
        FailsafeSettings(gcs_timeout_s=0.0)
