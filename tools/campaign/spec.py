"""A campaign spec (TOML): the scenario, its dispersions, the number of runs and the root seed.

Format (every table but ``[campaign]`` is optional; campaigns/*.toml are examples)::

    [campaign]
    scenario = "robustness"      # robustness, or a uuv-sim --scenario: paper, steps, roll180, lawnmower
    vehicle = "bluerov2_heavy"   # default: paper for the paper scenario, bluerov2_heavy otherwise
    runs = 1000
    seed = 20261218              # the root of numpy.random.SeedSequence(seed).spawn(runs)
    rate_hz = 100                # control rate = sim-link rate (lockstep)

    [scenario]                   # robustness: moves (names of tools.robustness.MOVES), move_s, reach_s,
                                 #   hold_s, settle_s; the others: duration_s, depth_m, options (a table of
                                 #   the scenario's options, uuv-gcs run --list), max_rms_position_m,
                                 #   max_rms_attitude_deg (pass limits; default the scenario's tolerances)

    [dispersions.model_error]    # relative error e of each parameter of a group, the factor is 1 + e:
    inertia = { distribution = "uniform", loc = -0.3, scale = 0.6 }   # inertia, damping_linear,
                                 #   damping_quadratic, weight (W and B), buoyancy (B alone), cg, cb, thrust
    [dispersions.current]        # speed_ms, direction_deg (toward, clockwise from north), down_ms
    [dispersions.sensor_noise]   # sigmas of the reported state: position_m, attitude_rad, velocity_ms, rate_rads
    [dispersions.thruster_failure]  # count (thrusters that fail), time_s (each one's failure time),
                                 #   thrusters (the indices that may fail; default all)
    [dispersions.initial_state]  # north_m, east_m, down_m, roll_deg, pitch_deg, yaw_deg
    [dispersions.can]            # drop: the fraction of received CAN frames the ESCs lose

A dispersion is a number (the same in every run) or a table naming a
``scipy.stats`` distribution and its parameters: its shape parameters by
name, ``loc`` and ``scale`` (discrete distributions: no scale). Each field
says which values make sense (a sigma >= 0, a factor > 0, ...): a
distribution whose support reaches outside is refused, so no run can draw a
value the plant refuses. Every mistake (an unknown table, key, scenario,
move, distribution or parameter, a value of the wrong type) is a
:class:`SpecError` naming the file and the key and saying what is allowed,
before any run starts.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from protocols.errors import ConfigError
from tools import robustness, scenarios

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, before the standard library took it in
    import tomli as tomllib

STREAMED = tuple(name for name in scenarios.SCENARIOS)
SCENARIO_NAMES = ("robustness",) + STREAMED


class SpecError(ConfigError):
    """A campaign spec that cannot be run: the message names the file, the key and what is allowed."""


@dataclass(frozen=True)
class Field:
    """One dispersion: how many values a run draws for it and the range they must stay in."""

    size: int | None  # None: one per thruster of the vehicle
    low: float = -math.inf
    low_open: bool = False  # low itself is not allowed
    high: float = math.inf
    high_open: bool = False
    integer: bool = False
    default: float = 0.0
    what: str = ""

    def admits(self, low: float, high: float) -> bool:
        above = low > self.low if self.low_open else low >= self.low
        below = high < self.high if self.high_open else high <= self.high
        return above and below

    def range_text(self) -> str:
        lo = f"{'>' if self.low_open else '>='} {self.low:g}" if math.isfinite(self.low) else ""
        hi = f"{'<' if self.high_open else '<='} {self.high:g}" if math.isfinite(self.high) else ""
        return " and ".join(p for p in (lo, hi) if p) or "any number"


_E: dict[str, Any] = dict(low=-1.0, low_open=True, what="relative error (factor 1 + e > 0)")
FIELDS: dict[str, dict[str, Field]] = {
    "model_error": {
        "inertia": Field(6, **_E), "damping_linear": Field(6, **_E), "damping_quadratic": Field(6, **_E),
        "weight": Field(1, **_E), "buoyancy": Field(1, **_E), "cg": Field(3, **_E), "cb": Field(3, **_E),
        "thrust": Field(None, **_E),
    },
    "current": {
        "speed_ms": Field(1, low=0.0, what="horizontal current speed, m/s"),
        "direction_deg": Field(1, what="direction it flows toward, degrees clockwise from north"),
        "down_ms": Field(1, what="vertical current, m/s (down +)"),
    },
    "sensor_noise": {
        name: Field(1, low=0.0, what="noise sigma")
        for name in ("position_m", "attitude_rad", "velocity_ms", "rate_rads")
    },
    "thruster_failure": {
        "count": Field(1, low=0.0, integer=True, what="number of thrusters that fail"),
        "time_s": Field(None, low=0.0, what="simulation time each failure happens, s"),
    },
    "initial_state": {
        name: Field(1, what=what) for name, what in (
            ("north_m", "start north, m"), ("east_m", "start east, m"), ("down_m", "start depth, m"),
            ("roll_deg", "start roll, deg"), ("pitch_deg", "start pitch, deg"), ("yaw_deg", "start heading, deg"))
    },
    "can": {"drop": Field(1, low=0.0, high=1.0, high_open=True, what="fraction of received frames lost")},
}
EXTRA_KEYS = {"thruster_failure": ("thrusters",)}  # settings of a group that are not drawn


@dataclass(frozen=True)
class Dispersion:
    """One drawn quantity: a constant, or a scipy.stats distribution with its parameters."""

    group: str
    name: str
    distribution: str | None  # None: the constant value
    parameters: tuple[tuple[str, float], ...] = ()
    value: float = 0.0

    @property
    def key(self) -> str:
        return f"{self.group}.{self.name}"

    def frozen(self):
        return getattr(stats, self.distribution)(**dict(self.parameters))

    def draw(self, rng: np.random.Generator, n: int) -> tuple[float, ...]:
        if self.distribution is None:
            return (self.value,) * n
        return tuple(float(x) for x in np.atleast_1d(self.frozen().rvs(size=n, random_state=rng)))

    def describe(self) -> str:
        if self.distribution is None:
            return f"{self.value:g}"
        return f"{self.distribution}({', '.join(f'{k}={v:g}' for k, v in self.parameters)})"


@dataclass(frozen=True)
class ScenarioSettings:
    """The [scenario] table, checked: the robustness moves and timing, or a streamed scenario's settings."""

    moves: tuple[robustness.Move, ...] = robustness.MOVES
    timing: robustness.Timing = robustness.Timing()
    duration_s: float | None = None
    depth_m: float = 3.0
    options: tuple[tuple[str, str], ...] = ()
    max_rms_position_m: float | None = None
    max_rms_attitude_deg: float | None = None


@dataclass(frozen=True)
class CampaignSpec:
    path: str
    scenario: str
    vehicle: str
    runs: int
    seed: int
    rate_hz: float
    settings: ScenarioSettings
    dispersions: tuple[Dispersion, ...]  # in FIELDS order, whatever the file's order
    failure_candidates: tuple[int, ...] | None = None  # thruster indices that may fail (None: all)

    @property
    def name(self) -> str:
        return Path(self.path).stem

    def dispersion(self, group: str, name: str) -> Dispersion | None:
        for d in self.dispersions:
            if d.group == group and d.name == name:
                return d
        return None

    def build_scenario(self) -> scenarios.Scenario:
        """The streamed scenario this spec flies (not for robustness)."""
        s = self.settings
        return scenarios.build(self.scenario, None, s.duration_s, [f"{k}={v}" for k, v in s.options])


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a spec file; SpecError naming the file and key for anything wrong."""
    path = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as ex:
        raise SpecError(f"{path}: cannot read the campaign spec: {ex.strerror or ex}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as ex:
        raise SpecError(f"{path}: not valid TOML: {ex}") from None
    return parse_spec(doc, path)


def parse_spec(doc: Mapping, path: str) -> CampaignSpec:
    def fail(key: str, what: str) -> SpecError:
        return SpecError(f"{path}: {key}: {what}")

    _only(doc, ("campaign", "scenario", "dispersions"), "", fail)
    campaign = _table(doc, "campaign", fail, required=True)
    _only(campaign, ("scenario", "vehicle", "runs", "seed", "rate_hz"), "campaign", fail)
    scenario = campaign.get("scenario")
    if scenario not in SCENARIO_NAMES:
        raise fail("campaign.scenario", f"{scenario!r} is not a scenario; choose one of {', '.join(SCENARIO_NAMES)}")
    vehicle = campaign.get("vehicle", "paper" if scenario == "paper" else "bluerov2_heavy")
    if not isinstance(vehicle, str):
        raise fail("campaign.vehicle", "must be a shipped vehicle's name or a .toml path (a string)")
    vehicle_obj = _vehicle(vehicle, fail)
    runs = _int(campaign, "runs", "campaign", fail, required=True, low=1)
    seed = _int(campaign, "seed", "campaign", fail, required=True, low=0)
    rate_hz = _number(campaign, "rate_hz", "campaign", fail, default=100.0)
    if not 1.0 <= rate_hz <= 1000.0 or 400.0 % rate_hz:
        raise fail("campaign.rate_hz", f"{rate_hz:g} Hz: must be 1..1000 Hz and divide the plant's 400 Hz physics")
    settings = _scenario_settings(_table(doc, "scenario", fail), scenario, fail)
    dispersions, candidates = _dispersions(_table(doc, "dispersions", fail), len(vehicle_obj.thrusters), fail)
    spec = CampaignSpec(path, scenario, vehicle, runs, seed, rate_hz, settings, dispersions, candidates)
    if scenario != "robustness":
        try:
            spec.build_scenario()
        except ValueError as ex:
            raise fail("scenario", str(ex)) from None
    return spec


# -- pieces ----------------------------------------------------------------------------------------------------


def _only(table: Mapping, allowed, where: str, fail) -> None:
    for key in table:
        if key not in allowed:
            name = f"{where}.{key}" if where else key
            raise fail(name, f"unknown key; {'[' + where + ']' if where else 'the top level'} allows "
                             f"{', '.join(allowed)}")


def _table(doc: Mapping, key: str, fail, *, required: bool = False) -> Mapping:
    value = doc.get(key)
    if value is None:
        if required:
            raise fail(f"[{key}]", "missing: a campaign needs it (scenario, runs and seed)")
        return {}
    if not isinstance(value, Mapping):
        raise fail(key, "must be a table")
    return value


def _number(table: Mapping, key: str, where: str, fail, *, default: float | None = None,
            required: bool = False) -> float:
    if key not in table:
        if required:
            raise fail(f"{where}.{key}", "missing")
        return default  # type: ignore[return-value]
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise fail(f"{where}.{key}", f"{value!r} is not a finite number")
    return float(value)


def _int(table: Mapping, key: str, where: str, fail, *, required: bool = False, low: int = 0) -> int:
    if key not in table:
        if required:
            raise fail(f"{where}.{key}", "missing")
        return low
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise fail(f"{where}.{key}", f"{value!r} must be a whole number >= {low}")
    return value


def _vehicle(name: str, fail):
    from uuv_autopilot.vehicles import load_vehicle

    try:
        return load_vehicle(name)
    except ConfigError as ex:
        raise fail("campaign.vehicle", str(ex)) from None


def _scenario_settings(table: Mapping, scenario: str, fail) -> ScenarioSettings:
    if scenario == "robustness":
        _only(table, ("moves", "move_s", "reach_s", "hold_s", "settle_s"), "scenario", fail)
        moves: tuple[robustness.Move, ...] = robustness.MOVES
        if "moves" in table:
            names = {m.name: m for m in robustness.MOVES}
            chosen = table["moves"]
            if not isinstance(chosen, list) or not chosen or any(n not in names for n in chosen):
                raise fail("scenario.moves", f"{chosen!r}: a list of move names from {', '.join(names)}")
            moves = tuple(names[n] for n in chosen)
        d = robustness.Timing()
        try:
            timing = robustness.Timing(*(_number(table, k, "scenario", fail, default=getattr(d, k))
                                         for k in ("move_s", "reach_s", "hold_s", "settle_s")))
        except ValueError as ex:
            raise fail("scenario", str(ex)) from None
        return ScenarioSettings(moves=moves, timing=timing)
    _only(table, ("duration_s", "depth_m", "options", "max_rms_position_m", "max_rms_attitude_deg"), "scenario", fail)
    options = table.get("options", {})
    if not isinstance(options, Mapping):
        raise fail("scenario.options", "must be a table of the scenario's options (uuv-gcs run --list)")
    duration = table.get("duration_s")
    if duration is not None:
        duration = _number(table, "duration_s", "scenario", fail)
        if duration <= 0.0:
            raise fail("scenario.duration_s", "must be > 0")
    limits = [_number(table, k, "scenario", fail) if k in table else None
              for k in ("max_rms_position_m", "max_rms_attitude_deg")]
    return ScenarioSettings(duration_s=duration, depth_m=_number(table, "depth_m", "scenario", fail, default=3.0),
                            options=tuple((str(k), str(v)) for k, v in options.items()),
                            max_rms_position_m=limits[0], max_rms_attitude_deg=limits[1])


def _dispersions(table: Mapping, n_thrusters: int, fail) -> tuple[tuple[Dispersion, ...], tuple[int, ...] | None]:
    _only(table, tuple(FIELDS), "dispersions", fail)
    out = []
    candidates = None
    for group, fields in FIELDS.items():
        given = table.get(group, {})
        if not isinstance(given, Mapping):
            raise fail(f"dispersions.{group}", "must be a table")
        _only(given, tuple(fields) + EXTRA_KEYS.get(group, ()), f"dispersions.{group}", fail)
        for name, field in fields.items():
            if name in given:
                out.append(_dispersion(given[name], group, name, field, fail))
        if group == "thruster_failure" and "thrusters" in given:
            chosen = given["thrusters"]
            if (not isinstance(chosen, list) or not chosen
                    or any(isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n_thrusters for i in chosen)):
                raise fail("dispersions.thruster_failure.thrusters",
                           f"{chosen!r}: a list of thruster indices 0..{n_thrusters - 1}")
            candidates = tuple(sorted(set(chosen)))
    return tuple(out), candidates


def _dispersion(value, group: str, name: str, field: Field, fail) -> Dispersion:
    key = f"dispersions.{group}.{name}"
    if not isinstance(value, Mapping):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise fail(key, f"{value!r}: give a number or a table {{ distribution = NAME, ... }}")
        if not field.admits(float(value), float(value)) or (field.integer and float(value) != int(value)):
            raise fail(key, f"{value!r}: a {field.what} must be {'a whole number ' if field.integer else ''}"
                            f"{field.range_text()}")
        return Dispersion(group, name, None, value=float(value))
    dist_name = value.get("distribution")
    dist = getattr(stats, dist_name, None) if isinstance(dist_name, str) else None
    if not isinstance(dist, stats.rv_continuous | stats.rv_discrete):
        raise fail(f"{key}.distribution", f"{dist_name!r} is not a scipy.stats distribution (e.g. uniform, norm, "
                                          "truncnorm, halfnorm, lognorm, randint, poisson)")
    discrete = isinstance(dist, stats.rv_discrete)
    allowed = tuple(s.strip() for s in (dist.shapes or "").split(",") if s.strip()) + (
        ("loc",) if discrete else ("loc", "scale"))
    params = []
    for k, v in value.items():
        if k == "distribution":
            continue
        if k not in allowed:
            raise fail(f"{key}.{k}", f"{dist_name} takes {', '.join(allowed)}")
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise fail(f"{key}.{k}", f"{v!r} is not a finite number")
        params.append((k, float(v)))
    missing = [s for s in allowed if s not in ("loc", "scale") and s not in dict(params)]
    if missing:
        raise fail(key, f"{dist_name} needs its shape parameter(s) {', '.join(missing)}")
    d = Dispersion(group, name, dist_name, tuple(params))
    try:
        frozen = d.frozen()
        low, high = (float(x) for x in frozen.support())
        sample = frozen.rvs(size=4, random_state=np.random.default_rng(0))
    except (ValueError, TypeError) as ex:
        raise fail(key, f"{d.describe()}: {ex}") from None
    if not np.all(np.isfinite(sample)) or math.isnan(low) or math.isnan(high):
        raise fail(key, f"{d.describe()}: these parameters are not valid for {dist_name}")
    if not field.admits(low, high):
        raise fail(key, f"{d.describe()} draws values in [{low:g}, {high:g}], but a {field.what} must be "
                        f"{field.range_text()}: bound it (uniform, truncnorm, halfnorm, ...)")
    if field.integer and not discrete:
        raise fail(key, f"{dist_name} is continuous; the {field.what} needs a whole number or a discrete "
                        "distribution (randint, poisson, binom, ...)")
    return d
