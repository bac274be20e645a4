"""The [sensors] table of the vehicle files (uuv_autopilot.vehicles.sensors): defaults, shipped values, strictness."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from protocols.errors import ConfigError
from uuv_autopilot.vehicles import load_vehicle, parse_vehicle
from uuv_autopilot.vehicles import sensors as sensors_module
from uuv_autopilot.vehicles.sensors import DvlConfig, SensorSuite, SiteConfig

SHIPPED_TEXT = resources.files("uuv_autopilot.vehicles").joinpath("bluerov2_heavy.toml").read_text(encoding="utf-8")
WITHOUT_SENSORS = SHIPPED_TEXT.split("# Sensors (format")[0]


def with_sensors(toml: str):
    """The BlueROV2 file with toml for its sensors, put first so that bare keys are top level."""
    return parse_vehicle(toml + "\n" + WITHOUT_SENSORS, origin="bad.toml")


def test_a_vehicle_file_without_a_sensors_table_gets_the_documented_defaults():
    v = parse_vehicle(WITHOUT_SENSORS, origin="plain.toml")
    assert v.sensors == SensorSuite()
    assert v.sensors.dvl.rotation == (1.0, 0.0, 0.0, 0.0)


def test_a_partial_sensors_table_keeps_the_defaults_of_what_it_leaves_out():
    v = with_sensors("[sensors.dvl]\nrate_hz = 4.0\n")
    assert v.sensors.dvl == dataclasses.replace(DvlConfig(), rate_hz=4.0)
    assert v.sensors.imu == SensorSuite().imu


@pytest.mark.parametrize("name", ["bluerov2_heavy", "paper"])
def test_shipped_vehicles_carry_their_own_sensor_mountings(name):
    s = load_vehicle(name).sensors
    assert s.dvl.position_m != (0.0, 0.0, 0.0) and s.pressure.position_m != (0.0, 0.0, 0.0)
    assert s.gps.position_m[2] < 0.0  # the antenna is above the body origin
    assert s.imu.gyro_saturation_rads < math.inf


def test_paper_dvl_is_turned_45_degrees_in_yaw():
    q = load_vehicle("paper").sensors.dvl.rotation
    expected = Rotation.from_euler("z", 45.0, degrees=True).as_quat(scalar_first=True)
    assert np.allclose(q, expected, atol=1e-12)


def test_every_rule_names_a_field_and_every_field_has_a_rule():
    names = {f.name for cls in sensors_module._SECTIONS.values() for f in dataclasses.fields(cls)}
    special = {"rotation", "satellites"}
    assert set(sensors_module._RULES) == names - special


def test_the_site_field_has_its_declination_inclination_and_intensity():
    site = SiteConfig(declination_deg=-20.0, inclination_deg=65.0, field_intensity_ut=50.0)
    f = np.array(site.field_ned_ut)
    assert np.linalg.norm(f) == pytest.approx(50.0)
    assert math.degrees(math.atan2(f[1], f[0])) == pytest.approx(-20.0)
    assert math.degrees(math.atan2(f[2], math.hypot(f[0], f[1]))) == pytest.approx(65.0)


def test_dvl_velocity_sigma_is_the_least_squares_of_four_janus_beams():
    dvl = DvlConfig(beam_angle_deg=30.0, velocity_noise_fraction=0.01, velocity_noise_ms=0.002)
    b = np.array(dvl.beams)
    assert np.allclose(np.linalg.norm(b, axis=1), 1.0)
    sigma_beam = 0.01 * 1.5 + 0.002
    cov = sigma_beam**2 * np.linalg.inv(b.T @ b)
    assert np.allclose(np.sqrt(np.diag(cov)), dvl.velocity_sigma_ms(1.5))
    assert np.allclose(cov - np.diag(np.diag(cov)), 0.0, atol=1e-15)  # Janus: the axes decouple


def test_a_rotation_close_to_orthonormal_is_stored_as_a_unit_quaternion():
    c = math.cos(math.radians(30.0))
    v = with_sensors(f"[sensors.dvl]\nrotation = [[{c:.9f}, -0.5, 0.0], [0.5, {c:.9f}, 0.0], [0.0, 0.0, 1.0]]\n")
    q = v.sensors.dvl.rotation
    assert sum(x * x for x in q) == pytest.approx(1.0, abs=1e-15)
    assert 2.0 * math.degrees(math.atan2(q[3], q[0])) == pytest.approx(30.0, abs=1e-6)


CASES = [
    ("unknown key", "[sensors.dvl]\nrate_hzz = 8.0\n", "sensors.dvl.rate_hzz", "did you mean 'rate_hz'"),
    ("unknown sensor", "[sensors.sonar]\nrate_hz = 8.0\n", "sensors.sonar", "unknown key"),
    ("misspelt sensor", "[sensors.magnetometr]\nnoise_ut = 0.1\n", "sensors.magnetometr",
     "did you mean 'magnetometer'"),
    ("negative noise", "[sensors.imu]\ngyro_noise_density_rads_rthz = -1e-4\n",
     "sensors.imu.gyro_noise_density_rads_rthz", "expected >= 0"),
    ("negative pressure noise", "[sensors.pressure]\nnoise_pa = -2.0\n", "sensors.pressure.noise_pa", ">= 0"),
    ("zero rate", "[sensors.gps]\nrate_hz = 0.0\n", "sensors.gps.rate_hz", "expected > 0"),
    ("NaN", "[sensors.magnetometer]\nnoise_ut = nan\n", "sensors.magnetometer.noise_ut", "finite"),
    ("string", '[sensors.dvl]\nbeam_angle_deg = "22.5"\n', "sensors.dvl.beam_angle_deg", "expected a number"),
    ("short vector", "[sensors.dvl]\nposition_m = [0.0, 0.1]\n", "sensors.dvl.position_m", "expected 3 numbers"),
    ("scaled matrix", "[sensors.dvl]\nrotation = [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n",
     "sensors.dvl.rotation", "is not a rotation"),
    ("sheared matrix", "[sensors.dvl]\nrotation = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n",
     "sensors.dvl.rotation", "is not a rotation"),
    ("reflection", "[sensors.dvl]\nrotation = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]\n",
     "sensors.dvl.rotation", "is a reflection"),
    ("not a matrix", "[sensors.dvl]\nrotation = [1.0, 0.0, 0.0, 0.0]\n", "sensors.dvl.rotation", "3x3 matrix"),
    ("beam angle", "[sensors.dvl]\nbeam_angle_deg = 90.0\n", "sensors.dvl.beam_angle_deg", "inside (0, 90)"),
    ("altitude window", "[sensors.dvl]\nmin_altitude_m = 60.0\n", "sensors.dvl.max_altitude_m", "min < max"),
    ("latitude", "[sensors.site]\nlatitude_deg = 95.0\n", "sensors.site.latitude_deg", "inside (-90, 90)"),
    ("inclination", "[sensors.site]\ninclination_deg = -91.0\n", "sensors.site.inclination_deg", "[-90, 90]"),
    ("satellites", "[sensors.gps]\nsatellites = 7.5\n", "sensors.gps.satellites", "whole number"),
    ("not a table", "sensors = 3\n", "sensors", "expected [sensors.<sensor>] tables"),
]


@pytest.mark.parametrize(("what", "toml", "field", "phrase"), CASES, ids=[c[0] for c in CASES])
def test_a_bad_sensors_table_raises_config_error_naming_file_and_field(what, toml, field, phrase):
    with pytest.raises(ConfigError) as info:
        with_sensors(toml)
    message = str(info.value)
    assert message.startswith(f"bad.toml: {field}: "), message
    assert phrase in message, message
    assert "expected" in message, message


def test_located_moves_the_sensor_site_to_home_and_keeps_the_earth_field():
    from uuv_autopilot.vehicles import load_vehicle
    from uuv_autopilot.vehicles.sensors import located

    v = load_vehicle("bluerov2_heavy")
    moved = located(v, latitude_deg=63.454, longitude_deg=10.376, altitude_m=0.5)
    site = moved.sensors.site
    assert (site.latitude_deg, site.longitude_deg, site.altitude_m) == (63.454, 10.376, 0.5)
    assert site.field_ned_ut == v.sensors.site.field_ned_ut and moved.sensors.dvl == v.sensors.dvl
    assert v.sensors.site.latitude_deg == 33.846  # the vehicle itself is unchanged
