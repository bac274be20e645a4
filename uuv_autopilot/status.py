"""What the autopilot reports, as functions of one frozen snapshot of its state.

The loop builds an :class:`AutopilotSnapshot` once per telemetry or status
pass (:meth:`uuv_autopilot.loop.Autopilot.snapshot`); everything reported in
that pass is computed from it: the HEARTBEAT/SYS_STATUS/VFR_HUD status
(:func:`status`), the NAMED_VALUE_FLOATs (:func:`named_values`), the
TelemetryFrame the GCS links encode (:func:`telemetry_frame`) and the
machine-readable status line on stderr (:func:`status_line`). No clock read,
no link, no parameter lookup here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocols.ardusub import EkfFlag, Mode
from protocols.dronecan_messages import INT14_MAX
from uuv_autopilot import telemetry as tm
from uuv_autopilot.escs import EscSnapshot
from uuv_autopilot.failsafe import Failsafe, FailsafeDecision
from uuv_autopilot.gnc.controller import ControllerOutput, ControllerState
from uuv_autopilot.gnc.estimator import Aid, EkfHealth, EkfStatus
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.gnc.vec import Vec3
from uuv_autopilot.mission.protocol import CurrentOut
from uuv_autopilot.telemetry import TelemetryFrame


@dataclass(frozen=True)
class ClockFigures:
    """The loop clock's figures at the moment of the snapshot."""

    rate_hz: float  # achieved
    overruns: int
    work_mean_s: float
    work_max_s: float


@dataclass(frozen=True)
class AutopilotSnapshot:
    """The autopilot's state at one moment, as everything it reports needs it."""

    vehicle_time_s: float  # time_boot_ms of telemetry
    unix_time_s: float
    armed: bool
    mode: Mode
    mode_name: str
    uses_pilot_input: bool
    decision: FailsafeDecision | None
    vehicle: tm.VehicleSnapshot | None  # the last sim-link state, None before the first
    state_age_s: float | None  # None: no state yet
    state_fresh: bool
    escs: tuple[EscSnapshot, ...]
    esc_alive: tuple[bool, ...]
    output: ControllerOutput | None  # of the last control tick, None while not controlling
    reference: ControllerState | None  # the reference that output tracked
    control_rate_hz: float
    clock: ClockFigures
    outputs: tuple[int, ...]  # the last RawCommand's int14 values
    max_heave_n: float  # what the thrusters make on the heave axis (VFR_HUD's throttle scale)
    comm_errors: int
    origin: GlobalOrigin | None
    home_ned_m: Vec3
    home_alt_m: float | None  # AMSL, None without an origin
    mission_current: CurrentOut  # MISSION_CURRENT as it stands
    uid: int
    rawcommands_sent: int
    errors: int
    ekf: EkfStatus | None = None  # the estimator's, None before its first reading
    last_failsafe: Failsafe | None = None  # the failsafe that triggered last since boot


def status(s: AutopilotSnapshot) -> tm.StatusSnapshot:
    """Arming, mode and health for HEARTBEAT, SYS_STATUS and VFR_HUD."""
    d = s.decision
    throttle = 50
    if s.output is not None and s.max_heave_n > 0:
        # heave force is + down (NED); the throttle goes up from 50 for thrust upwards
        throttle = round(50.0 - 50.0 * s.output.tau_achieved[2] / s.max_heave_n)
    return tm.StatusSnapshot(
        armed=s.armed,
        mode=s.mode,
        failsafe_active=d is not None and d.any_active,
        state_healthy=s.state_fresh,
        escs_healthy=all(s.esc_alive),
        pilot_input_expected=s.uses_pilot_input,
        pilot_input_healthy=not (d is not None and Failsafe.PILOT_INPUT in d.active),
        load_permille=int(min(1000.0, 1000.0 * s.clock.work_mean_s * s.control_rate_hz)),
        throttle_pct=throttle,
        comm_errors=s.comm_errors,
    )


def _named(name: str, index: int) -> str:
    return name if len(name) <= tm.NAMED_VALUE_LEN else f"TH{index}"


def _tracking_errors(out: ControllerOutput) -> tuple[float, float]:
    """|x~| (m) and the attitude error angle (deg)."""
    e = out.tracking.e
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), math.degrees(out.tracking.error_angle_rad)


def named_values(s: AutopilotSnapshot) -> tuple[tuple[str, float], ...]:
    """Loop figures, tracking errors, V of eq. (21) and theta^ by name."""
    values = [("LOOP_HZ", s.clock.rate_hz), ("OVERRUNS", float(s.clock.overruns)),
              ("LOOP_US", s.clock.work_mean_s * 1e6)]
    out = s.output
    if out is not None:
        trk, att = _tracking_errors(out)
        values += [("TRK_ERR", trk), ("ATT_ERR", att), ("LYAP_V", out.V)]
        values += [(_named(name, i), value) for i, (name, value) in enumerate(zip(out.theta_names, out.theta_hat))]
    return tuple(values)


def ekf_report(e: EkfStatus) -> tm.EkfReport:
    """EKF_STATUS_REPORT of the estimator's status, with ArduPilot's flag meanings.

    Attitude, and relative and absolute position (the local frame is anchored at home and
    re-anchored by GPS at the surface), while aligned and not UNUSABLE; velocity while the DVL
    is fused (dead reckoning without it); vertical position while depth is fused.
    """
    if e.health is EkfHealth.INITIALISING:
        flags = EkfFlag.UNINITIALIZED
    elif e.health is EkfHealth.UNUSABLE:
        flags = EkfFlag(0)
    else:
        flags = (EkfFlag.ATTITUDE | EkfFlag.POS_HORIZ_REL | EkfFlag.POS_HORIZ_ABS | EkfFlag.PRED_POS_HORIZ_REL
                 | EkfFlag.PRED_POS_HORIZ_ABS)
        if Aid.DVL not in e.missing:
            flags |= EkfFlag.VELOCITY_HORIZ | EkfFlag.VELOCITY_VERT
        if Aid.DEPTH not in e.missing:
            flags |= EkfFlag.POS_VERT_ABS
    return tm.EkfReport(int(flags), e.velocity_variance, e.pos_horiz_variance, e.pos_vert_variance,
                        e.compass_variance)


def _esc_telemetry(e: EscSnapshot) -> tm.EscTelemetry | None:
    if e.last_status_s is None:
        return None
    temp = e.temperature_k - 273.15 if math.isfinite(e.temperature_k) else 0.0
    return tm.EscTelemetry(float(e.rpm), e.voltage_v, e.current_a, temp)


def telemetry_frame(s: AutopilotSnapshot) -> TelemetryFrame:
    """Everything the GCS links may report in this pass."""
    boot = s.vehicle_time_s
    reference = None
    if s.reference is not None and s.output is not None:
        pr, ar = s.reference.position_ref, s.reference.attitude_ref
        reference = tm.ReferenceSnapshot(boot, pr.x_d, pr.v_d, pr.a_d, ar.q_d, ar.omega_d)
    return TelemetryFrame(
        time_s=boot,
        unix_time_s=s.unix_time_s,
        status=status(s),
        vehicle=s.vehicle,
        reference=reference,
        outputs=tuple(v / INT14_MAX for v in s.outputs[:16]),
        escs=tuple(_esc_telemetry(e) for e in s.escs[:8]),
        named_values=named_values(s),
        origin=s.origin,
        home_ned_m=s.home_ned_m,
        home_alt_m=s.home_alt_m,
        mission_current=s.mission_current,
        uid=s.uid,
        ekf=None if s.ekf is None else ekf_report(s.ekf),
    )


def status_line(s: AutopilotSnapshot) -> str:
    """One machine-readable line (uuv-sim and the process tests read it): key=value pairs."""
    age = "inf" if s.state_age_s is None else f"{s.state_age_s * 1e3:.0f}"
    trk = att = math.nan
    if s.output is not None:
        trk, att = _tracking_errors(s.output)
    pos = "nan,nan,nan" if s.vehicle is None else ",".join(f"{v:.3f}" for v in s.vehicle.position_ned_m)
    active = ",".join(sorted(f.value for f in s.decision.active)) if s.decision else ""
    healthy = s.state_fresh and all(s.esc_alive)
    return (
        f"uuv-autopilot status mode={s.mode_name} armed={int(s.armed)} healthy={int(healthy)} "
        f"state_age_ms={age} escs_alive={sum(s.esc_alive)}/{len(s.esc_alive)} pos_ned_m={pos} trk_err_m={trk:.4f} "
        f"att_err_deg={att:.3f} loop_hz={s.clock.rate_hz:.1f} overruns={s.clock.overruns} "
        f"work_us={s.clock.work_mean_s * 1e6:.0f} rawcommands={s.rawcommands_sent} "
        f"errors={s.errors} failsafes={active or '-'} "
        f"last_failsafe={s.last_failsafe.value if s.last_failsafe else '-'} "
        f"mission={s.mission_current.seq}/{s.mission_current.total} ekf={'-' if s.ekf is None else s.ekf.health.value}"
    )
