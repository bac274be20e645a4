"""The ``[sensors]`` table of a vehicle file: which sensors the vehicle carries, where, and how good they are.

The plant's sensor models (``sitl.sensors``) read these settings to simulate the
readings, and the autopilot reads the same numbers to weigh them in its
estimator. The table is optional: without it a vehicle gets the defaults
below (the BlueROV2 fit: a consumer MEMS IMU, a Bar30, a Water Linked A50, a
u-blox-class GPS, at a stated site). Inside it every sub-table and every key
is optional and takes the default shown; an unknown key (with a "did you mean"
hint), a wrong type, NaN, a negative noise or rate, or a mounting matrix that
is not a rotation raises ``ConfigError`` naming the file and the field, like the
rest of the vehicle file (``uuv_autopilot.vehicles.loader``).

Symbols
=======
=========  ====================================================  ==========  =========
symbol     meaning                                               unit        frame
=========  ====================================================  ==========  =========
r_s        mounting point of a sensor (IMU, pressure port,       m           body FRD
           DVL transducer, GPS antenna)
R_bd       DVL mounting: instrument frame -> body, v_b = R_bd v_d  -         body
alpha      DVL beam angle from the instrument's z axis           rad         instrument
sigma_b    DVL noise on each beam's radial velocity,             m/s         beam
           sigma_b = k |v| + c
D, I, F    magnetic declination, inclination (positive down),    rad, rad,   NED
           total intensity of the site's field                   uT
=========  ====================================================  ==========  =========

Format (every key optional, defaults as in the dataclasses below)::

    [sensors.site]            # where the vehicle operates
    latitude_deg, longitude_deg, altitude_m      # water surface; the local NED origin
    declination_deg, inclination_deg, field_intensity_ut   # the earth field there (e.g. NOAA's WMM calculator)
    atmospheric_pressure_pa, water_temperature_c

    [sensors.imu]             # gyro and accelerometer, axes along the body's
    rate_hz, position_m
    gyro_noise_density_rads_rthz, gyro_bias_walk_rads_rts, gyro_turn_on_bias_rads, gyro_scale_error,
    gyro_saturation_rads                          # omit for none
    accel_noise_density_ms2_rthz, accel_bias_walk_ms2_rts, accel_turn_on_bias_ms2, accel_scale_error,
    accel_saturation_ms2                          # omit for none

    [sensors.magnetometer]    # axes along the body's
    rate_hz, noise_ut, hard_iron_ut

    [sensors.pressure]        # absolute pressure p_atm + rho g z of the water column at the port
    rate_hz, position_m, noise_pa, resolution_pa, drift_pa_rts

    [sensors.dvl]             # four beams, Janus, at azimuths 45 + k 90 deg in the instrument frame
    rate_hz, position_m, rotation                 # rotation: 3x3 rows, instrument -> body
    beam_angle_deg, min_altitude_m, max_altitude_m,
    velocity_noise_fraction, velocity_noise_ms, range_noise_m,
    dropout_rate_hz, dropout_duration_s           # random loss of bottom lock (bursts)

    [sensors.gps]             # fixes only with the antenna out of the water
    rate_hz, position_m, horizontal_noise_m, vertical_noise_m, velocity_noise_ms,
    max_antenna_depth_m, time_to_fix_s, hdop, vdop, satellites

Noise densities are one-sided white-noise densities (per root hertz), bias
walks are random walks (per root second), "turn_on" values and scale errors
are standard deviations of a value drawn once per run; each reading is
noise_density * sqrt(rate) of white noise.

Water density and gravity come from ``[hydrostatics]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Protocol

from uuv_autopilot.gnc.attitude import IDENTITY, from_rotation_matrix, rotation_matrix
from uuv_autopilot.gnc.vec import Quat, Vec3

#: A mounting matrix is a rotation if R R^T = I and det R = +1 within this.
ROTATION_TOLERANCE = 1e-6


@dataclass(frozen=True)
class SiteConfig:
    """[A] King Harbor, Redondo Beach, California (near Blue Robotics); field approximately WMM2025 there."""

    latitude_deg: float = 33.846
    longitude_deg: float = -118.398
    altitude_m: float = 0.0
    declination_deg: float = 11.3
    inclination_deg: float = 58.4
    field_intensity_ut: float = 47.2
    atmospheric_pressure_pa: float = 101325.0
    water_temperature_c: float = 15.0

    @property
    def field_ned_ut(self) -> Vec3:
        """The earth field F [cos I cos D, cos I sin D, sin I] (NED: inclination positive down)."""
        d, i = math.radians(self.declination_deg), math.radians(self.inclination_deg)
        f = self.field_intensity_ut
        return (f * math.cos(i) * math.cos(d), f * math.cos(i) * math.sin(d), f * math.sin(i))


@dataclass(frozen=True)
class ImuConfig:
    """Defaults: a consumer MEMS IMU of the TDK ICM-20602 class (see bluerov2_heavy.toml for the sources)."""

    rate_hz: float = 400.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    gyro_noise_density_rads_rthz: float = 7.0e-5
    gyro_bias_walk_rads_rts: float = 2.0e-6
    gyro_turn_on_bias_rads: float = 3.5e-3
    gyro_scale_error: float = 0.005
    gyro_saturation_rads: float = math.inf
    accel_noise_density_ms2_rthz: float = 1.0e-3
    accel_bias_walk_ms2_rts: float = 1.0e-4
    accel_turn_on_bias_ms2: float = 0.02
    accel_scale_error: float = 0.005
    accel_saturation_ms2: float = math.inf


@dataclass(frozen=True)
class MagnetometerConfig:
    rate_hz: float = 50.0
    noise_ut: float = 0.3
    hard_iron_ut: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PressureConfig:
    """Defaults: a Blue Robotics Bar30 (TE MS5837-30BA)."""

    rate_hz: float = 20.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    noise_pa: float = 20.0
    resolution_pa: float = 10.0
    drift_pa_rts: float = 0.5


@dataclass(frozen=True)
class DvlConfig:
    """Defaults: a Water Linked DVL A50, instrument axes along the body's."""

    rate_hz: float = 8.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    rotation: Quat = IDENTITY  # q_bd: instrument -> body, stored as a unit quaternion
    beam_angle_deg: float = 22.5
    min_altitude_m: float = 0.05
    max_altitude_m: float = 50.0
    velocity_noise_fraction: float = 0.005
    velocity_noise_ms: float = 0.0025
    range_noise_m: float = 0.01
    dropout_rate_hz: float = 0.0
    dropout_duration_s: float = 2.0

    @property
    def beams(self) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """Unit beam directions in the instrument frame: Janus pairs at azimuths 45 + k 90 deg, alpha off +z."""
        a = math.radians(self.beam_angle_deg)
        s, c = math.sin(a), math.cos(a)
        out = []
        for k in range(4):
            az = math.radians(45.0 + 90.0 * k)
            out.append((s * math.cos(az), s * math.sin(az), c))
        return tuple(out)

    def velocity_sigma_ms(self, speed_ms: float) -> Vec3:
        """Standard deviation of each instrument-axis velocity from four beams with sigma_b = k |v| + c.

        The least-squares solution of four Janus beams has covariance sigma_b^2 (B^T B)^-1 =
        sigma_b^2 diag(1 / (2 sin^2 alpha), 1 / (2 sin^2 alpha), 1 / (4 cos^2 alpha)).
        """
        a = math.radians(self.beam_angle_deg)
        sb = self.velocity_noise_fraction * speed_ms + self.velocity_noise_ms
        sh = sb / (math.sqrt(2.0) * math.sin(a))
        return (sh, sh, sb / (2.0 * math.cos(a)))


@dataclass(frozen=True)
class GpsConfig:
    """Defaults: a u-blox M8-class receiver on a mast."""

    rate_hz: float = 5.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    horizontal_noise_m: float = 2.0
    vertical_noise_m: float = 3.5
    velocity_noise_ms: float = 0.05
    max_antenna_depth_m: float = 0.0
    time_to_fix_s: float = 5.0
    hdop: float = 0.9
    vdop: float = 1.4
    satellites: int = 12


@dataclass(frozen=True)
class SensorSuite:
    """All sensors of a vehicle and its site: ``Vehicle.sensors`` (the defaults when the file has no [sensors])."""

    site: SiteConfig = field(default_factory=SiteConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    magnetometer: MagnetometerConfig = field(default_factory=MagnetometerConfig)
    pressure: PressureConfig = field(default_factory=PressureConfig)
    dvl: DvlConfig = field(default_factory=DvlConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)


def located(vehicle, *, latitude_deg: float, longitude_deg: float, altitude_m: float):
    """The vehicle with its sensor site moved to a home location (``--home``), its earth field kept.

    Both processes start from the same home (the local NED origin): the plant's GPS fixes and the
    autopilot's conversion of them then share it with the autopilot's global origin, so GPS_RAW_INT
    and GLOBAL_POSITION_INT agree. The declination, inclination and intensity stay the file's: the
    field is not recomputed for the new place.
    """
    site = replace(vehicle.sensors.site, latitude_deg=latitude_deg, longitude_deg=longitude_deg,
                   altitude_m=altitude_m)
    return replace(vehicle, sensors=replace(vehicle.sensors, site=site))


class FieldParser(Protocol):
    """What this module needs of the vehicle-file parser (``loader._Parser``): its errors and value checks."""

    def fail(self, field: str, problem: str) -> Exception: ...

    def no_unknown(self, value: dict[str, Any], field: str, keys: tuple[str, ...]) -> None: ...

    def number(self, value: Any, field: str, what: str) -> float: ...

    def vector3(self, value: Any, field: str, what: str) -> Vec3: ...

    def matrix(self, value: Any, field: str, n: int, what: str) -> tuple[tuple[float, ...], ...]: ...


# key -> (kind, what): kind "rate" > 0, "noise" >= 0, "position" a body vector, "any" a finite number
_RULES: dict[str, tuple[str, str]] = {
    "rate_hz": ("rate", "readings per second, > 0"),
    "position_m": ("position", "[x, y, z] mounting point in m, body frame FRD"),
    "gyro_noise_density_rads_rthz": ("noise", "rad/s/sqrt(Hz)"),
    "gyro_bias_walk_rads_rts": ("noise", "rad/s/sqrt(s)"),
    "gyro_turn_on_bias_rads": ("noise", "rad/s, standard deviation"),
    "gyro_scale_error": ("noise", "fraction, standard deviation, e.g. 0.005"),
    "gyro_saturation_rads": ("rate", "rad/s, > 0"),
    "accel_noise_density_ms2_rthz": ("noise", "m/s^2/sqrt(Hz)"),
    "accel_bias_walk_ms2_rts": ("noise", "m/s^2/sqrt(s)"),
    "accel_turn_on_bias_ms2": ("noise", "m/s^2, standard deviation"),
    "accel_scale_error": ("noise", "fraction, standard deviation, e.g. 0.005"),
    "accel_saturation_ms2": ("rate", "m/s^2, > 0"),
    "noise_ut": ("noise", "uT, standard deviation"),
    "hard_iron_ut": ("vector", "[x, y, z] in uT, body frame"),
    "noise_pa": ("noise", "Pa, standard deviation"),
    "resolution_pa": ("noise", "Pa, quantisation step (0 for none)"),
    "drift_pa_rts": ("noise", "Pa/sqrt(s)"),
    "beam_angle_deg": ("rate", "deg from the instrument's z axis, in (0, 90)"),
    "min_altitude_m": ("noise", "m, >= 0"),
    "max_altitude_m": ("rate", "m, > 0"),
    "velocity_noise_fraction": ("noise", "fraction of the speed, per beam"),
    "velocity_noise_ms": ("noise", "m/s per beam"),
    "range_noise_m": ("noise", "m per beam, standard deviation"),
    "dropout_rate_hz": ("noise", "losses of lock per second, >= 0"),
    "dropout_duration_s": ("rate", "mean length of a loss of lock in s, > 0"),
    "horizontal_noise_m": ("noise", "m, standard deviation per horizontal axis"),
    "vertical_noise_m": ("noise", "m, standard deviation"),
    "max_antenna_depth_m": ("any", "deepest antenna depth with reception, m (0: at the waterline)"),
    "time_to_fix_s": ("noise", "s after surfacing, >= 0"),
    "hdop": ("rate", "horizontal dilution of precision, > 0"),
    "vdop": ("rate", "vertical dilution of precision, > 0"),
    "latitude_deg": ("any", "deg, inside (-90, 90)"),
    "longitude_deg": ("any", "deg, inside [-180, 180]"),
    "altitude_m": ("any", "m above mean sea level"),
    "declination_deg": ("any", "deg east of true north, in [-180, 180]"),
    "inclination_deg": ("any", "deg below the horizontal, in [-90, 90]"),
    "field_intensity_ut": ("rate", "uT, > 0 (the earth's field is 22..67 uT)"),
    "atmospheric_pressure_pa": ("rate", "Pa, > 0, e.g. 101325"),
    "water_temperature_c": ("any", "deg C"),
}

_SECTIONS = {
    "site": SiteConfig,
    "imu": ImuConfig,
    "magnetometer": MagnetometerConfig,
    "pressure": PressureConfig,
    "dvl": DvlConfig,
    "gps": GpsConfig,
}


def parse_sensors(table: Any, parser: FieldParser) -> SensorSuite:
    """The SensorSuite of a vehicle file's [sensors] table (None: the file has none, so the defaults)."""
    if table is None:
        return SensorSuite()
    if not isinstance(table, dict):
        raise parser.fail("sensors", "is not a table; expected [sensors.<sensor>] tables")
    parser.no_unknown(table, "sensors", tuple(_SECTIONS))
    parts = {}
    for name, cls in _SECTIONS.items():
        sub = table.get(name, {})
        path = f"sensors.{name}"
        if not isinstance(sub, dict):
            raise parser.fail(path, f"is not a table; expected a [{path}] table")
        parts[name] = _section(sub, path, cls, parser)
    return SensorSuite(**parts)


def _section(t: dict[str, Any], path: str, cls: type, parser: FieldParser):
    keys = tuple(f.name for f in fields(cls))
    parser.no_unknown(t, path, keys)
    values: dict[str, Any] = {}
    for key, raw in t.items():
        where = f"{path}.{key}"
        if key == "rotation":
            values[key] = _rotation(raw, where, parser)
        elif key == "satellites":
            if isinstance(raw, bool) or not isinstance(raw, int) or not 0 <= raw <= 255:
                raise parser.fail(where, f"is {raw!r}; expected a whole number of satellites 0..255")
            values[key] = raw
        else:
            kind, what = _RULES[key]
            values[key] = _value(raw, where, kind, what, parser)
    out = cls(**values)
    _check_section(out, path, parser)
    return out


def _value(raw: Any, where: str, kind: str, what: str, parser: FieldParser):
    if kind in ("position", "vector"):
        return parser.vector3(raw, where, what)
    x = parser.number(raw, where, what)
    if kind == "rate" and not x > 0.0:
        raise parser.fail(where, f"is {x:g}; expected > 0 ({what})")
    if kind == "noise" and x < 0.0:
        raise parser.fail(where, f"is {x:g}; expected >= 0: a noise, bias or error is a standard deviation or a "
                                 f"magnitude ({what})")
    return x


def _rotation(raw: Any, where: str, parser: FieldParser) -> Quat:
    """A 3x3 mounting matrix (rows) checked to be a proper rotation, stored as its unit quaternion."""
    m = parser.matrix(raw, where, 3, "(instrument -> body rotation, rows)")
    for i in range(3):
        for j in range(3):
            dot = sum(m[i][k] * m[j][k] for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > ROTATION_TOLERANCE:
                raise parser.fail(where, f"is not a rotation: rows {i} and {j} have dot product {dot:.6g}; "
                                         "expected orthonormal rows (R R^T = I), e.g. "
                                         "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]")
    det = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
           + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    if det < 0.0:
        raise parser.fail(where, f"is a reflection (det = {det:.6g}); expected a rotation (det = +1): "
                                 "flip the sign of one row")
    q = from_rotation_matrix(m)
    back = rotation_matrix(q)
    if any(abs(back[i][j] - m[i][j]) > 10.0 * ROTATION_TOLERANCE for i in range(3) for j in range(3)):
        raise parser.fail(where, "could not be represented as a unit quaternion; expected a rotation matrix")
    return q


def _check_section(c, path: str, parser: FieldParser) -> None:
    """Checks between keys, and ranges that are not just a sign."""
    if isinstance(c, SiteConfig):
        if not -90.0 < c.latitude_deg < 90.0:
            raise parser.fail(f"{path}.latitude_deg", f"is {c.latitude_deg:g}; expected inside (-90, 90)")
        if not -180.0 <= c.longitude_deg <= 180.0:
            raise parser.fail(f"{path}.longitude_deg", f"is {c.longitude_deg:g}; expected inside [-180, 180]")
        if not -180.0 <= c.declination_deg <= 180.0:
            raise parser.fail(f"{path}.declination_deg", f"is {c.declination_deg:g}; expected inside [-180, 180]")
        if not -90.0 <= c.inclination_deg <= 90.0:
            raise parser.fail(f"{path}.inclination_deg", f"is {c.inclination_deg:g}; expected inside [-90, 90]")
    elif isinstance(c, DvlConfig):
        if not c.beam_angle_deg < 90.0:
            raise parser.fail(f"{path}.beam_angle_deg", f"is {c.beam_angle_deg:g}; expected inside (0, 90) deg")
        if not c.min_altitude_m < c.max_altitude_m:
            raise parser.fail(f"{path}.max_altitude_m", f"is {c.max_altitude_m:g} but min_altitude_m is "
                                                        f"{c.min_altitude_m:g}; expected min < max")
