"""The state the controller flies on: the estimate from the sensor readings, or the plant's ground truth.

``--state estimate`` flies on the error-state EKF (``uuv_autopilot.gnc.estimator``,
fed by ``uuv_autopilot.navigation.Navigator``); ``--state truth`` on the sim link's
ODOMETRY, as before the plant had sensors. Either way the filter runs whenever
readings arrive (with ``truth`` in the shadow), so its health and its error
against the truth are reported and logged beside the truth.

The loop's ``navigation`` task calls :meth:`StateEstimation.update` once per
control tick, after the sim-link input has queued the tick's readings
(:meth:`StateEstimation.add`): the queue is fed to the filter in arrival order
(the plant's order: IMU first at each time), a reading not newer than the
last of its sensor is dropped (the plant re-sends its t = 0 readings with
ODOMETRY(0) until the autopilot answers), and :meth:`StateEstimation.estimate` is what the controller flies on with
``--state estimate``:

- the filter's solution at its time (its last IMU reading; in lockstep t_k,
  the tick's own time, since the IMU rate is a whole multiple of the control
  rate), or
- None while the filter is not usable (aligning, UNUSABLE, or no IMU yet; its
  health is taken every STATUS_PERIOD_S of filter time): no
  pose, so no control, and once the last usable estimate is older than
  UUV_SIM_TIMEOUT the stale-state failsafe zeroes the thrust and disarms, as
  for a silent plant.

With ``--state truth`` the loop flies on the tick's ODOMETRY instead.

Pure: no clock, no I/O (the loop owns both).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from protocols.ardusub import Severity
from protocols.sensor_samples import SensorSample
from uuv_autopilot.gnc.attitude import error_angle, quat_conj, quat_mul
from uuv_autopilot.gnc.estimator import EkfHealth, EkfStatus, NavigationSolution
from uuv_autopilot.navigation import Navigator

#: the filter's health is taken at most this often (filter time): its timeouts are seconds, and status()
#: costs about a third of the four IMU propagations of a 100 Hz tick
STATUS_PERIOD_S = 0.1


class StateSource(enum.Enum):
    """What the controller flies on (``uuv-autopilot --state``)."""

    ESTIMATE = "estimate"
    TRUTH = "truth"


@dataclass(frozen=True, slots=True)
class EstimateError:
    """The estimate against the ground truth of the same tick."""

    position_m: float  # |x^ - x|, body origin
    attitude_rad: float  # angle of conj(q^) q


class StateEstimation:
    """The navigator, its sample queue and the choice of state (module docstring)."""

    def __init__(self, vehicle, source: StateSource) -> None:
        self.source = source
        self.navigator = Navigator(vehicle)
        self._queue: list[SensorSample] = []
        self._last_time: dict[type, float] = {}
        self.samples = 0  # fed to the filter since the last reset
        self.dropped = 0  # readings not newer than their sensor's last
        self.status: EkfStatus | None = None  # after the last update; None before the first reading
        self._announced: tuple[EkfHealth, frozenset] | None = None

    def add(self, sample: SensorSample) -> None:
        self._queue.append(sample)

    def discard_pending(self) -> None:
        """Forget the queued readings (those of a plant that has since restarted)."""
        self._queue.clear()

    def reset(self) -> None:
        """A new plant: the filter aligns again from its next readings (the queue stays: they are the new plant's)."""
        self.navigator.reset()
        self._last_time.clear()
        self.samples = 0
        self.status = None
        self._announced = None

    def update(self) -> None:
        """Feed the queued readings to the filter, in order, dropping repeats (module docstring)."""
        if self._queue:
            nav, last = self.navigator, self._last_time
            for sample in self._queue:
                kind = type(sample)
                if sample.time_s <= last.get(kind, -math.inf):
                    self.dropped += 1
                    continue
                last[kind] = sample.time_s
                nav.feed(sample)
                self.samples += 1
            self._queue.clear()
            s = self.status
            if self.samples and (s is None or not s.aligned or nav.filter.time_s - s.time_s >= STATUS_PERIOD_S):
                self.status = nav.status()

    def estimate(self) -> NavigationSolution | None:
        """The solution to fly on: None while the filter is not usable."""
        return self.navigator.solution() if self.usable else None

    @property
    def usable(self) -> bool:
        """The filter is aligned and its health is not UNUSABLE."""
        return self.status is not None and self.status.health in (EkfHealth.HEALTHY, EkfHealth.DEGRADED)

    @property
    def time_s(self) -> float:
        """The filter's time (its last IMU reading); -inf before the first."""
        return self.navigator.filter.time_s

    def solution(self) -> NavigationSolution | None:
        return self.navigator.solution() if self.status is not None and self.status.aligned else None

    def prearm_problem(self) -> str | None:
        """Why the estimate is not one to arm on ('PreArm: ...'); None if it is, or when flying on the truth."""
        if self.source is StateSource.TRUTH:
            return None
        if self.status is None:
            return "PreArm: EKF has no IMU data (plant --no-sensors?)"
        if self.status.health is EkfHealth.INITIALISING:
            return "PreArm: EKF not ready (aligning, hold still)"
        if self.status.health is EkfHealth.UNUSABLE:
            return "PreArm: EKF unusable"
        return None

    def health_text(self) -> tuple[Severity, str] | None:
        """A STATUSTEXT when the health (or the aids missing) changed since the last one; None otherwise.

        Flying on the truth the filter runs in the shadow: its news is INFO and says so."""
        s = self.status
        if s is None or s.health is EkfHealth.INITIALISING:
            return None
        now = (s.health, s.missing)
        if now == self._announced:
            return None
        first = self._announced is None
        self._announced = now
        if s.health is EkfHealth.HEALTHY:
            severity, text = Severity.INFO, "EKF aligned, healthy" if first else "EKF healthy"
        elif s.health is EkfHealth.DEGRADED:
            severity, text = Severity.WARNING, f"EKF degraded: no {', '.join(sorted(a.value for a in s.missing))}"
        else:
            severity, text = Severity.CRITICAL, "EKF unusable"
        if self.source is StateSource.TRUTH:  # not what the vehicle flies on: news, not an alarm
            return Severity.INFO, f"{text} (shadow)"
        return severity, text

    def error(self, position_ned_m: Sequence[float], q: Sequence[float]) -> EstimateError | None:
        """The estimate against the true pose of the same time; None before the filter is aligned."""
        sol = self.solution()
        if sol is None:
            return None
        p, x = sol.position_ned_m, position_ned_m
        position = math.sqrt((p[0] - x[0]) ** 2 + (p[1] - x[1]) ** 2 + (p[2] - x[2]) ** 2)
        return EstimateError(position, error_angle(quat_mul(quat_conj(sol.q), tuple(q))))
