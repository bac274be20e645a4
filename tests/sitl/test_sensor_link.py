"""The sensors' side of the sim link (sitl.sensor_link) and the plant's sensor flags: readings at each sensor's own
rate over the physics steps, encoded as the sim link decodes them, a function of the seed alone."""

from __future__ import annotations

import argparse
import math

import pytest

from protocols.sensor_samples import DvlSample, GpsSample, ImuSample, MagSample, PressureSample
from protocols.simlink_sensors import SimLinkDecoder
from sitl.main import _sensor_fault, build_parser
from sitl.physics import Plant, PlantConfig, PlantParameters
from sitl.sensor_link import SensorStream
from sitl.sensors import FaultKind, SensorId
from uuv_autopilot.vehicles import load_vehicle

VEHICLE = load_vehicle("bluerov2_heavy")


def run(seconds: float, *, seed: int = 0, depth_m: float = 4.0, faults=()) -> list[bytes]:
    """The plant at 400 Hz, thrusters idle, its readings taken as sitl.main does: t = 0, then after every step."""
    plant = Plant(PlantParameters.from_vehicle(VEHICLE), VEHICLE.thrusters,
                  PlantConfig(physics_rate_hz=400.0, floor_depth_m=20.0))
    plant.reset((0.0, 0.0, depth_m, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6)
    stream = SensorStream(VEHICLE, plant, seed=seed, faults=faults)
    stream.sample(plant)
    out = []
    for _ in range(int(round(seconds * 400))):
        plant.step()
        stream.sample(plant)
        out += stream.take()
    return out


def decoded(messages: list[bytes]) -> list:
    dec = SimLinkDecoder()
    return [x for m in messages for x in dec.decode(m)]


def test_each_sensor_reads_at_its_own_rate_over_the_physics_steps():
    samples = decoded(run(1.0))
    count = {kind: sum(isinstance(s, kind) for s in samples) for kind in
             (ImuSample, MagSample, PressureSample, DvlSample, GpsSample)}
    # the vehicle file's rates, t = 0 included: 400, 50, 20, 8 and 5 Hz over one second
    assert count == {ImuSample: 401, MagSample: 51, PressureSample: 21, DvlSample: 9, GpsSample: 6}
    times = [s.time_s for s in samples if isinstance(s, ImuSample)]
    assert times == pytest.approx([k / 400.0 for k in range(401)], abs=1e-6)


def test_the_readings_are_what_the_plants_vehicle_would_read_at_rest_under_water():
    samples = decoded(run(0.5))
    imu = [s for s in samples if isinstance(s, ImuSample)]
    # the Heavy sinks slowly (0.9 N): the accelerometer reads about g up, the gyro about its turn-on bias
    assert all(abs(math.dist(s.accel_ms2, (0.0, 0.0, 0.0)) - VEHICLE.gravity_ms2) < 0.2 for s in imu)
    dvl = [s for s in samples if isinstance(s, DvlSample)]
    assert all(s.locked and s.altitude_m == pytest.approx(20.0 - 4.0 - 0.12, abs=0.1) for s in dvl)
    gps = [s for s in samples if isinstance(s, GpsSample)]
    assert gps and all(math.isnan(s.lat_deg) for s in gps)  # no fix under water


def test_the_same_seed_gives_the_same_bytes_and_another_seed_other_bytes():
    assert run(0.3, seed=4) == run(0.3, seed=4)
    assert run(0.3, seed=4) != run(0.3, seed=5)


def test_a_fault_acts_on_its_sensor_alone():
    clean = decoded(run(1.0))
    dropped = decoded(run(1.0, faults=[_sensor_fault("dvl:dropout@0.5")]))
    assert sum(isinstance(s, DvlSample) for s in dropped) == 4  # t = 0, 0.125, 0.25, 0.375; from 0.5 none
    assert [s for s in clean if not isinstance(s, DvlSample)] == [s for s in dropped if not isinstance(s, DvlSample)]


def test_a_sensor_fault_flag_becomes_its_fault():
    f = _sensor_fault("pressure:bias@10-20=500")
    assert (f.sensor, f.kind, f.time_s, f.end_s, f.value) == (SensorId.PRESSURE, FaultKind.BIAS, 10.0, 20.0, (500.0,))
    f = _sensor_fault("IMU:frozen@3")
    assert (f.sensor, f.kind, f.time_s, f.end_s, f.value) == (SensorId.IMU, FaultKind.FROZEN, 3.0, math.inf, ())
    args = build_parser().parse_args(["--sensor-fault", "dvl:dropout@30", "--sensor-fault", "gps:stuck@1=0,0,0,0,0,0"])
    assert [f.sensor for f in args.sensor_fault] == [SensorId.DVL, SensorId.GPS]


@pytest.mark.parametrize("text, phrase", [
    ("sonar:dropout@3", "SENSOR one of imu, magnetometer, pressure, dvl, gps"),
    ("dvl:melt@3", "KIND one of dropout, frozen, stuck, bias"),
    ("dvl:dropout", "expected SENSOR:KIND@T"),
    ("dvl:dropout@x", "expected SENSOR:KIND@T"),
    ("dvl:dropout@5-2", "needs 0 <= time_s < end_s"),
    ("pressure:bias@5", "needs value"),
    ("dvl:dropout@5=1", "takes no value"),
])
def test_a_bad_sensor_fault_flag_says_what_is_expected(text, phrase):
    with pytest.raises(argparse.ArgumentTypeError, match=phrase):
        _sensor_fault(text)


def test_a_fault_whose_values_do_not_fit_its_sensors_reading_is_refused_naming_the_width():
    with pytest.raises(ValueError, match="needs 6 values"):
        run(0.01, faults=[_sensor_fault("imu:bias@0=1,2")])
