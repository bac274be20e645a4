"""Motions a ground station flies in GUIDED, and the watch of the vehicle's telemetry.

:func:`goto` streams a position target and :func:`hold_attitude` an attitude
target until the vehicle is there, on the vehicle's clock (vehicle time,
:mod:`tools.gcs_client.connection`), so they work against a lockstep stack as
against a real-time one. Both stop at once, with the vehicle's reason, when it
refuses the target (a STATUSTEXT starting with :data:`protocols.ardusub.TARGET_REFUSED`:
target messages have no acknowledgement), disarms or leaves GUIDED (with the
STATUSTEXT that said why, or the failsafe it names when asked).
:func:`watch` hands on the STATUSTEXTs as they come and a telemetry snapshot
every interval (wall clock).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence

from protocols.ardusub import TARGET_REFUSED, Frame, Mode, local_frame_position, local_frame_yaw
from tools.gcs_client.client import GcsClient
from tools.gcs_client.connection import VehicleConnection
from tools.gcs_client.reports import MotionProgress, MotionResult, StatusText, WatchTick
from uuv_autopilot.gnc.attitude import error_angle, error_quaternion, normalize, to_euler
from uuv_autopilot.targets import wrap_pi

# the frames goto takes (uuv-gcs goto --frame)
GOTO_FRAMES = (Frame.LOCAL_NED, Frame.LOCAL_OFFSET_NED, Frame.BODY_NED, Frame.BODY_OFFSET_NED)


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


class _Watch:
    """The STATUSTEXTs of one motion, and whether the vehicle stopped obeying it (module docstring)."""

    def __init__(self, gcs: GcsClient) -> None:
        self.gcs = gcs
        self.texts: list[StatusText] = list(gcs.take_statustexts())
        self._ours = len(self.texts)  # texts from here on answer our targets
        self._start_heartbeat = gcs.telemetry().heartbeat  # may predate an arm or mode change just made

    def failure(self) -> str | None:
        self.texts.extend(self.gcs.take_statustexts())
        for t in self.texts[self._ours:]:
            if t.text.startswith(TARGET_REFUSED):
                return t.text
        hb = self.gcs.telemetry().heartbeat
        if hb is None or hb is self._start_heartbeat or (hb.armed and hb.mode == Mode.GUIDED):
            return None
        what = "disarmed" if not hb.armed else f"left GUIDED for {hb.mode_name}"
        why = self.gcs.explain_state(self.texts[self._ours:])
        return f"the vehicle {what}" + (f": {why}" if why else "")


def goto(gcs: GcsClient, position: Sequence[float], *, yaw_rad: float | None = None,
         frame: Frame = Frame.LOCAL_NED, tolerance_m: float = 0.3, yaw_tolerance_rad: float = math.radians(5.0),
         timeout_s: float = 60.0, rate_hz: float = 4.0,
         progress: Callable[[MotionProgress], None] | None = None) -> MotionResult:
    """Fly to a local position; the target is streamed at rate_hz (LOCAL_NED) until reached or timeout_s.

    The goal is what the frame means at the start (:func:`protocols.ardusub.local_frame_position`).
    Offset frames are sent once (each message is an offset from where the
    vehicle is when it arrives, so repeating one would move the goal);
    GUIDED holds the last target. Reached = within tolerance_m, and within
    yaw_tolerance_rad of the yaw when one is given. Vehicle time throughout.
    Ends early (``failure``) when the vehicle refuses the target, disarms or leaves GUIDED.
    """
    if frame not in GOTO_FRAMES:
        raise ValueError(f"frame {frame!r}: use LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED or BODY_OFFSET_NED")
    start = gcs.wait_telemetry()
    yaw_now = to_euler(start.q)[2]
    goal = local_frame_position(frame, tuple(position), start.position_ned_m, yaw_now)
    goal_yaw = local_frame_yaw(frame, yaw_rad, yaw_now) if yaw_rad is not None else None
    stream = frame == Frame.LOCAL_NED
    t0 = start.vehicle_time_s
    period = 1.0 / rate_hz
    sends = 0
    watch = _Watch(gcs)
    while True:
        tel = gcs.telemetry()
        elapsed = tel.vehicle_time_s - t0
        dist = _distance(tel.position_ned_m, goal)
        yaw_err = abs(wrap_pi(to_euler(tel.q)[2] - goal_yaw)) if goal_yaw is not None else 0.0
        yaw_deg = math.degrees(yaw_err) if goal_yaw is not None else None
        failure = watch.failure() if sends else None
        reached = failure is None and dist <= tolerance_m and yaw_err <= yaw_tolerance_rad
        if failure is None and (stream or sends == 0):
            gcs.send_position_target(position, yaw_rad=yaw_rad, frame=frame)
            sends += 1
        if progress is not None:
            progress(MotionProgress(elapsed, tel.position_ned_m, dist, yaw_deg, reached))
        if reached or failure is not None or elapsed >= timeout_s:
            return MotionResult(reached, elapsed, goal, None, dist, yaw_deg, tuple(watch.texts),
                                position_ned_m=tel.position_ned_m, reached_after_s=elapsed if reached else None,
                                failure=failure)
        gcs.wait_vehicle_time(tel.vehicle_time_s + period)


def hold_attitude(gcs: GcsClient, q: Sequence[float], *, body_rates_rads: Sequence[float] | None = None,
                  tolerance_deg: float = 5.0, timeout_s: float = 60.0, hold_s: float = 0.0, rate_hz: float = 10.0,
                  progress: Callable[[MotionProgress], None] | None = None) -> MotionResult:
    """Stream SET_ATTITUDE_TARGET until the attitude error angle is within tolerance_deg, then hold_s more.

    reached is True when the error was within tolerance by timeout_s and
    still is at the end of the hold; reached_after_s is when it first was (the hold not counted).
    Vehicle time throughout. Ends early (``failure``) when the vehicle refuses the target, disarms
    or leaves GUIDED.
    """
    qt = normalize(q)
    start = gcs.wait_telemetry(position=False)
    t0 = start.vehicle_time_s
    reached_at: float | None = None
    period = 1.0 / rate_hz
    watch = _Watch(gcs)
    sent = False
    while True:
        tel = gcs.telemetry()
        elapsed = tel.vehicle_time_s - t0
        failure = watch.failure() if sent else None
        if failure is None:
            gcs.send_attitude_target(qt, body_rates_rads=body_rates_rads)
            sent = True
        err = math.degrees(error_angle(error_quaternion(qt, tel.q)))
        within = err <= tolerance_deg
        if within and reached_at is None:
            reached_at = elapsed
        if progress is not None:
            progress(MotionProgress(elapsed, tel.position_ned_m, None, err, within))
        done_holding = reached_at is not None and elapsed - reached_at >= hold_s
        if failure is not None or done_holding or (reached_at is None and elapsed >= timeout_s):
            return MotionResult(bool(failure is None and done_holding and within), elapsed, None, qt, None, err,
                                tuple(watch.texts), position_ned_m=tel.position_ned_m, reached_after_s=reached_at,
                                failure=failure)
        gcs.wait_vehicle_time(tel.vehicle_time_s + period)


def watch(gcs: VehicleConnection, *, interval_s: float = 1.0, seconds: float | None = None,
          count: int | None = None) -> Iterator[WatchTick]:
    """The STATUSTEXTs as they arrive, and the telemetry every interval_s; ends after seconds or count snapshots.

    NoVehicleError when the vehicle's telemetry stops (:meth:`VehicleConnection.check_fresh`).
    """
    snapshots = 0
    start = time.monotonic()
    next_snapshot = start + interval_s
    while True:
        now = time.monotonic()
        if seconds is not None and now - start >= seconds:
            return
        gcs.poll(min(0.05, max(0.0, next_snapshot - now)))
        texts = gcs.take_statustexts()
        telemetry = None
        if time.monotonic() >= next_snapshot:
            telemetry = gcs.telemetry()
            snapshots += 1
            next_snapshot += interval_s
        if texts or telemetry is not None:
            yield WatchTick(texts, telemetry)
        if count is not None and snapshots >= count:
            return
        gcs.check_fresh()
