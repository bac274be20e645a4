"""Navigation: a multiplicative (error-state) EKF on the unit quaternion, IMU-driven, aided by depth, DVL,
magnetometer heading and GPS (J. Sola, "Quaternion kinematics for the error-state Kalman filter",
arXiv:1711.02508v1, 2017; equation numbers below are that version's).

Symbols
=======
===========  ========================================================  ==========  ==========
symbol       meaning                                                   unit        frame
===========  ========================================================  ==========  ==========
p, v         position and velocity of the IMU point                    m, m/s      NED
q            attitude, body -> NED, [w x y z]; R = R(q) (DESIGN eq. 2)  -           body->NED
a_b, w_b     accelerometer and gyro biases                             SI          body
a_m, w_m     IMU readings: specific force and angular rate             SI          body
g            gravity vector [0 0 g]                                    m/s^2       NED
dx           error state [dp dv dtheta da_b dw_b], 15                  SI          NED/body
dtheta       attitude error, local: q_true = q x q{dtheta} (eq. 283)   rad         body
P            covariance of dx, 15x15                                   SI          -
F_x          error-state transition over one IMU interval (eq. 269)    -           -
Q_i          IMU noise impulses (eq. 271): V_i, Theta_i, A_i, Omega_i  SI          -
h(x), H      measurement function and its Jacobian in dx (eq. 278)     -           -
nu, S        innovation y - h(x) and its covariance H P H^T + V        -           -
NIS          nu^T S^-1 nu, gated against a chi-square quantile         -           -
r_i          IMU mounting point                                        m           body
r_s          an aid's point relative to the IMU, r_sensor - r_i        m           body
R_bd         DVL mounting, instrument -> body                          -           -
D            magnetic declination                                      rad         NED
===========  ========================================================  ==========  ==========

No Euler angle appears anywhere: attitude is the quaternion, its error a rotation vector.

Propagation (every IMU reading, interval dt; Sola sec. 5.4). The readings are instantaneous
(sitl.sensors.imu), so a_m and w_m over an interval are the means of its two end readings (the
trapezoid; one reading held over the interval would lead the motion by half a step), and R is
taken at mid-interval, R(q x q{(w_m - w_b) dt / 2}). Nominal state, eq. (260):
    a_n = R (a_m - a_b) + g,   p <- p + v dt + a_n dt^2 / 2,   v <- v + a_n dt,
    q <- q x q{(w_m - w_b) dt},   a_b, w_b constant.
Error state: dx <- F_x dx + F_i i, P <- F_x P F_x^T + F_i Q_i F_i^T (eq. 268-269), with the blocks of
F_x (eq. 270): dp/dv = I dt; dv/dtheta = -R [a_m - a_b]x dt; dv/da_b = -R dt;
dtheta/dtheta = R{(w_m - w_b) dt}^T; dtheta/dw_b = -I dt; and Q_i (eq. 271) added to the diagonal:
V_i = sigma_an^2 dt^2 I = N_a^2 dt I (N_a the accelerometer noise density), Theta_i = N_g^2 dt I,
A_i = sigma_aw^2 dt I, Omega_i = sigma_ww^2 dt I (the bias walks); and sigma_d^2 dt on p_z, the
pressure sensor's drift (a random walk of the depth reference) let into the depth.

Update (every aid; Sola sec. 6.1-6.3): K = P H^T S^-1 (eq. 274), dx^ = K nu (eq. 275), P <- (I - K H) P
(eq. 276) computed as P - K S K^T (the same for this K, and symmetric), then injection x <- x (+) dx^
(eq. 282-283):
p += dp, v += dv, q <- q x q{dtheta} (the exact exponential, so q stays unit), a_b += da_b, w_b += dw_b,
and the reset (eq. 284-287): dx <- 0, P <- G P G^T with G = diag(I, I, I - [dtheta/2]x, I, I).
An update whose NIS exceeds the chi-square quantile of ``gate_probability`` is rejected and counted.

Measurements (Jacobians in dx; the others are zero):
- depth of the pressure port: h = p_z + (R r_s)_z; H_p = e_3^T, H_theta = r_s x (R^T e_3).
- DVL velocity in its instrument frame: h = R_bd^T (R^T v + w x r_s), w = w_m - w_b;
  H_v = R_bd^T R^T, H_theta = R_bd^T [R^T v]x, H_wb = R_bd^T [r_s]x. Its noise is the DVL's own
  (per instrument axis, from the caller) plus the gyro noise through the lever arm.
- GPS antenna position: h = p + R r_s; H_p = I, H_theta = -R [r_s]x.
- magnetometer heading: with m^ = R m (the calibrated body-frame reading in NED), the measurement is
  that its horizontal direction alpha = atan2(m^_y, m^_x) equals D: nu = wrap(D - alpha), and with
  phi = R dtheta, d alpha = phi_z - (m^_z / |m^_h|^2)(m^_x phi_x + m^_y phi_y), so
  H_theta = [-m^_z m^_x / |m^_h|^2, -m^_z m^_y / |m^_h|^2, 1] R, taken at the site's field
  (inclination I: m_z m_x / |m_h|^2 = tan I cos D), and noise sigma_m / |m_h|.
  Heading rather than the full vector: the field's magnitude and dip carry no heading information,
  yet they are what the vehicle's own field (thruster currents, calibration leftovers) disturbs most;
  fused as a vector they would pull roll and pitch, which gravity and the DVL observe far better.
  The update still weighs the tilt it relies on (the dip terms of H_theta), so it stays consistent.

Aids are fused at the filter's time (its last IMU reading): the plant stamps every reading of a
physics step alike and the IMU is the fastest sensor, so an aid lags its IMU sample by less than one
IMU interval. A depth reading at the surface (port at or above the water, see sitl.sensors.pressure)
is one-sided and is not fused.

Alignment (health INITIALISING): the first ``alignment_s`` of IMU readings, with the vehicle at rest,
are averaged: the gyro mean is w_b; the specific-force mean f gives down, k = -f / |f|, and the bias
along it, a_b = (g - |f|) k; with the magnetometer mean, TRIAD gives q: body (k, k x m, ...) onto
NED (e_3, e_3 x h_n, h_n), h_n the field's horizontal direction at azimuth D. Depth comes from the
last pressure reading, the horizontal position from the last GPS fix or, without one, home (0, 0).
The vertical bias (g - |f|) k is the bias only if the vehicle was at rest: one still settling (sinking from
the surface, bobbing) hides a mean heave acceleration in it, so its sigma includes ``alignment_heave_ms2``
(else a settling start leaves a bias error the filter is sure it has not, and its gate then rejects every
depth and DVL reading that would correct it).
The horizontal accelerometer bias cannot be told from tilt at rest: P starts with that correlation,
dtheta_tilt = -(k x da_b) / g, and with the heading error that the tilt implies through the dip
(the heading H above, set to zero), so the filter is consistent from its first step. A mean
specific force further than ``alignment_accel_tolerance_ms2`` from g, or a mean rate above
``alignment_rate_limit_rads``, means the vehicle moved: the window starts again.

Health: INITIALISING until aligned; UNUSABLE when a standard deviation passes its limit or the state
is not finite; DEGRADED when an aid (depth, DVL, heading) has not been fused for its timeout, counted
from the alignment at the earliest (the filter dead-reckons, its covariance growing); else HEALTHY.
GPS is never "missing": it is only expected at the surface. The variance ratios of ArduPilot's
EKF_STATUS_REPORT are sqrt(NIS / gate) of each aid's last update (1: on the gate): velocity from the
DVL, horizontal position from GPS, vertical position from depth, compass from heading.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from uuv_autopilot.gnc.attitude import IDENTITY, from_rotation_matrix, normalize, quat_conj, quat_mul, rotation_matrix
from uuv_autopilot.gnc.vec import Quat, Vec3

N_STATES = 15
_P, _V, _TH, _AB, _WB = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)


class EkfHealth(Enum):
    INITIALISING = "initialising"
    HEALTHY = "healthy"
    DEGRADED = "degraded"
    UNUSABLE = "unusable"


class Aid(Enum):
    DEPTH = "depth"
    DVL = "dvl"
    HEADING = "heading"
    GPS = "gps"


class Fusion(Enum):
    """What an update did with its measurement."""

    FUSED = "fused"
    REJECTED = "rejected"  # failed the innovation gate
    SKIPPED = "skipped"  # not aligned yet, or a reading that is no measurement (depth at the surface, weak field)


@dataclass(frozen=True)
class EstimatorConfig:
    """Sensor geometry and noise (SI), alignment and health settings; see the module docstring."""

    gravity_ms2: float = 9.81
    imu_position_m: Vec3 = (0.0, 0.0, 0.0)
    gyro_noise_density_rads_rthz: float = 7.0e-5
    gyro_bias_walk_rads_rts: float = 2.0e-6
    accel_noise_density_ms2_rthz: float = 1.0e-3
    accel_bias_walk_ms2_rts: float = 1.0e-4
    imu_rate_hz: float = 400.0
    pressure_position_m: Vec3 = (0.0, 0.0, 0.0)
    depth_sigma_m: float = 0.005
    depth_drift_m_rts: float = 0.0
    dvl_position_m: Vec3 = (0.0, 0.0, 0.0)
    dvl_rotation: Quat = IDENTITY
    gps_position_m: Vec3 = (0.0, 0.0, 0.0)
    gps_horizontal_sigma_m: float = 2.0
    gps_vertical_sigma_m: float = 3.5
    mag_sigma_ut: float = 0.3
    declination_rad: float = 0.0
    inclination_rad: float = 0.0
    horizontal_field_ut: float = 25.0
    alignment_s: float = 2.0
    alignment_accel_tolerance_ms2: float = 0.3
    alignment_rate_limit_rads: float = 0.05
    alignment_heave_ms2: float = 0.05
    initial_position_sigma_m: float = 1.0
    initial_velocity_sigma_ms: float = 0.02
    initial_accel_bias_sigma_ms2: float = 0.02
    initial_heading_sigma_rad: float = 0.02
    surface_margin_m: float = 0.02
    min_horizontal_field_ut: float = 2.0
    gate_probability: float = 0.9995
    depth_timeout_s: float = 1.0
    dvl_timeout_s: float = 2.0
    heading_timeout_s: float = 2.0
    max_horizontal_sigma_m: float = 50.0
    max_vertical_sigma_m: float = 2.0
    max_velocity_sigma_ms: float = 1.0
    max_tilt_sigma_rad: float = 0.1
    max_heading_sigma_rad: float = 0.5

    def __post_init__(self) -> None:
        for f in ("gravity_ms2", "imu_rate_hz", "depth_sigma_m", "gps_horizontal_sigma_m", "gps_vertical_sigma_m",
                  "mag_sigma_ut", "horizontal_field_ut", "alignment_s", "initial_position_sigma_m",
                  "initial_velocity_sigma_ms", "initial_heading_sigma_rad", "min_horizontal_field_ut",
                  "depth_timeout_s", "dvl_timeout_s", "heading_timeout_s", "max_horizontal_sigma_m",
                  "max_vertical_sigma_m", "max_velocity_sigma_ms", "max_tilt_sigma_rad", "max_heading_sigma_rad"):
            x = getattr(self, f)
            if not (math.isfinite(x) and x > 0.0):
                raise ValueError(f"estimator setting {f} must be a finite number > 0, got {x!r}")
        for f in ("gyro_noise_density_rads_rthz", "gyro_bias_walk_rads_rts", "accel_noise_density_ms2_rthz",
                  "accel_bias_walk_ms2_rts", "depth_drift_m_rts", "initial_accel_bias_sigma_ms2", "surface_margin_m",
                  "alignment_heave_ms2"):
            x = getattr(self, f)
            if not (math.isfinite(x) and x >= 0.0):
                raise ValueError(f"estimator setting {f} must be a finite number >= 0, got {x!r}")
        if not 0.5 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0.5, 1), e.g. 0.9995, got {self.gate_probability!r}")
        n = math.sqrt(sum(c * c for c in self.dvl_rotation))
        if abs(n - 1.0) > 1e-9:
            raise ValueError(f"dvl_rotation must be a unit quaternion [w x y z], got {self.dvl_rotation!r}")


@dataclass(frozen=True, slots=True)
class NavigationState:
    """The nominal state (IMU point) and the standard deviations of its error state."""

    time_s: float
    position_ned_m: Vec3
    velocity_ned_ms: Vec3
    q: Quat
    accel_bias_ms2: Vec3
    gyro_bias_rads: Vec3
    sigma: tuple[float, ...]  # sqrt(diag P), in the order of dx


@dataclass(frozen=True, slots=True)
class NavigationSolution:
    """The body origin's pose and velocity, as the controller uses them (the sim link's SimState fields)."""

    time_s: float
    position_ned_m: Vec3
    q: Quat
    velocity_body_ms: Vec3
    rates_body_rads: Vec3


@dataclass(frozen=True, slots=True)
class AidStats:
    aid: Aid
    fused: int
    rejected: int
    last_fused_s: float  # -inf: never
    test_ratio: float  # NIS / gate of the last update (fused or not); NaN: none yet


@dataclass(frozen=True, slots=True)
class EkfStatus:
    time_s: float
    health: EkfHealth
    missing: frozenset  # of Aid: aids not fused within their timeout (DEGRADED)
    velocity_variance: float  # sqrt(test ratio) of the last DVL update (EKF_STATUS_REPORT)
    pos_horiz_variance: float  # ... of the last GPS update
    pos_vert_variance: float  # ... of the last depth update
    compass_variance: float  # ... of the last heading update
    horizontal_sigma_m: float
    vertical_sigma_m: float
    velocity_sigma_ms: float  # largest axis
    tilt_sigma_rad: float
    heading_sigma_rad: float
    aids: tuple[AidStats, ...]  # in the order of Aid

    @property
    def aligned(self) -> bool:
        return self.health is not EkfHealth.INITIALISING

    def of(self, aid: Aid) -> AidStats:
        return self.aids[list(Aid).index(aid)]


def _skew(a: Sequence[float]) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _exp(dtheta: Sequence[float]) -> Quat:
    """q{dtheta} = Exp(dtheta), the unit quaternion of the rotation vector dtheta (Sola eq. 101)."""
    x, y, z = dtheta
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return normalize((1.0, 0.5 * x, 0.5 * y, 0.5 * z))
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), s * x, s * y, s * z)


def _chi2_quantile(probability: float, dof: int) -> float:
    # chi2.ppf(p, k) = 2 P^-1(k/2, p); scipy.special is loaded already, scipy.stats would cost a second at start
    from scipy.special import gammaincinv  # setup only

    return float(2.0 * gammaincinv(0.5 * dof, probability))


def depth_model(*, p: Sequence[float], q: Sequence[float], r_s: Sequence[float]) -> tuple[float, np.ndarray]:
    """h = p_z + (R r_s)_z and H (1x15): H_p = e_3^T, H_theta = r_s x (R^T e_3)."""
    r = rotation_matrix(q)
    k = (r[2][0], r[2][1], r[2][2])  # R^T e_3
    rx, ry, rz = r_s
    H = np.zeros((1, N_STATES))
    H[0, 2] = 1.0
    H[0, 6:9] = (ry * k[2] - rz * k[1], rz * k[0] - rx * k[2], rx * k[1] - ry * k[0])
    return p[2] + k[0] * rx + k[1] * ry + k[2] * rz, H


def dvl_model(*, v: Sequence[float], q: Sequence[float], w: Sequence[float], r_s: Sequence[float],
              r_bd_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """h = R_bd^T (R^T v + w x r_s) and H (3x15): H_v = R_bd^T R^T, H_theta = R_bd^T [R^T v]x,
    H_wb = R_bd^T [r_s]x (w = w_m - w_b, so dw = -dw_b)."""
    rt = np.array(rotation_matrix(q)).T
    vb = rt @ np.asarray(v, dtype=float)
    wxr = (w[1] * r_s[2] - w[2] * r_s[1], w[2] * r_s[0] - w[0] * r_s[2], w[0] * r_s[1] - w[1] * r_s[0])
    H = np.zeros((3, N_STATES))
    H[:, 3:6] = r_bd_t @ rt
    H[:, 6:9] = r_bd_t @ _skew(vb)
    H[:, 12:15] = r_bd_t @ _skew(r_s)
    return r_bd_t @ (vb + np.array(wxr)), H


def gps_model(*, p: Sequence[float], q: Sequence[float], r_s: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """h = p + R r_s and H (3x15): H_p = I, H_theta = -R [r_s]x."""
    rot = np.array(rotation_matrix(q))
    H = np.zeros((3, N_STATES))
    H[:, 0:3] = np.eye(3)
    H[:, 6:9] = -rot @ _skew(r_s)
    return np.asarray(p, dtype=float) + rot @ np.asarray(r_s, dtype=float), H


def heading_model(*, q: Sequence[float], field_ut: Sequence[float], declination_rad: float,
                  inclination_rad: float) -> tuple[float, np.ndarray, float]:
    """alpha = atan2(m^_y, m^_x) of m^ = R m, its H (1x15) at the expected field, and |m^_h|^2.

    H_theta = [-tan I cos D, -tan I sin D, 1] R: the module docstring's H with the site's field in
    place of m^ (the Jacobian at the prediction; built from the noisy reading it would correlate
    with the reading's own noise, and that bias accumulates over thousands of updates).
    """
    rot = np.array(rotation_matrix(q))
    mn = rot @ np.asarray(field_ut, dtype=float)
    t = math.tan(inclination_rad)
    H = np.zeros((1, N_STATES))
    H[0, 6:9] = np.array([-t * math.cos(declination_rad), -t * math.sin(declination_rad), 1.0]) @ rot
    return math.atan2(mn[1], mn[0]), H, float(mn[0] * mn[0] + mn[1] * mn[1])


class NavigationFilter:
    """The error-state EKF of the module docstring: ``propagate`` per IMU reading, ``update_*`` per aid."""

    _last_imu: tuple[tuple[float, ...], tuple[float, ...]]  # (specific force, rate), set by the alignment

    def __init__(self, config: EstimatorConfig = EstimatorConfig()) -> None:
        self.config = c = config
        ri = np.array(c.imu_position_m)
        self._r_depth = tuple(float(x) for x in np.array(c.pressure_position_m) - ri)
        self._r_dvl = tuple(float(x) for x in np.array(c.dvl_position_m) - ri)
        self._r_gps = tuple(float(x) for x in np.array(c.gps_position_m) - ri)
        self._r_bd_t = np.array(rotation_matrix(c.dvl_rotation)).T  # body -> instrument
        self._gate = {1: _chi2_quantile(c.gate_probability, 1), 3: _chi2_quantile(c.gate_probability, 3)}
        self._q_rate = np.zeros(N_STATES)
        self._q_rate[_V] = c.accel_noise_density_ms2_rthz ** 2
        self._q_rate[_TH] = c.gyro_noise_density_rads_rthz ** 2
        self._q_rate[_AB] = c.accel_bias_walk_ms2_rts ** 2
        self._q_rate[_WB] = c.gyro_bias_walk_rads_rts ** 2
        # the pressure sensor's drift, a random walk of the depth reference, let into the depth itself
        self._q_rate[2] = c.depth_drift_m_rts ** 2
        # the gyro's noise reaches the DVL's prediction through w x r_s: R_bd^T [r_s]x var [r_s]x^T R_bd
        gyro_var = c.gyro_noise_density_rads_rthz ** 2 * c.imu_rate_hz
        lever = self._r_bd_t @ _skew(self._r_dvl)
        self._dvl_lever_var = gyro_var * (lever @ lever.T)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget everything: the next IMU readings align the filter again."""
        self.aligned = False
        self._aligned_s = -math.inf
        self._t = -math.inf
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.q: Quat = IDENTITY
        self.a_b = [0.0, 0.0, 0.0]
        self.w_b = [0.0, 0.0, 0.0]
        self._w = (0.0, 0.0, 0.0)  # the last bias-corrected rate
        self._P = np.zeros((N_STATES, N_STATES))
        self._P_diag = self._P.reshape(-1)[:: N_STATES + 1]  # a view: P stays this array, written with out=
        self._tmp = np.zeros((N_STATES, N_STATES))
        self._F = np.eye(N_STATES)
        self._align_start()
        self._stats = {aid: [0, 0, -math.inf, math.nan] for aid in Aid}
        self._depth0: float | None = None  # the last depth and GPS fix seen while aligning
        self._gps0: tuple[float, ...] | None = None
        self.imu_skipped = 0

    def _align_start(self) -> None:
        self._acc_sum = [0.0, 0.0, 0.0]
        self._gyr_sum = [0.0, 0.0, 0.0]
        self._mag_sum = [0.0, 0.0, 0.0]
        self._n_imu = 0
        self._n_mag = 0
        self._t0: float | None = None

    @property
    def time_s(self) -> float:
        return self._t

    def covariance(self) -> np.ndarray:
        """A copy of P (15x15, in the order of dx)."""
        return self._P.copy()

    def state(self) -> NavigationState:
        return NavigationState(self._t, tuple(self.p), tuple(self.v), self.q, tuple(self.a_b), tuple(self.w_b),
                               tuple(float(math.sqrt(max(x, 0.0))) for x in self._P_diag))

    def solution(self) -> NavigationSolution:
        """The body origin: p - R r_i, and R^T v - w x r_i in the body frame."""
        rot = rotation_matrix(self.q)
        rx, ry, rz = self.config.imu_position_m
        w0, w1, w2 = self._w
        pos = tuple(self.p[i] - (rot[i][0] * rx + rot[i][1] * ry + rot[i][2] * rz) for i in range(3))
        vb = [rot[0][i] * self.v[0] + rot[1][i] * self.v[1] + rot[2][i] * self.v[2] for i in range(3)]
        vel = (vb[0] - (w1 * rz - w2 * ry), vb[1] - (w2 * rx - w0 * rz), vb[2] - (w0 * ry - w1 * rx))
        return NavigationSolution(self._t, pos, self.q, vel, self._w)

    # ------------------------------------------------------------------ propagation

    def propagate(self, *, time_s: float, accel_ms2: Sequence[float], gyro_rads: Sequence[float]) -> None:
        """One IMU reading (specific force and rate at the IMU, body frame) at time_s."""
        if not self.aligned:
            self._align(time_s, accel_ms2, gyro_rads)
            return
        dt = time_s - self._t
        if not dt > 0.0:
            self.imu_skipped += 1  # repeated or out-of-order reading
            return
        self._t = time_s
        # readings are instantaneous: the interval takes the mean of its two end readings (trapezoid)
        a0, w0 = self._last_imu
        self._last_imu = (tuple(accel_ms2), tuple(gyro_rads))
        ax = 0.5 * (a0[0] + accel_ms2[0]) - self.a_b[0]
        ay = 0.5 * (a0[1] + accel_ms2[1]) - self.a_b[1]
        az = 0.5 * (a0[2] + accel_ms2[2]) - self.a_b[2]
        wx = 0.5 * (w0[0] + gyro_rads[0]) - self.w_b[0]
        wy = 0.5 * (w0[1] + gyro_rads[1]) - self.w_b[1]
        wz = 0.5 * (w0[2] + gyro_rads[2]) - self.w_b[2]
        self._w = (gyro_rads[0] - self.w_b[0], gyro_rads[1] - self.w_b[1], gyro_rads[2] - self.w_b[2])
        # R at mid-interval: the body turns while it accelerates (R(q_k) held would lag by half a step)
        r = rotation_matrix(quat_mul(self.q, _exp((0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt))))
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
        an0 = r00 * ax + r01 * ay + r02 * az  # a_n = R (a_m - a_b) + g, eq. (260)
        an1 = r10 * ax + r11 * ay + r12 * az
        an2 = r20 * ax + r21 * ay + r22 * az + self.config.gravity_ms2
        p, v, h = self.p, self.v, 0.5 * dt * dt
        p[0] += v[0] * dt + an0 * h
        p[1] += v[1] * dt + an1 * h
        p[2] += v[2] * dt + an2 * h
        v[0] += an0 * dt
        v[1] += an1 * dt
        v[2] += an2 * dt
        dq = _exp((wx * dt, wy * dt, wz * dt))
        self.q = normalize(quat_mul(self.q, dq))  # q <- q x q{(w_m - w_b) dt}, eq. (260)
        F = self._F  # eq. (270); its constant entries are I
        F[0, 3] = F[1, 4] = F[2, 5] = dt
        # -R [a]x dt
        F[3, 6] = -(r01 * az - r02 * ay) * dt
        F[3, 7] = -(r02 * ax - r00 * az) * dt
        F[3, 8] = -(r00 * ay - r01 * ax) * dt
        F[4, 6] = -(r11 * az - r12 * ay) * dt
        F[4, 7] = -(r12 * ax - r10 * az) * dt
        F[4, 8] = -(r10 * ay - r11 * ax) * dt
        F[5, 6] = -(r21 * az - r22 * ay) * dt
        F[5, 7] = -(r22 * ax - r20 * az) * dt
        F[5, 8] = -(r20 * ay - r21 * ax) * dt
        F[3:6, 9:12] = r
        F[3:6, 9:12] *= -dt
        F[6:9, 6:9] = rotation_matrix(quat_conj(dq))  # R{w dt}^T
        F[6, 12] = F[7, 13] = F[8, 14] = -dt
        np.matmul(F, self._P, out=self._tmp)
        np.matmul(self._tmp, F.T, out=self._P)  # eq. (269)
        self._P_diag += self._q_rate * dt  # F_i Q_i F_i^T, eq. (271)

    def _align(self, time_s: float, accel: Sequence[float], gyro: Sequence[float]) -> None:
        c = self.config
        if self._t0 is None:
            self._t0 = time_s
        for i in range(3):
            self._acc_sum[i] += accel[i]
            self._gyr_sum[i] += gyro[i]
        self._n_imu += 1
        self._t = time_s
        if time_s - self._t0 < c.alignment_s or self._n_mag == 0:
            return
        n = self._n_imu
        f = np.array(self._acc_sum) / n
        w = np.array(self._gyr_sum) / n
        norm_f = float(np.linalg.norm(f))
        moved = (abs(norm_f - c.gravity_ms2) > c.alignment_accel_tolerance_ms2
                 or np.linalg.norm(w) > c.alignment_rate_limit_rads)
        if moved:
            self._align_start()  # the vehicle moved: collect again
            return
        k = -f / norm_f  # NED down in the body frame
        m = np.array(self._mag_sum) / self._n_mag
        east_b = np.cross(k, m)
        if np.linalg.norm(east_b) < 1e-6:
            self._align_start()
            return
        east_b /= np.linalg.norm(east_b)
        north_b = np.cross(east_b, k)  # the field's horizontal direction, body frame
        dec = c.declination_rad
        h_n = np.array([math.cos(dec), math.sin(dec), 0.0])
        e3 = np.array([0.0, 0.0, 1.0])
        ned = np.column_stack([h_n, np.cross(e3, h_n), e3])
        body = np.column_stack([north_b, east_b, k])
        rot = ned @ body.T  # TRIAD: body -> NED
        self.q = from_rotation_matrix(rot.tolist())
        rot = np.array(rotation_matrix(self.q))
        self.w_b = [float(x) for x in w]
        self.a_b = [float(x) for x in (c.gravity_ms2 - norm_f) * k]
        self.v = [0.0, 0.0, 0.0]
        depth_known = self._depth0 is not None and self._depth0 >= c.surface_margin_m
        if depth_known:
            self.p[2] = self._depth0 - float(rot[2] @ np.array(self._r_depth))
        if self._gps0 is not None:
            offset = rot @ np.array(self._r_gps)
            self.p[0], self.p[1] = self._gps0[0] - offset[0], self._gps0[1] - offset[1]
        self._P[:] = self._initial_covariance(rot, depth_known, self._gps0 is not None, n)
        self._w = (0.0, 0.0, 0.0)
        self._last_imu = (tuple(accel), tuple(gyro))
        self._aligned_s = time_s
        self.aligned = True

    def _initial_covariance(self, rot: np.ndarray, depth_known: bool, gps_known: bool, n_imu: int) -> np.ndarray:
        c = self.config
        g = c.gravity_ms2
        P = np.zeros((N_STATES, N_STATES))
        sh = c.gps_horizontal_sigma_m if gps_known else c.initial_position_sigma_m
        sz = c.depth_sigma_m if depth_known else 10.0
        P[0, 0] = P[1, 1] = sh * sh
        P[2, 2] = sz * sz
        P[3:6, 3:6] = np.eye(3) * c.initial_velocity_sigma_ms ** 2
        # accelerometer bias: horizontal unknown (its turn-on sigma), vertical seen against g (noise only)
        t_align = n_imu / c.imu_rate_hz
        s_ab = c.initial_accel_bias_sigma_ms2
        # |f| = g - a_k + |a_h|^2 / 2g: the noise of the mean, and the horizontal bias's second order
        s_noise = math.hypot(c.accel_noise_density_ms2_rthz / math.sqrt(t_align), s_ab * s_ab / g)
        # and the mean heave acceleration the window may hide (a vehicle still settling), taken for bias
        s_vert = math.hypot(s_noise, c.alignment_heave_ms2)
        sigma_ab_ned = np.diag([s_ab * s_ab, s_ab * s_ab, s_vert * s_vert])
        sigma_ab = rot.T @ sigma_ab_ned @ rot
        # phi = R dtheta: tilt (w_y/g, -w_x/g) from w = R da_b; heading from the tilt through the dip
        t = math.tan(c.inclination_rad)  # the heading H's dip terms, tan I (cos D, sin D)
        cx, cy = t * math.cos(c.declination_rad), t * math.sin(c.declination_rad)
        J = np.array([[0.0, 1.0 / g, 0.0], [-1.0 / g, 0.0, 0.0], [-cy / g, cx / g, 0.0]])
        A = rot.T @ J @ rot
        s_eps2 = c.initial_heading_sigma_rad ** 2 + (c.mag_sigma_ut / c.horizontal_field_ut) ** 2 / max(self._n_mag, 1)
        k = rot.T @ np.array([0.0, 0.0, 1.0])
        # and the tilt the averaged accelerometer noise leaves, about the horizontal axes
        s_tilt = s_noise / g
        horizontal = np.eye(3) - np.outer(k, k)
        P[_TH, _TH] = A @ sigma_ab @ A.T + s_eps2 * np.outer(k, k) + s_tilt * s_tilt * horizontal
        P[_TH, _AB] = A @ sigma_ab
        P[_AB, _TH] = P[_TH, _AB].T
        P[_AB, _AB] = sigma_ab
        s_wb = c.gyro_noise_density_rads_rthz / math.sqrt(t_align)
        P[_WB, _WB] = np.eye(3) * s_wb * s_wb
        return P

    # ------------------------------------------------------------------ updates

    def update_depth(self, *, time_s: float, depth_m: float) -> Fusion:
        """The pressure port's depth (p - p_atm) / (rho g), in m."""
        c = self.config
        if not self.aligned:
            self._depth0 = float(depth_m)
            return Fusion.SKIPPED
        if depth_m < c.surface_margin_m:
            return Fusion.SKIPPED
        h, H = depth_model(p=self.p, q=self.q, r_s=self._r_depth)
        return self._fuse(Aid.DEPTH, np.array([depth_m - h]), H, np.array([[c.depth_sigma_m ** 2]]))

    def update_dvl(self, *, time_s: float, velocity_ms: Sequence[float], sigma_ms: Sequence[float]) -> Fusion:
        """Bottom-track velocity in the DVL's instrument frame, with its standard deviation per axis."""
        if not self.aligned:
            return Fusion.SKIPPED
        h, H = dvl_model(v=self.v, q=self.q, w=self._w, r_s=self._r_dvl, r_bd_t=self._r_bd_t)
        V = np.diag(np.square(np.asarray(sigma_ms, dtype=float))) + self._dvl_lever_var
        return self._fuse(Aid.DVL, np.asarray(velocity_ms, dtype=float) - h, H, V)

    def update_gps(self, *, time_s: float, position_ned_m: Sequence[float]) -> Fusion:
        """The antenna's position in the local NED frame (from the fix's latitude, longitude and altitude)."""
        c = self.config
        if not self.aligned:
            self._gps0 = tuple(float(x) for x in position_ned_m)
            return Fusion.SKIPPED
        h, H = gps_model(p=self.p, q=self.q, r_s=self._r_gps)
        V = np.diag([c.gps_horizontal_sigma_m ** 2, c.gps_horizontal_sigma_m ** 2, c.gps_vertical_sigma_m ** 2])
        return self._fuse(Aid.GPS, np.asarray(position_ned_m, dtype=float) - h, H, V)

    def update_heading(self, *, time_s: float, field_ut: Sequence[float]) -> Fusion:
        """A calibrated magnetometer reading (body frame, hard iron removed), fused as heading."""
        c = self.config
        if not self.aligned:
            for i in range(3):
                self._mag_sum[i] += field_ut[i]
            self._n_mag += 1
            return Fusion.SKIPPED
        alpha, H, h2 = heading_model(q=self.q, field_ut=field_ut, declination_rad=c.declination_rad,
                                     inclination_rad=c.inclination_rad)
        if h2 < c.min_horizontal_field_ut ** 2:
            return Fusion.SKIPPED
        nu = math.remainder(c.declination_rad - alpha, 2.0 * math.pi)
        sigma = c.mag_sigma_ut / c.horizontal_field_ut
        return self._fuse(Aid.HEADING, np.array([nu]), H, np.array([[sigma * sigma]]))

    def _fuse(self, aid: Aid, nu: np.ndarray, H: np.ndarray, V: np.ndarray) -> Fusion:
        P = self._P
        PHt = P @ H.T
        S = H @ PHt + V
        S_inv = np.linalg.inv(S)
        nis = float(nu @ S_inv @ nu)
        stats = self._stats[aid]
        stats[3] = nis / self._gate[len(nu)]
        if not stats[3] <= 1.0:
            stats[1] += 1
            return Fusion.REJECTED
        K = PHt @ S_inv  # eq. (274)
        dx = K @ nu  # eq. (275)
        # eq. (276), P <- (I - K H) P, in its symmetric form P - K S K^T (the same for this K)
        P -= K @ PHt.T
        self._inject(dx)
        stats[0] += 1
        stats[2] = self._t
        return Fusion.FUSED

    def _inject(self, dx: np.ndarray) -> None:
        """x <- x (+) dx (eq. 282-283), then the reset dx <- 0, P <- G P G^T (eq. 284-287)."""
        d = dx.tolist()
        for i in range(3):
            self.p[i] += d[i]
            self.v[i] += d[3 + i]
            self.a_b[i] += d[9 + i]
            self.w_b[i] += d[12 + i]
        th = d[6:9]
        self.q = normalize(quat_mul(self.q, _exp(th)))
        # G is I but for its attitude block I - [dtheta/2]x: only those rows and columns change
        g = np.eye(3) - 0.5 * _skew(th)
        P = self._P
        P[_TH, :] = g @ P[_TH, :]
        P[:, _TH] = P[:, _TH] @ g.T
        P += P.T
        P *= 0.5

    # ------------------------------------------------------------------ health

    def status(self) -> EkfStatus:
        """Health, the aids missing, the variance ratios and the standard deviations, at the filter's time."""
        c, t = self.config, self._t
        aids = tuple(AidStats(aid, *self._stats[aid]) for aid in Aid)
        ratio = {aid: math.sqrt(s[3]) if s[3] == s[3] else 0.0 for aid, s in self._stats.items()}
        P = self._P
        sig = np.sqrt(np.maximum(self._P_diag, 0.0))
        horizontal = float(math.sqrt(max(P[0, 0] + P[1, 1], 0.0)))
        vertical = float(sig[2])
        velocity = float(sig[3:6].max())
        rot = np.array(rotation_matrix(self.q))
        att = rot @ P[_TH, _TH] @ rot.T  # of phi = R dtheta: NED axes
        tilt = float(math.sqrt(max(att[0, 0] + att[1, 1], 0.0)))
        heading = float(math.sqrt(max(att[2, 2], 0.0)))
        missing: frozenset[Aid] = frozenset()
        if not self.aligned:
            health = EkfHealth.INITIALISING
        else:
            timeouts = {Aid.DEPTH: c.depth_timeout_s, Aid.DVL: c.dvl_timeout_s, Aid.HEADING: c.heading_timeout_s}
            # an aid's timeout runs from its last fusion, or from the alignment that used it
            missing = frozenset(aid for aid, limit in timeouts.items()
                                if t - max(self._stats[aid][2], self._aligned_s) > limit)
            finite = all(math.isfinite(x) for x in self.p + self.v + list(self.q)) and bool(np.isfinite(P).all())
            if (not finite or horizontal > c.max_horizontal_sigma_m or vertical > c.max_vertical_sigma_m
                    or velocity > c.max_velocity_sigma_ms or tilt > c.max_tilt_sigma_rad
                    or heading > c.max_heading_sigma_rad):
                health = EkfHealth.UNUSABLE
            elif missing:
                health = EkfHealth.DEGRADED
            else:
                health = EkfHealth.HEALTHY
        return EkfStatus(t, health, missing, ratio[Aid.DVL], ratio[Aid.GPS], ratio[Aid.DEPTH], ratio[Aid.HEADING],
                         horizontal, vertical, velocity, tilt, heading, aids)
