"""GUIDED: targets from the ground station through the reference model (ArduSub's GUIDED, in 6 DOF).

On entry the current pose is held. Validated targets (:mod:`uuv_autopilot.targets`)
then set the mode's target pose:

- a position target sets x_t (only its depth when depth_only), with its
  velocity v_t and acceleration a_t as feed-forward (zero when not given);
  a velocity target without position moves x_t from where it is; between
  messages x_t moves on with v_t and a_t (the reference model assumes the
  same constant-acceleration motion);
- yaw sets q_t to that heading with roll and pitch level, yaw rate turns q_t
  about NED down at that rate;
- an attitude target sets q_t to any unit quaternion (upside down included)
  with its body-rate feed-forward omega_t, and, when its thrust field is
  used, a depth rate (ArduSub's climb command).

A stream of targets that carry their own derivatives is a trajectory the
ground station planned, and is followed as given instead of being filtered a
second time: position targets with position, velocity and acceleration, and
attitude targets with all three body rates. Between samples the target moves
on with them, and with the derivatives more that the last samples show
over the sender's times between them (MAVLink carries none): the jerk from
their accelerations, and the angular acceleration and jerk from their body
rates (a parabola through the last three, differentiated at the newest,
so that no estimate lags by half a sample). The reference models take it as the reference once they
are close to it (gnc.reference_position, reference_attitude). Targets
without those fields go through the reference models as before.

A sample describes the trajectory at its own time (time_boot_ms), and it
arrives some network and scheduling delay later; applied as if it were of
now, a stream whose delay varies would make the reference jump at every
sample. :class:`SampleDelay` learns the offset between the sender's clock and
the mode's (the smallest arrival-minus-sample time: the least delayed
sample) and each sample is moved on along its own motion by the delay it
had beyond that, so consecutive samples join up.

When the target stream stops while the target moves (:attr:`GuidedMode.target_moves`;
the failsafe tells the mode through :meth:`GuidedMode.hold_last`), every rate is
zeroed: the last target is held. A target that does not move is held as it is.
The pilot sticks are ignored.
"""

from __future__ import annotations

from protocols.ardusub import Mode
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.modes.base import (
    ZERO3,
    FlightMode,
    ModeCommand,
    ModeInput,
    Pose,
    TargetPose,
    Vec3,
    clamp_depth,
    ned_yaw_rate_in_target_frame,
)
from uuv_autopilot.targets import GuidedAttitudeTarget, GuidedPositionTarget

# an attitude sample further from the last than this (s) starts a new trajectory: no acceleration from the two
MAX_SAMPLE_GAP_S = 1.0
# how fast the estimated offset between the sender's clock and ours may rise (s per s): 1000 ppm
OFFSET_DRIFT = 1e-3
# a delay beyond this (s) is not made up for: the stream stalled, and the sample is taken as of now
MAX_MADE_UP_S = 0.5


class SampleDelay:
    """How late each sample of a stream arrived, beyond the least delayed of the recent ones (module docstring).

    The offset between the two clocks is the least arrival-minus-sample time seen, allowed to rise by at
    most OFFSET_DRIFT per second (clocks drift; the least delay may grow), so that it never steps and the
    samples moved on by it join up; a stream restart (a gap, or the sender's clock going back) starts anew.
    """

    def __init__(self) -> None:
        self._offset_s: float | None = None
        self._last: tuple[float, float] | None = None  # (sample time, arrival) of the last sample

    def excess_s(self, *, sample_time_s: float | None, arrival_s: float) -> float:
        """Seconds to move this sample on by; 0 without a sample time."""
        if sample_time_s is None:
            return 0.0
        offset = arrival_s - sample_time_s
        last = self._last
        self._last = (sample_time_s, arrival_s)
        if self._offset_s is None or last is None or sample_time_s < last[0] or arrival_s - last[1] > MAX_SAMPLE_GAP_S:
            self._offset_s = offset
            return 0.0
        self._offset_s = min(self._offset_s + OFFSET_DRIFT * (arrival_s - last[1]), offset)
        excess = offset - self._offset_s
        return excess if excess <= MAX_MADE_UP_S else 0.0


def _append_sample(samples: list[tuple[float, Vec3]], when: float, value: Vec3) -> list[tuple[float, Vec3]]:
    """The last three samples of a stream with this one; a gap or a step back in time starts the stream anew."""
    if samples and not 0.0 < when - samples[-1][0] <= MAX_SAMPLE_GAP_S:
        samples = []
    return samples[-2:] + [(when, value)]


def _trend(samples: list[tuple[float, Vec3]]) -> tuple[Vec3, Vec3]:
    """First and second derivative at the newest sample of the parabola (or line) through the samples."""
    if len(samples) < 2:
        return ZERO3, ZERO3
    if len(samples) == 2:
        (t1, a), (t2, b) = samples
        return tuple((b[i] - a[i]) / (t2 - t1) for i in range(3)), ZERO3
    (t0, a), (t1, b), (t2, c) = samples
    # Lagrange parabola through the three, its derivatives at t2
    d0, d1, d2 = (t0 - t1) * (t0 - t2), (t1 - t0) * (t1 - t2), (t2 - t0) * (t2 - t1)
    k0, k1, k2 = (t2 - t1) / d0, (t2 - t0) / d1, ((t2 - t0) + (t2 - t1)) / d2
    first = tuple(k0 * a[i] + k1 * b[i] + k2 * c[i] for i in range(3))
    second = tuple(2.0 * (a[i] / d0 + b[i] / d1 + c[i] / d2) for i in range(3))
    return first, second


class GuidedMode(FlightMode):
    number = Mode.GUIDED

    def enter(self, pose: Pose) -> None:
        self.target = TargetPose(tuple(pose.position_ned_m), tuple(pose.q))
        self._rates: list[tuple[float, Vec3]] = []  # (sample time, body rate) of the last attitude samples
        self._accels: list[tuple[float, Vec3]] = []  # (sample time, acceleration) of the last position samples
        self._time_s = 0.0  # the mode's own clock, advanced by each period
        self._position_delay = SampleDelay()
        self._attitude_delay = SampleDelay()

    def set_position_target(self, target: GuidedPositionTarget) -> None:
        t = self.target
        t.follow_position = target.is_trajectory_sample
        t.j_t = ZERO3
        if target.position_ned_m is not None:
            p = target.position_ned_m
            t.x_t = (t.x_t[0], t.x_t[1], p[2]) if target.depth_only else tuple(p)
        if target.velocity_ned_ms is not None:
            t.v_t = tuple(target.velocity_ned_ms)
        elif target.position_ned_m is not None:
            t.v_t = ZERO3
        t.a_t = tuple(target.accel_ned_mss) if target.accel_ned_mss is not None else ZERO3
        if t.follow_position:
            self._accels = _append_sample(self._accels, self._sample_time(target), t.a_t)
            t.j_t = _trend(self._accels)[0]
            late = self._position_delay.excess_s(sample_time_s=target.sample_time_s, arrival_s=self._time_s)
            if late > 0.0:
                t.advance_position(late)
        else:
            self._accels.clear()
        if target.yaw_rad is not None or target.yaw_rate_rads is not None:
            t.follow_attitude, t.omega_t_dot, t.omega_t_ddot = False, ZERO3, ZERO3
            self._rates.clear()
        if target.yaw_rad is not None:
            t.q_t = from_euler(0.0, 0.0, target.yaw_rad)
        if target.yaw_rate_rads is not None:
            t.omega_t = ned_yaw_rate_in_target_frame(t.q_t, target.yaw_rate_rads)
        elif target.yaw_rad is not None:
            t.omega_t = ZERO3

    def set_attitude_target(self, target: GuidedAttitudeTarget) -> None:
        t = self.target
        t.q_t = tuple(target.q_d)
        t.omega_t = tuple(target.body_rate_ff_rads)
        t.follow_attitude = target.rates_given
        t.omega_t_dot = t.omega_t_ddot = ZERO3
        if target.rates_given:
            self._rates = _append_sample(self._rates, self._sample_time(target), t.omega_t)
            t.omega_t_dot, t.omega_t_ddot = _trend(self._rates)
            late = self._attitude_delay.excess_s(sample_time_s=target.sample_time_s, arrival_s=self._time_s)
            if late > 0.0:
                t.advance_attitude(late)
        else:
            self._rates.clear()
        if target.depth_rate_ms is not None:
            t.v_t = (t.v_t[0], t.v_t[1], target.depth_rate_ms)

    @staticmethod
    def _sample_time(target) -> float:
        return target.sample_time_s if target.sample_time_s is not None else target.time_s

    @property
    def target_moves(self) -> bool:
        """The target would run on without new targets: what the target-stream failsafe guards (failsafe.py)."""
        return self.target.moves

    def hold_last(self) -> None:
        """The target stream stopped: keep the last target pose, stop every motion of it."""
        t = self.target
        t.v_t, t.a_t, t.j_t, t.omega_t, t.omega_t_dot = ZERO3, ZERO3, ZERO3, ZERO3, ZERO3
        t.omega_t_ddot = ZERO3
        t.follow_position = t.follow_attitude = False
        self._accels.clear()
        self._rates.clear()

    def update(self, inputs: ModeInput) -> ModeCommand:
        t = self.target
        command = ModeCommand(t.setpoint())
        t.advance(inputs.dt_s)
        self._time_s += inputs.dt_s
        depth = clamp_depth(self.settings, t.x_t[2])
        if depth != t.x_t[2]:
            # a velocity target may not carry the target out of the water or below the limit
            t.x_t = (t.x_t[0], t.x_t[1], depth)
            t.v_t = (t.v_t[0], t.v_t[1], 0.0)
            t.a_t = (t.a_t[0], t.a_t[1], 0.0)
        return command
