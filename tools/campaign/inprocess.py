"""The whole stack in one process: uuv-plant's loop and uuv-autopilot's loop on one lockstep clock.

What runs is what the two processes run, built by their own functions:

- the plant: ``sitl.main.plant_runner`` (physics, thrusters, the DroneCAN ESC
  nodes of ``sitl.esc_node``, the seeded state noise and CAN loss, the truth log);
- the autopilot: ``uuv_autopilot.loop.Autopilot`` with a ``LockstepClock``, its
  ``CanLink`` (``uuv_autopilot.main.can_link``), its ``GroundStation`` and its
  controller log (``uuv_autopilot.main.controller_log``), parameters from a
  ``ParamStore`` with the vehicle's defaults;
- CAN: a python-can ``virtual`` bus of its own (a channel name no other run
  uses), so every RawCommand, esc.Status and NodeStatus is encoded and decoded
  by the same DroneCAN code as on udp_multicast or vcan0;
- the sim link and the GCS link: the same MAVLink bytes handed over in memory
  (tools.campaign.links), the ground station a ``GcsClient``
  (:class:`InProcessGcsClient`) whose waits run the loop.

One tick is one lockstep period, in the order of protocols.simlink's rules:
the autopilot's pass on the ODOMETRY the plant sent (it answers with one
RawCommand on the bus), the ESC nodes read it, the plant advances one period,
sends the next ODOMETRY, then its ESC Status and a truth-log row.

Time. The plant's simulation time is the only clock: it is the autopilot's
wall clock too (link health, failsafe timeouts, the 50 Hz telemetry, the
parameter flush) and the ground station's (its heartbeat, its reply
timeouts). A run is therefore a function of its setup and seeds alone,
repeatable bit for bit, and independent of how loaded the machine is. In the
two-process lockstep stack those clocks are the wall clock, which runs some
20 times slower than simulation time there: a timeout of 0.5 s (an ESC lost)
lasts 10 s of simulation there and 0.5 s here, and a ground station's message
reaches the autopilot at a simulation time that depends on the machine's
speed there and at the tick after it was sent here. Given the same messages
at the same ticks, the two give the same trajectory
(tests/tools/campaign/test_equivalence.py).
"""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass
from pathlib import Path

import can

from protocols.dronecan import ESC_COMMAND_TIMEOUT_S
from protocols.errors import ConfigError
from protocols.home import DEFAULT_HOME, HomeLocation
from sitl.main import PlantSetup, plant_runner
from sitl.truth_log import TruthLogHeader, TruthLogWriter, read_truth_log
from tools.campaign.links import DatagramEndpoint, SimLinkPipe
from tools.flight import arm_guided
from tools.gcs_client import GcsClient
from tools.stack import StackError
from uuv_autopilot.clock import LockstepClock
from uuv_autopilot.gnc.geo import GlobalOrigin
from uuv_autopilot.loop import Autopilot
from uuv_autopilot.main import can_link, controller_log
from uuv_autopilot.mavlink_gcs import GroundStation
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import VehicleContext, param_defs_for
from uuv_autopilot.vehicles import load_vehicle

#: unix time at simulation time 0 (SYSTEM_TIME, tlog stamps): fixed, so that a replay is the same run
UNIX_AT_START_S = 1_800_000_000.0
GCS_ADDRESS = ("127.0.0.1", 14550)  # what the autopilot's udpout link sends to: the ground station's endpoint
AUTOPILOT_ADDRESS = ("127.0.0.1", 14555)
_channels = itertools.count()


@dataclass(frozen=True)
class StackSetup:
    """What uuv-sim would be started with for one run."""

    plant: PlantSetup
    vehicle: str = "bluerov2_heavy"
    rate_hz: float = 100.0  # sim-link rate = control rate (lockstep)
    params: tuple[tuple[str, float], ...] = ()  # set on the autopilot before it starts
    home: HomeLocation = DEFAULT_HOME
    esc_timeout_s: float = ESC_COMMAND_TIMEOUT_S
    seed: int = 0  # recorded in the truth log (the plant's --seed)

    @property
    def steps_per_period(self) -> int:
        ratio = self.plant.config.physics_rate_hz / self.rate_hz
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-9:
            raise ConfigError(f"physics rate {self.plant.config.physics_rate_hz:g} Hz is not a whole multiple of "
                              f"the control rate {self.rate_hz:g} Hz")
        return n


class InProcessStack:
    """The plant and the autopilot of one run, their logs in log_dir (module docstring)."""

    def __init__(self, setup: StackSetup, log_dir: Path | str) -> None:
        self.setup = setup
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        vehicle = load_vehicle(setup.vehicle)
        self.vehicle = vehicle
        self.ticks = 0
        self._closers: list = []
        try:
            self._build(vehicle)
        except BaseException:
            self.close()
            raise

    def _build(self, vehicle) -> None:
        setup = self.setup
        channel = f"uuv-campaign-{os.getpid()}-{next(_channels)}"
        plant_bus = can.Bus(interface="virtual", channel=channel)
        self._closers.append(plant_bus.shutdown)
        autopilot_bus = can.Bus(interface="virtual", channel=channel)
        self._closers.append(autopilot_bus.shutdown)
        self.sim = SimLinkPipe()
        self.truth = TruthLogWriter(self.truth_log_path, TruthLogHeader(
            vehicle=vehicle.name, thrusters=tuple(t.name for t in vehicle.thrusters),
            esc_indices=tuple(t.esc_index for t in vehicle.thrusters),
            physics_rate_hz=setup.plant.config.physics_rate_hz, odometry_rate_hz=setup.rate_hz, clock="lockstep",
            seed=setup.seed, model_error=0.0, command="uuv-campaign (in-process)",
        ))
        self._closers.append(self.truth.close)
        self.plant = plant_runner(vehicle, setup.plant, plant_bus, self.sim, steps_per_period=setup.steps_per_period,
                                  lockstep=True, reset_counter=0, esc_timeout_s=setup.esc_timeout_s,
                                  truth=self.truth)

        context = VehicleContext.of(vehicle)
        params = ParamStore(param_defs_for(context))
        for name, value in setup.params:
            result = params.set(name, value)
            if not result.accepted:
                raise ConfigError(f"parameter {name} = {value:g} refused: {result.reason}")
        self.gcs_endpoint, autopilot_endpoint = DatagramEndpoint.pair(GCS_ADDRESS, AUTOPILOT_ADDRESS)
        gcs = GroundStation([f"udpout:{GCS_ADDRESS[0]}:{GCS_ADDRESS[1]}"], params, 0.0, wall_clock=self.unix,
                            socks=[autopilot_endpoint])
        self._closers.append(gcs.close)
        self.autopilot = Autopilot(
            vehicle=context, params=params, gcs=gcs, sim=self.sim, can=can_link(autopilot_bus, vehicle, params),
            clock=LockstepClock(now=self.now), rate_hz=setup.rate_hz, wall=self.now, unix=self.unix,
            origin=GlobalOrigin(setup.home.lat_deg, setup.home.lon_deg, setup.home.alt_m),
        )
        self.controller_log = controller_log(self.controller_log_path, vehicle, "lockstep", setup.rate_hz)
        self.autopilot.controller_log = self.controller_log
        self._closers.append(self.autopilot.shutdown)
        self.plant.start()
        self.plant.send_odometry()

    # -- time

    def now(self) -> float:
        """The clock of both loops and the ground station: simulation time."""
        return self.plant.plant.time_s

    def unix(self) -> float:
        return UNIX_AT_START_S + self.plant.plant.time_s

    @property
    def time_s(self) -> float:
        return self.plant.plant.time_s

    def tick(self) -> None:
        """One lockstep period (module docstring)."""
        self.autopilot.iterate()
        plant = self.plant
        plant.esc.poll(plant.plant.time_s)
        plant.advance_period()
        plant.send_odometry()
        plant.end_period()
        self.ticks += 1

    # -- logs

    @property
    def truth_log_path(self) -> Path:
        return self.log_dir / "truth.csv"

    @property
    def controller_log_path(self) -> Path:
        return self.log_dir / "controller.csv"

    def flush(self) -> None:
        self.truth.flush()
        self.controller_log.flush()

    def close(self) -> None:
        """Shut down in reverse order of building (each once)."""
        while self._closers:
            self._closers.pop()()


class InProcessGcsClient(GcsClient):
    """A GcsClient on the in-process GCS link whose waits run the stack's ticks (its clock is simulation time)."""

    def __init__(self, stack: InProcessStack, **kwargs) -> None:
        self._stack = stack
        super().__init__(f"udpin:{GCS_ADDRESS[0]}:{GCS_ADDRESS[1]}", sock=stack.gcs_endpoint, clock=stack.now,
                         **kwargs)

    def _readable(self, timeout_s: float) -> bool:
        end = self._stack.time_s + timeout_s
        endpoint = self._stack.gcs_endpoint
        while not endpoint.pending and self._stack.time_s < end:
            self._stack.tick()
        return bool(endpoint.pending)


class InProcessFlight:
    """tools.flight.Flight's interface over an in-process stack, so the same flight scripts fly both."""

    def __init__(self, setup: StackSetup, log_dir: Path | str) -> None:
        self.stack = InProcessStack(setup, log_dir)
        try:
            self.gcs = InProcessGcsClient(self.stack)
            self.gcs.wait_heartbeat(10.0)
        except BaseException:
            self.stack.close()
            raise

    def __enter__(self) -> InProcessFlight:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.stack.close()

    def sim_time(self) -> float:
        return self.stack.time_s

    def pump(self, seconds: float = 0.05) -> None:
        self.gcs.poll(seconds)

    def run_until(self, t_sim_s: float, *, wall_timeout_s: float = 600.0, **_) -> float:
        """Run the loop (the ground station served) until simulation time t_sim_s; StackError after wall_timeout_s."""
        deadline = time.monotonic() + wall_timeout_s
        while self.stack.time_s < t_sim_s - 1e-9:
            if time.monotonic() > deadline:
                raise StackError(f"simulation time {self.stack.time_s:.2f} s did not reach {t_sim_s:g} s within "
                                 f"{wall_timeout_s:g} s wall")
            self.gcs.poll(min(0.05, t_sim_s - self.stack.time_s))
        return self.stack.time_s

    def run_for(self, sim_s: float, **kwargs) -> float:
        return self.run_until(self.stack.time_s + sim_s, **kwargs)

    def arm_guided(self) -> None:
        arm_guided(self.gcs)

    def truth(self):
        self.stack.flush()
        return read_truth_log(self.stack.truth_log_path)

    def failsafes(self) -> tuple[str, ...]:
        """The failsafes that triggered during the run (their names), in a fixed order."""
        counts = self.stack.autopilot.failsafes.trigger_counts
        return tuple(f.name for f, n in counts.items() if n)
