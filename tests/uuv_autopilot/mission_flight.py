"""Test helper: fly a flight mode in a closed loop on the BlueROV2 Heavy plant, in process (no sockets).

Not a test module (no test_ prefix). The autopilot side is what the loop runs
each period: the mode's command, Controller.update with follow_measurement,
thrusts through each thruster's curve to a command; the plant side is
sitl.physics.Plant (thrusters with rotor lag, RK4 at 400 Hz, the surface).
Parameters come from a ParamStore (the vehicle's defaults plus overrides),
through the autopilot's own uuv_autopilot.settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocols.dronecan import command_from_int14, int14_from_thrust
from sitl.physics import Plant, PlantParameters
from uuv_autopilot.modes import ModeInput, Pose, follow_measurement
from uuv_autopilot.modes.base import heading
from uuv_autopilot.params import ParamStore
from uuv_autopilot.settings import VehicleContext, build_controller, mode_settings, param_defs_for, target_limits
from uuv_autopilot.vehicles import load_vehicle

DT_S = 0.01


@dataclass
class Track:
    """What a flight recorded, one row per control period."""

    time_s: list[float] = field(default_factory=list)
    position_m: list[tuple[float, float, float]] = field(default_factory=list)
    heading_rad: list[float] = field(default_factory=list)
    target_m: list[tuple[float, float, float]] = field(default_factory=list)
    force_down_n: list[float] = field(default_factory=list)  # the law's demanded Z (body down) force


class Flight:
    """The BlueROV2 Heavy plant and the autopilot's control path around it."""

    def __init__(self, params: dict[str, float] = (), start_ned_m=(0.0, 0.0, 5.0)) -> None:
        ctx = VehicleContext.of(load_vehicle("bluerov2_heavy"))
        store = ParamStore(param_defs_for(ctx))
        for name, value in dict(params).items():
            assert store.set(name, value).accepted, name
        p = store.snapshot()
        self.vehicle = ctx.vehicle
        self.controller = build_controller(p, ctx, DT_S)
        self.mode_settings = mode_settings(p, ctx.max_wrench)
        self.limits = target_limits(p)
        self.params = p
        self.plant = Plant(PlantParameters.from_vehicle(self.vehicle), self.vehicle.thrusters)
        self.plant.reset(tuple(start_ned_m) + (1.0, 0.0, 0.0, 0.0) + (0.0,) * 6)
        self.steps_per_tick = round(DT_S / self.plant.h)
        self.state = self.controller.initial_state(position_m=start_ned_m, q=(1.0, 0.0, 0.0, 0.0))
        self.time_s = 0.0

    def pose(self) -> Pose:
        s = self.plant.state
        return Pose(tuple(s[0:3]), tuple(s[3:7]), tuple(s[7:13]))

    def fly(self, mode, seconds: float, track: Track | None = None, until=None) -> None:
        """seconds of closed loop (mode already entered); stops early when until() is true."""
        curves = [t.curve for t in self.vehicle.thrusters]
        for _ in range(round(seconds / DT_S)):
            pose = self.pose()
            command = mode.update(ModeInput(DT_S, pose))
            self.state, out = self.controller.update(
                self.state, position_m=pose.position_ned_m, q=pose.q, nu=pose.nu, setpoint=command.setpoint,
                follow=lambda reference: follow_measurement(reference, command, pose),
            )
            self.plant.bank.set_commands([command_from_int14(v) for v in int14_from_thrust(out.command_n, curves)])
            self.plant.advance(self.steps_per_tick)
            self.time_s += DT_S
            if track is not None:
                track.time_s.append(self.time_s)
                track.position_m.append(tuple(self.plant.state[0:3]))
                track.heading_rad.append(heading(tuple(self.plant.state[3:7])))
                track.target_m.append(tuple(command.setpoint.position.x_t))
                track.force_down_n.append(out.tau_demanded[2])
            if until is not None and until():
                return
