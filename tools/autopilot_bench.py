"""Cost of one whole autopilot loop iteration, for uuv-bench.

One iteration is what the autopilot does per ODOMETRY in lockstep: read the
datagram from its UDP socket and decode it, poll the CAN bus, run the
failsafes, the mode, the reference models, the tracking law with adaptation
and the allocation, encode the RawCommand and send it on the bus, plus the
MAVLink input and (at their own rates) the telemetry streams. The links are
real: a UDP sim-link socket, a python-can ``virtual`` bus with eight ESC
nodes answering on it, a GCS link on loopback. Only the time of
:meth:`Autopilot.iterate` is measured; the scripted plant's side (sending
ODOMETRY, publishing ESC Status) is not. The scripted vehicle sways 5 cm
about its GUIDED target and does not answer the thrust, so the errors stay
zero-mean: adaptation cannot wind up into saturation, which would time the
allocator's saturated path instead of the loop (refused if it happens).

With ``sensors=True`` each ODOMETRY comes, as from uuv-plant, after the period's
sensor readings in the same datagram (the plant's sensor models reading a vehicle
at rest 2 m deep over a floor at 10 m: four IMU readings per 100 Hz tick, the
compass, pressure, DVL and GPS at their rates), so the iteration includes decoding
them and the navigation task feeding the EKF; the controller still flies the
scripted ODOMETRY (``--state truth``, the estimator in the shadow: the same work).
The estimator's time per tick (the navigation tasks: with the truth flown, the
shadow task after the RawCommand does the feeding) is reported beside the
iteration's.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time
import uuid

import can

from protocols.simlink import OdometryEncoder, SimState, batch
from protocols.simlink_sensors import DvlRange, SensorEncoder
from sitl.esc_node import EscNodes, ThrusterState
from sitl.sensors import SensorBank, TrueMotion
from sitl.simlink_sender import SimLinkSender
from uuv_autopilot.can_link import CanLink
from uuv_autopilot.clock import LockstepClock
from uuv_autopilot.loop import Autopilot
from uuv_autopilot.mavlink_gcs import GroundStation
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import VehicleContext, param_defs_for
from uuv_autopilot.sim_link import SimLinkReceiver
from uuv_autopilot.targets import GuidedPositionTarget
from uuv_autopilot.vehicles import load_vehicle

SWAY_PERIOD_TICKS = 200


def _period_readings(bank: SensorBank, encoder: SensorEncoder, steps: range) -> list[bytes]:
    """The encoded readings of physics steps (400 Hz) of a vehicle at rest 2 m deep."""
    out = []
    for k in steps:
        r = bank.update(TrueMotion(k / 400.0, (0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0) + (0.0,) * 6, (0.0,) * 6))
        if r.imu or r.magnetometer or r.pressure:
            out.append(encoder.hil_sensor(imu=r.imu, mag=r.magnetometer, pressure=r.pressure))
        if r.dvl:
            out.append(encoder.dvl(r.dvl))
        if r.gps:
            out.append(encoder.hil_gps(r.gps))
    return out


def loop_iteration_cost(
    *, vehicle: str = "bluerov2_heavy", iterations: int = 2000, adaptive: bool = True, rate_hz: float = 100.0,
    sensors: bool = False,
) -> dict[str, float]:
    """Per-iteration time of the armed GUIDED loop (us): p50, p99, mean, max, over ``iterations``; with sensors,
    also the navigation task's per-tick time (nav_p50_us, nav_p99_us)."""
    v = VehicleContext.of(load_vehicle(vehicle))
    store = ParamStore(param_defs_for(v))
    store.set("UUV_ADAPT", 1 if adaptive else 0)
    channel = f"bench-{uuid.uuid4().hex}"
    ap_bus = can.Bus(interface="virtual", channel=channel)
    esc_bus = can.Bus(interface="virtual", channel=channel)
    sim = SimLinkReceiver(0)
    sender = SimLinkSender(sim.address)
    gcs = GroundStation(["udpin:127.0.0.1:0"], store, 0.0)
    esc_indices = tuple(t.esc_index for t in v.vehicle.thrusters)
    escs = EscNodes(esc_bus, esc_indices=esc_indices,
                    state_provider=lambda i: ThrusterState(rpm=1000.0, voltage_v=16.0, current_a=2.0,
                                                           temperature_k=300.0))
    link = CanLink(ap_bus, esc_count=max(esc_indices) + 1,
                   outputs=[(t.esc_index, t.curve) for t in v.vehicle.thrusters])
    ap = Autopilot(vehicle=v, params=store, gcs=gcs, sim=sim, can=link,
                   clock=LockstepClock(now=time.monotonic), rate_hz=rate_hz)
    encoder = OdometryEncoder()
    period_us = int(round(1e6 / rate_hz))
    samples: list[float] = []
    nav_us: list[float] = []
    nav_tick_us = [0.0]  # both navigation tasks of the tick
    steps_per_tick = int(round(400.0 / rate_hz))
    bank = SensorBank(v.vehicle, floor_depth_m=10.0, seed=1) if sensors else None
    dvl = v.vehicle.sensors.dvl
    sensor_encoder = SensorEncoder(DvlRange(dvl.min_altitude_m, dvl.max_altitude_m))

    def timed(run):
        def wrapper():
            t0 = time.perf_counter()
            run()
            nav_tick_us[0] += (time.perf_counter() - t0) * 1e6
        return wrapper

    ap.tasks = tuple(dataclasses.replace(t, run=timed(t.run)) if t.name in ("navigation", "shadow_navigation") else t
                     for t in ap.tasks)
    saturated = 0
    try:
        t_usec = 0
        warm_up = 300 if sensors else 200  # with sensors past the EKF's 2 s alignment
        for k in range(iterations + warm_up):
            now = time.monotonic()
            escs.poll(now)
            escs.publish(now)
            # a vehicle swaying 5 cm about the target, so the law has errors to work on; zero-mean, so
            # adaptation does not wind up and the figure stays the unsaturated path however long it runs
            phase = 2.0 * math.pi * k / SWAY_PERIOD_TICKS
            sway_ms = 0.05 * 2.0 * math.pi / SWAY_PERIOD_TICKS * rate_hz * math.cos(phase)
            state = SimState(t_usec, (0.05 * math.sin(phase), 0.0, 2.0), (1.0, 0.0, 0.0, 0.0), (sway_ms, 0.0, 0.0),
                             (0.0, 0.0, 0.01 * math.cos(phase)), 1)
            first = (k - 1) * steps_per_tick + 1 if k else 0  # the physics steps since the last ODOMETRY
            readings = [] if bank is None else _period_readings(bank, sensor_encoder,
                                                                range(first, k * steps_per_tick + 1))
            for datagram in batch([*readings, encoder.encode(state)]):
                sender.send(datagram)
            t_usec += period_us
            t0 = time.perf_counter()
            nav_tick_us[0] = 0.0
            ap.iterate()
            dt = time.perf_counter() - t0
            nav_us.append(nav_tick_us[0])
            if k == 100:
                # armed in GUIDED with a target 1 m ahead (after the ESCs are seen and the state is fresh)
                ap._set_mode(ap.mode.number.GUIDED)
                ap._arm()
                ap._enter_mode()
                ap.mode.set_position_target(GuidedPositionTarget(0.0, (0.0, 0.0, 2.0), False, None, None, None, None))
            if k >= warm_up:
                samples.append(dt * 1e6)
                saturated += ap.tick.output is not None and any(ap.tick.output.saturated_axes)
        if not ap.armed or ap.tick.output is None:
            raise RuntimeError("the benchmark loop did not control (not armed or no output)")
        if saturated:
            raise RuntimeError(f"the benchmark loop saturated the thrusters in {saturated} of {iterations} "
                               "iterations: it would time the saturated allocator")
    finally:
        ap.shutdown()
        gcs.close()
        sim.close()
        sender.close()
        ap_bus.shutdown()
        esc_bus.shutdown()
    if sensors and not ap.estimation.usable:
        raise RuntimeError("the benchmark's estimator never became usable: it would time the alignment")
    ordered = sorted(samples)
    out = {
        "p50_us": statistics.median(ordered),
        "p99_us": ordered[int(0.99 * (len(ordered) - 1))],
        "mean_us": statistics.fmean(ordered),
        "max_us": ordered[-1],
    }
    nav = sorted(nav_us[-len(samples):])
    if sensors:
        out["nav_p50_us"] = statistics.median(nav)
        out["nav_p99_us"] = nav[int(0.99 * (len(nav) - 1))]
    return out


if __name__ == "__main__":
    for adaptive in (True, False):
        print("adaptive" if adaptive else "model-based", loop_iteration_cost(adaptive=adaptive))
    print("adaptive, with sensors", loop_iteration_cost(sensors=True))
