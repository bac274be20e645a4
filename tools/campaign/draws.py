"""One run's draws: its own random streams from (root seed, index), its dispersions, its plant.

Run k of a campaign of N runs takes ``numpy.random.SeedSequence(seed).spawn(N)[k]``
(:func:`run_seed`), whose value depends on (seed, k) alone, so a run is the
same whatever N is, and :func:`draw` gives the same draws for the replay of run k
as for run k in the campaign. That sequence spawns three independent streams,
one per purpose, so turning one dispersion on leaves the others' draws alone:

0. the dispersions: every field of the spec in the spec module's FIELDS order
   (a numpy Generator through scipy.stats' ``rvs``);
1. the state noise of the sim link (the plant's StateNoise, a random.Random);
2. the CAN frames the ESCs lose (the plant's FrameDropFilter, a random.Random).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np

from sitl.bus_tap import FrameDropFilter
from sitl.main import PlantSetup
from sitl.physics import (
    Failure,
    ModelFactors,
    NoiseSigmas,
    PlantConfig,
    PlantParameters,
    StateNoise,
    scale_model,
)
from tools.campaign.inprocess import StackSetup
from tools.campaign.spec import FIELDS, CampaignSpec
from uuv_autopilot.gnc.attitude import from_euler
from uuv_autopilot.vehicles import load_vehicle

PHYSICS_RATE_HZ = 400.0  # uuv-sim's plant rate


def run_seed(spec: CampaignSpec, index: int) -> np.random.SeedSequence:
    """Run index's sequence: SeedSequence(seed).spawn(runs)[index] (the same as spawn_key=(index,))."""
    if not 0 <= index < spec.runs:
        raise ValueError(f"run {index} is not in the campaign: {spec.path} has runs 0..{spec.runs - 1}")
    return np.random.SeedSequence(spec.seed, spawn_key=(index,))


def _py_seed(seq: np.random.SeedSequence) -> int:
    return int.from_bytes(seq.generate_state(4, dtype=np.uint32).tobytes(), "little")


@dataclass(frozen=True)
class RunDraws:
    """What run index drew: the values by name (for the results table) and what the plant is built from."""

    index: int
    values: tuple[tuple[str, float], ...]
    factors: ModelFactors
    current_ned_ms: tuple[float, float, float]
    noise: NoiseSigmas
    failures: tuple[Failure, ...]
    initial_pose: tuple[float, ...]  # N E D m, roll pitch yaw deg
    can_drop: float
    noise_seed: int
    drop_seed: int


def draw(spec: CampaignSpec, index: int) -> RunDraws:
    """Run index's dispersions (module docstring)."""
    streams = run_seed(spec, index).spawn(3)
    rng = np.random.default_rng(streams[0])
    n_thrusters = len(load_vehicle(spec.vehicle).thrusters)
    values: dict[str, tuple[float, ...]] = {}
    for group, fields in FIELDS.items():
        for name, field in fields.items():
            d = spec.dispersion(group, name)
            size = field.size if field.size is not None else n_thrusters
            if group == "thruster_failure" and name == "time_s":
                size = int(values.get("thruster_failure.count", (0.0,))[0])
            if d is not None and size:
                values[f"{group}.{name}"] = d.draw(rng, size)
    failed = _failures(spec, values, rng, n_thrusters)

    def one(key: str, default: float = 0.0) -> float:
        return values.get(key, (default,))[0]

    def factors(key: str, n: int) -> tuple[float, ...]:
        return tuple(1.0 + e for e in values.get(key, (0.0,) * n))

    mf = ModelFactors(
        inertia=factors("model_error.inertia", 6), damping_linear=factors("model_error.damping_linear", 6),
        damping_quadratic=factors("model_error.damping_quadratic", 6), weight=1.0 + one("model_error.weight"),
        buoyancy=1.0 + one("model_error.buoyancy"), cg=factors("model_error.cg", 3), cb=factors("model_error.cb", 3),
        thrust=factors("model_error.thrust", n_thrusters),
    )
    speed, direction = one("current.speed_ms"), math.radians(one("current.direction_deg"))
    current = (speed * math.cos(direction), speed * math.sin(direction), one("current.down_ms"))
    noise = NoiseSigmas(one("sensor_noise.position_m"), one("sensor_noise.attitude_rad"),
                        one("sensor_noise.velocity_ms"), one("sensor_noise.rate_rads"))
    pose = tuple(one(f"initial_state.{k}") for k in FIELDS["initial_state"])
    flat = [(f"{key}[{i}]" if len(v) > 1 or key in _PER_ELEMENT else key, x)
            for key, v in values.items() for i, x in enumerate(v)]
    flat += [(f"thruster_failure.thruster[{i}]", float(f.index)) for i, f in enumerate(failed)]
    return RunDraws(index, tuple(flat), mf, current, noise, failed, pose, one("can.drop"),
                    _py_seed(streams[1]), _py_seed(streams[2]))


_PER_ELEMENT = {"model_error.thrust", "thruster_failure.time_s"}


def _failures(spec: CampaignSpec, values, rng: np.random.Generator, n_thrusters: int) -> tuple[Failure, ...]:
    count = int(values.get("thruster_failure.count", (0.0,))[0])
    if not count:
        return ()
    candidates = spec.failure_candidates if spec.failure_candidates is not None else tuple(range(n_thrusters))
    if count > len(candidates):
        raise ValueError(f"run draws {count} thruster failures but only {len(candidates)} thrusters may fail")
    times = values.get("thruster_failure.time_s", (0.0,) * count)
    chosen = rng.choice(np.array(candidates), size=count, replace=False)
    return tuple(Failure(int(i), float(t)) for i, t in zip(chosen, times))


def stack_setup(spec: CampaignSpec, d: RunDraws) -> StackSetup:
    """The in-process stack of run d: its plant built from its draws, the scenario's parameters."""
    vehicle = load_vehicle(spec.vehicle)
    params = scale_model(PlantParameters.from_vehicle(vehicle), d.factors)
    config = PlantConfig(physics_rate_hz=PHYSICS_RATE_HZ, current_ned_ms=d.current_ned_ms, failures=d.failures)
    n, e, down, roll, pitch, yaw = d.initial_pose
    q = from_euler(math.radians(roll), math.radians(pitch), math.radians(yaw))
    plant = PlantSetup(
        params, config, StateNoise(d.noise, random.Random(d.noise_seed)),
        FrameDropFilter(d.can_drop, random.Random(d.drop_seed)) if d.can_drop else None,
        (n, e, down) + tuple(q) + (0.0,) * 6,
    )
    # as uuv-sim writes them into the parameter file before the autopilot starts
    parameters = () if spec.scenario == "robustness" else spec.build_scenario().parameters
    return StackSetup(plant=plant, vehicle=spec.vehicle, rate_hz=spec.rate_hz, params=parameters, seed=spec.seed)
