"""The autopilot's navigation: sensor samples in, the error-state EKF (``uuv_autopilot.gnc.estimator``) fed.

``Navigator`` is the thin layer between what the sim link carries
(``protocols.sensor_samples``) and the pure filter: it turns each sample into
the measurement the filter takes, with the vehicle file's geometry and
noise (``Vehicle.sensors``), and says what it did with it. Conversions:

- IMU: straight into the propagation (specific force and rate, body frame).
- pressure: depth of the port (p - p_atm) / (rho g), with p_atm, rho, g of the vehicle file's site and
  hydrostatics (ArduSub instead calibrates p_atm at boot; the plant's site value is the same thing here).
- magnetometer: the reading minus the compass calibration (``mag_offsets_ut``; by default the vehicle
  file's hard iron, i.e. a perfect calibration), fused as heading with the site's declination.
- DVL: with lock, its velocity with the standard deviation of its four beams at that speed
  (``DvlConfig.velocity_sigma_ms``); without lock, nothing (the filter dead-reckons).
- GPS: a 3D fix, converted to local NED around the site (``uuv_autopilot.gnc.geo``).

Pure: no clock, no I/O; the caller hands samples over in time order (the IMU
sample of a time before the other samples of that time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from protocols.sensor_samples import DvlSample, GpsFix, GpsSample, ImuSample, MagSample, PressureSample, SensorSample
from uuv_autopilot.gnc.estimator import EkfStatus, EstimatorConfig, Fusion, NavigationFilter, NavigationSolution
from uuv_autopilot.gnc.geo import GlobalOrigin, global_to_local


def estimator_config(vehicle, **changes) -> EstimatorConfig:
    """The filter settings of a vehicle file's sensors (``vehicle.sensors``); ``changes`` override any field."""
    s = vehicle.sensors
    rho_g = vehicle.water_density_kgm3 * vehicle.gravity_ms2
    p = s.pressure
    # white noise, and the quantisation step as uniform noise
    depth_sigma = math.sqrt(p.noise_pa ** 2 + p.resolution_pa ** 2 / 12.0) / rho_g
    settings = dict(
        gravity_ms2=vehicle.gravity_ms2,
        imu_position_m=s.imu.position_m,
        gyro_noise_density_rads_rthz=s.imu.gyro_noise_density_rads_rthz,
        gyro_bias_walk_rads_rts=s.imu.gyro_bias_walk_rads_rts,
        accel_noise_density_ms2_rthz=s.imu.accel_noise_density_ms2_rthz,
        accel_bias_walk_ms2_rts=s.imu.accel_bias_walk_ms2_rts,
        imu_rate_hz=s.imu.rate_hz,
        pressure_position_m=p.position_m,
        depth_sigma_m=max(depth_sigma, 1e-4),
        depth_drift_m_rts=p.drift_pa_rts / rho_g,
        dvl_position_m=s.dvl.position_m,
        dvl_rotation=s.dvl.rotation,
        gps_position_m=s.gps.position_m,
        gps_horizontal_sigma_m=max(s.gps.horizontal_noise_m, 0.01),
        gps_vertical_sigma_m=max(s.gps.vertical_noise_m, 0.01),
        mag_sigma_ut=max(s.magnetometer.noise_ut, 0.01),
        declination_rad=math.radians(s.site.declination_deg),
        inclination_rad=math.radians(s.site.inclination_deg),
        horizontal_field_ut=s.site.field_intensity_ut * math.cos(math.radians(s.site.inclination_deg)),
        initial_accel_bias_sigma_ms2=s.imu.accel_turn_on_bias_ms2,
    )
    settings.update(changes)
    return EstimatorConfig(**settings)


class Navigator:
    """One vehicle's filter and the conversions of the module docstring."""

    def __init__(self, vehicle, config: EstimatorConfig | None = None,
                 mag_offsets_ut: Sequence[float] | None = None) -> None:
        s = vehicle.sensors
        self.sensors = s
        self.filter = NavigationFilter(config if config is not None else estimator_config(vehicle))
        self.origin = GlobalOrigin(s.site.latitude_deg, s.site.longitude_deg, s.site.altitude_m)
        self.mag_offsets_ut = tuple(mag_offsets_ut) if mag_offsets_ut is not None else s.magnetometer.hard_iron_ut
        self._p_atm = s.site.atmospheric_pressure_pa
        self._rho_g = vehicle.water_density_kgm3 * vehicle.gravity_ms2

    def reset(self) -> None:
        self.filter.reset()

    def feed(self, sample: SensorSample) -> Fusion | None:
        """Give the filter one sample; the outcome of an aid's update (None for an IMU sample or no measurement)."""
        f = self.filter
        if isinstance(sample, ImuSample):
            f.propagate(time_s=sample.time_s, accel_ms2=sample.accel_ms2, gyro_rads=sample.gyro_rads)
            return None
        if isinstance(sample, PressureSample):
            return f.update_depth(time_s=sample.time_s, depth_m=(sample.pressure_pa - self._p_atm) / self._rho_g)
        if isinstance(sample, MagSample):
            o = self.mag_offsets_ut
            m = sample.field_ut
            return f.update_heading(time_s=sample.time_s, field_ut=(m[0] - o[0], m[1] - o[1], m[2] - o[2]))
        if isinstance(sample, DvlSample):
            if not sample.locked:
                return None
            v = sample.velocity_ms
            speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            return f.update_dvl(time_s=sample.time_s, velocity_ms=v, sigma_ms=self.sensors.dvl.velocity_sigma_ms(speed))
        if isinstance(sample, GpsSample):
            if sample.fix is not GpsFix.FIX_3D:
                return None
            ned = global_to_local(self.origin, sample.lat_deg, sample.lon_deg, sample.alt_m)
            return f.update_gps(time_s=sample.time_s, position_ned_m=ned)
        raise ValueError(
            f"Navigator.feed takes a sensor sample (protocols.sensor_samples), not {type(sample).__name__}")

    def solution(self) -> NavigationSolution:
        return self.filter.solution()

    def status(self) -> EkfStatus:
        return self.filter.status()
