"""Vehicle definitions: the TOML file format, its loader and validator.

A vehicle file holds everything the autopilot and the plant need to know
about one vehicle: rigid-body and added mass, damping, hydrostatics, hull
height and the thrusters (geometry, thrust curve, rotor lag, electrical
model). Two are shipped as package data (``uuv_autopilot/vehicles``):
``paper`` (Fjellstad & Fossen, section 4) and ``bluerov2_heavy`` (von Benzon
et al. 2022). ``load_vehicle("paper")`` loads a shipped one,
``load_vehicle("path/to/my.toml")`` any file in this format.

Symbols
=======
=========  ===================================================  =============  =====
symbol     meaning                                              unit           frame
=========  ===================================================  =============  =====
m          mass                                                 kg             -
I_o        rigid-body inertia tensor about the body origin      kg m^2         body
r_g, r_b   centre of gravity, centre of buoyancy                m              body
S(a)       skew-symmetric matrix, S(a) b = a x b                -              -
M_RB       rigid-body mass matrix (Fossen), 6x6                 kg, kg m^2     body
M_A        added mass matrix, 6x6, symmetric                    kg, kg m^2     body
M          M_RB + M_A, symmetric positive definite              kg, kg m^2     body
W, B       weight m g, buoyancy rho g V                         N              -
r_i, d_i   position and unit thrust direction of thruster i     m, -           body
=========  ===================================================  =============  =====

M_RB = [[m I_3, -m S(r_g)], [m S(r_g), I_o]]   (Fossen 2011, eq. 3.44)

Body frame FRD (x forward, y right, z down), origin at the reference point
all positions are measured from. nu = [u v w p q r], tau = [X Y Z K M N].

File format
===========

TOML, SI units, every key with a unit suffix where it has a single unit.
Every table and key below is checked: a missing key, an unknown key (typo
protection at every level, with a "did you mean" hint), a wrong type or
length, NaN or infinity, a negative damping, an M that is not symmetric
positive definite, a thrust curve that is not monotonic or does not cover
[-1, 1], duplicate thruster names or ESC indices raise ``ConfigError`` with
the file, the field (``thruster[3].direction``; arrays count from 0) and what
would be right. A TOML syntax error is reported with its line and column.

``[vehicle]``
    ``name`` (identifier: letters, digits, ``_ - .``), ``description``,
    ``source`` (free text: where the numbers come from; required, non-empty).

``[mass]``
    ``mass_kg`` (> 0);
    ``inertia_kgm2``: about the body origin (I_o), either the three principal
    moments ``[Ixx, Iyy, Izz]`` or a symmetric positive-definite 3x3 matrix;
    ``r_g_m``: centre of gravity ``[x, y, z]``.

``[added_mass]``
    Exactly one of ``diagonal`` (six values ``[X_udot, Y_vdot, Z_wdot,
    K_pdot, M_qdot, N_rdot]`` entered as positive numbers, i.e. the diagonal
    of M_A = -diag of Fossen's hydrodynamic derivatives) or ``matrix`` (a
    symmetric 6x6 M_A, rows of six). Units kg (rows 1-3) and kg m^2 (4-6).

``[hydrostatics]``
    Exactly one of ``displaced_volume_m3`` (B = rho g V) or ``buoyancy_n``;
    ``r_b_m``: centre of buoyancy; ``water_density_kgm3`` (> 0);
    ``gravity_ms2`` (> 0). W = m g.

``[damping]``
    ``linear``: six values >= 0, D_lin = diag(linear) in N s/m (1-3) and
    N m s/rad (4-6); ``quadratic``: six values >= 0,
    D_quad = diag(quadratic_i |nu_i|) in N s^2/m^2 and N m s^2/rad^2.

``[hull]``
    ``height_m`` (> 0): vertical extent of the hull, used by the plant to
    let buoyancy fall off as the hull leaves the water at the surface.

``[thruster_model.<model>]`` (one table per thruster type, shared by name)
    ``description``; ``time_constant_s`` (> 0): first-order lag of thrust
    behind the static curve; ``supply_voltage_v``: the ESC supply voltage the
    curve and electrical model are for; ``max_rpm``: rotor speed at full
    thrust (either direction); ``max_current_a``, ``max_reverse_current_a``:
    ESC input current at u = +1 and u = -1; ``current_exponent``: current =
    max_current * (thrust / max_thrust) ** current_exponent on each side.
    Rotor speed follows thrust ~ rpm^2 (bollard condition):
    rpm = +-max_rpm * sqrt(|thrust| / max_thrust of that side).

``[thruster_model.<model>.curve]``
    ``deadband``: |u| <= deadband gives zero thrust; ``points``: array of
    ``[u, thrust_n]`` sorted by u from ``[-1.0, <reverse thrust, < 0>]`` to
    ``[1.0, <forward thrust, > 0>]``, including ``[-deadband, 0.0]`` and
    ``[deadband, 0.0]``; thrust strictly increasing outside the deadband.
    Linear interpolation between points (see ``uuv_autopilot.gnc.thruster_curve``).
    u is the normalised ESC command; RawCommand = round(u * 8191).

``[[thruster]]`` (one table per thruster, 1 to 20 of them)
    ``name`` (identifier, unique); ``esc_index``: 0..19, unique, the index of
    this thruster's value in uavcan.equipment.esc.RawCommand; ``model``: the
    name of a ``[thruster_model.<model>]``; ``position_m``: ``[x, y, z]`` in
    the body frame; ``direction``: unit vector of the thrust a positive
    command produces, body frame (normalised if its length is within 1e-3 of
    1, an error otherwise).

``[adaptation]`` (optional; defaults in ``uuv_autopilot.gnc.tuning.AdaptationBounds``)
    How far the adaptive law's estimate theta^ may leave this file's model
    (projection): ``inertia_range`` ``[low, high]`` times the nominal
    (0 < low <= 1 <= high, default ``[0.5, 2.0]``); ``damping_range`` times
    the nominal, or the mean of the same kind of axes where the nominal is 0
    (default ``[0.0, 4.0]``); ``net_weight_fraction``: |W - B| within this
    fraction of W around the nominal (default 0.1); ``moment_arm_m``: the
    moment arm W r_g - B r_b within W times this of the nominal (default
    0.02); ``disturbance_fraction``: the disturbance within this fraction
    of what the thrusters make on its axis (default 0.5).

``[parameters]`` (optional)
    Defaults of the autopilot's parameters for this vehicle, ``NAME = value``
    (e.g. ``UUV_KD_X = 40.0``), over the ones the autopilot derives from the
    model and the thrusters (``uuv_autopilot.settings``). Names and ranges
    are checked by the autopilot when it starts.

``[sensors]`` (optional)
    The vehicle's sensors and its site; documented in
    ``uuv_autopilot.vehicles.sensors``, which parses it. Absent: the defaults there.

Minimal example::

    [vehicle]
    name = "cube"
    description = "a test cube"
    source = "made up"

    [mass]
    mass_kg = 10.0
    inertia_kgm2 = [0.2, 0.2, 0.2]
    r_g_m = [0.0, 0.0, 0.0]

    [added_mass]
    diagonal = [2.0, 2.0, 2.0, 0.02, 0.02, 0.02]

    [hydrostatics]
    buoyancy_n = 98.1
    r_b_m = [0.0, 0.0, -0.01]
    water_density_kgm3 = 1000.0
    gravity_ms2 = 9.81

    [damping]
    linear = [5.0, 5.0, 5.0, 0.1, 0.1, 0.1]
    quadratic = [20.0, 20.0, 20.0, 0.5, 0.5, 0.5]

    [hull]
    height_m = 0.2

    [thruster_model.small]
    description = "generic"
    time_constant_s = 0.1
    supply_voltage_v = 16.0
    max_rpm = 3000.0
    max_current_a = 10.0
    max_reverse_current_a = 10.0
    current_exponent = 1.5

    [thruster_model.small.curve]
    deadband = 0.05
    points = [[-1.0, -20.0], [-0.05, 0.0], [0.05, 0.0], [1.0, 25.0]]

    [[thruster]]
    name = "main"
    esc_index = 0
    model = "small"
    position_m = [-0.2, 0.0, 0.0]
    direction = [1.0, 0.0, 0.0]
"""

from __future__ import annotations

import difflib
import math
import os
import re
import sys
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from importlib import resources
from pathlib import Path
from typing import Any

from protocols.errors import ConfigError
from uuv_autopilot.gnc.thruster_curve import ThrustCurve
from uuv_autopilot.gnc.tuning import AdaptationBounds
from uuv_autopilot.gnc.vec import Vec3, skew
from uuv_autopilot.vehicles.sensors import SensorSuite, parse_sensors

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10 (requires-python): tomllib is tomli, taken into the standard library in 3.11
    import tomli as tomllib

Matrix = tuple[tuple[float, ...], ...]

#: uavcan.equipment.esc.RawCommand carries at most 20 commands.
MAX_THRUSTERS = 20
#: A direction whose length is this close to 1 is normalised; otherwise it is an error.
DIRECTION_NORM_TOLERANCE = 1e-3
#: Tolerance of the symmetry checks on M_A and I_o, relative to max(1, largest entry).
SYMMETRY_TOLERANCE = 1e-9

_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_AXES6 = "[surge, sway, heave, roll, pitch, yaw]"


@dataclass(frozen=True)
class Thruster:
    """One thruster: geometry, static curve, rotor lag and electrical model.

    The electrical model serves the plant's ESC Status (rpm, current, voltage):
    rpm from thrust ~ rpm^2 (bollard), current as a power law of thrust.
    """

    name: str
    esc_index: int
    position_m: Vec3
    direction: Vec3
    curve: ThrustCurve
    time_constant_s: float
    model: str
    supply_voltage_v: float
    max_rpm: float
    max_current_a: float
    max_reverse_current_a: float
    current_exponent: float

    def __post_init__(self) -> None:
        norm = math.sqrt(sum(c * c for c in self.direction))
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(
                f"thruster {self.name!r}: direction {self.direction} has length {norm}; expected a unit vector"
            )
        if not self.time_constant_s > 0.0:
            raise ValueError(f"thruster {self.name!r}: time_constant_s = {self.time_constant_s}; expected > 0")

    @property
    def max_forward_n(self) -> float:
        """Thrust at full forward command u = +1 (N, > 0)."""
        return self.curve.max_forward_n

    @property
    def max_reverse_n(self) -> float:
        """Magnitude of the thrust at full reverse command u = -1 (N, > 0)."""
        return self.curve.max_reverse_n

    @property
    def wrench_per_newton(self) -> tuple[float, float, float, float, float, float]:
        """[d; r x d]: the body wrench tau of 1 N of this thruster's thrust (a column of the effectiveness matrix)."""
        (x, y, z), (dx, dy, dz) = self.position_m, self.direction
        return (dx, dy, dz, y * dz - z * dy, z * dx - x * dz, x * dy - y * dx)

    def rpm_from_thrust(self, thrust_n: float) -> float:
        """Signed rotor speed (rev/min) producing thrust_n; thrust ~ rpm^2, clamped to the curve's range."""
        if thrust_n >= 0.0:
            return self.max_rpm * math.sqrt(min(thrust_n / self.curve.max_forward_n, 1.0))
        return -self.max_rpm * math.sqrt(min(-thrust_n / self.curve.max_reverse_n, 1.0))

    def current_a_from_thrust(self, thrust_n: float) -> float:
        """ESC input current (A, >= 0) while producing thrust_n at supply_voltage_v."""
        if thrust_n >= 0.0:
            frac = min(thrust_n / self.curve.max_forward_n, 1.0)
            return self.max_current_a * frac**self.current_exponent
        frac = min(-thrust_n / self.curve.max_reverse_n, 1.0)
        return self.max_reverse_current_a * frac**self.current_exponent


@dataclass(frozen=True)
class Vehicle:
    """A validated vehicle definition (see the module docstring for the file format)."""

    name: str
    description: str
    mass_kg: float
    mass_matrix: Matrix  # 6x6 total M = M_RB + M_A, symmetric positive definite, about the body origin
    linear_damping: tuple[float, ...]  # 6 values >= 0, D_lin = diag(...)
    quadratic_damping: tuple[float, ...]  # 6 values >= 0, D_quad = diag(... * |nu_i|)
    weight_n: float  # W = m g
    buoyancy_n: float  # B = rho g volume
    r_g_m: Vec3
    r_b_m: Vec3
    thrusters: tuple[Thruster, ...]
    hull_height_m: float
    water_density_kgm3: float
    gravity_ms2: float
    source: str
    # Beyond the shared interface: the split of M and where the file came from
    # (None / "<constructed>" for a Vehicle built in code rather than loaded).
    rigid_body_mass_matrix: Matrix | None = None  # M_RB
    added_mass_matrix: Matrix | None = None  # M_A
    origin: str = "<constructed>"
    adaptation_bounds: AdaptationBounds = AdaptationBounds()
    parameters: tuple[tuple[str, float], ...] = ()  # [parameters]: (NAME, value), in file order
    # [sensors]; the defaults when the file has none
    sensors: SensorSuite = dataclass_field(default_factory=SensorSuite)

    @property
    def displaced_volume_m3(self) -> float:
        """V = B / (rho g)."""
        return self.buoyancy_n / (self.water_density_kgm3 * self.gravity_ms2)

    @property
    def inertia_kgm2(self) -> Matrix:
        """I_o, the rigid-body inertia about the body origin (lower right block of M_RB)."""
        if self.rigid_body_mass_matrix is None:
            raise ValueError(f"vehicle {self.name!r} was built without rigid_body_mass_matrix; I_o is unknown")
        return tuple(tuple(row[3:]) for row in self.rigid_body_mass_matrix[3:])

    def thruster(self, name: str) -> Thruster:
        """The thruster called name (ValueError if there is none)."""
        for t in self.thrusters:
            if t.name == name:
                return t
        raise ValueError(f"vehicle {self.name!r} has no thruster {name!r}; it has {[t.name for t in self.thrusters]}")


def rigid_body_mass_matrix(mass_kg: float, inertia_kgm2: Matrix, r_g_m: Vec3) -> Matrix:
    """M_RB = [[m I_3, -m S(r_g)], [m S(r_g), I_o]] about the body origin (Fossen 2011, eq. 3.44)."""
    m = mass_kg
    s = skew(r_g_m)
    rows = []
    for i in range(3):
        rows.append(tuple([m if i == j else 0.0 for j in range(3)] + [-m * s[i][j] for j in range(3)]))
    for i in range(3):
        rows.append(tuple([m * s[i][j] for j in range(3)] + [float(inertia_kgm2[i][j]) for j in range(3)]))
    return tuple(rows)


def shipped_vehicles() -> tuple[str, ...]:
    """Names of the vehicle files shipped with the package, sorted."""
    folder = resources.files("uuv_autopilot.vehicles")
    return tuple(sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml")))


def vehicles_epilog(program: str, example: str) -> str:
    """The --help epilog of a program that takes --vehicle: the shipped names and an example (for a parser with
    formatter_class=argparse.RawDescriptionHelpFormatter: the lines are kept)."""
    return (f"vehicles: {', '.join(shipped_vehicles())}, or the path of a .toml vehicle file\n"
            f"  (the format is documented in uuv_autopilot/vehicles/loader.py)\n"
            f"example:\n  {program} {example}")


def load_vehicle(name_or_path: str | os.PathLike[str]) -> Vehicle:
    """Load and validate a vehicle: a shipped name ('paper', 'bluerov2_heavy') or a path to a .toml file.

    Raises ConfigError for a missing file, an unknown name or an invalid definition.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ValueError(f"load_vehicle: expected a vehicle name or a path, got {type(name_or_path).__name__}")
    if isinstance(name_or_path, str) and name_or_path in shipped_vehicles():
        resource = resources.files("uuv_autopilot.vehicles").joinpath(f"{name_or_path}.toml")
        return parse_vehicle(resource.read_text(encoding="utf-8"), origin=str(resource))
    path = Path(name_or_path)
    looks_like_path = not isinstance(name_or_path, str) or path.suffix == ".toml" or len(path.parts) > 1
    if not looks_like_path:
        raise ConfigError(
            f"unknown vehicle {str(name_or_path)!r}; expected one of the shipped vehicles "
            f"{', '.join(shipped_vehicles())} or a path to a .toml file"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as ex:
        raise ConfigError(
            f"{path}: cannot read the vehicle file ({ex.strerror or ex}); expected a readable .toml file "
            f"or one of the shipped vehicles {', '.join(shipped_vehicles())}"
        ) from ex
    except UnicodeDecodeError as ex:
        raise ConfigError(f"{path}: is not UTF-8 text ({ex.reason}); expected a TOML file") from ex
    return parse_vehicle(text, origin=str(path))


def parse_vehicle(text: str, *, origin: str = "<string>") -> Vehicle:
    """Validate the TOML text of a vehicle file; origin names the file in error messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as ex:
        raise ConfigError(f"{origin}: TOML syntax error: {ex}; expected valid TOML (https://toml.io)") from ex
    return _Parser(origin).vehicle(doc)


# ----------------------------------------------------------------------------- validation


def _asymmetry(a: Matrix) -> tuple[int, int] | None:
    scale = max((abs(x) for row in a for x in row), default=0.0)
    n = len(a)
    for i in range(n):
        for j in range(i + 1, n):
            if abs(a[i][j] - a[j][i]) > SYMMETRY_TOLERANCE * max(scale, 1.0):
                return (i, j)
    return None


def _first_non_positive_pivot(a: Matrix) -> int | None:
    """Index of the first Cholesky pivot <= 0 (a leading minor that is not positive), or None."""
    n = len(a)
    low = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = a[i][j] - sum(low[i][k] * low[j][k] for k in range(j))
            if i == j:
                if not s > 0.0:
                    return i
                low[i][i] = math.sqrt(s)
            else:
                low[i][j] = s / low[j][j]
    return None


class _Parser:
    """Walks the TOML document; every error names origin and the dotted field path."""

    def __init__(self, origin: str) -> None:
        self.origin = origin

    def fail(self, field: str, problem: str) -> ConfigError:
        return ConfigError(f"{self.origin}: {field}: {problem}")

    # -- structure

    def table(self, parent: dict[str, Any], key: str, path: str, keys: tuple[str, ...]) -> dict[str, Any]:
        """parent[key] as a table whose keys all belong to keys (missing ones are caught by the getters)."""
        field = f"{path}.{key}" if path else key
        if key not in parent:
            raise self.fail(field, f"missing table; expected a [{field}] table with keys {', '.join(keys)}")
        value = parent[key]
        if not isinstance(value, dict):
            raise self.fail(field, f"is {_kind(value)}; expected a table [{field}]")
        self.no_unknown(value, field, keys)
        return value

    def no_unknown(self, value: dict[str, Any], field: str, keys: tuple[str, ...]) -> None:
        for k in value:
            if k not in keys:
                hint = difflib.get_close_matches(k, keys, n=1)
                did = f"did you mean {hint[0]!r}? " if hint else ""
                where = f"{field}.{k}" if field else k
                raise self.fail(where, f"unknown key; {did}expected one of {', '.join(keys)}")

    def get(self, t: dict[str, Any], key: str, path: str, what: str) -> Any:
        if key not in t:
            raise self.fail(f"{path}.{key}", f"missing key; expected {key} = <{what}> in [{path}]")
        return t[key]

    # -- values

    def string(self, t: dict[str, Any], key: str, path: str, *, identifier: bool = False) -> str:
        what = "an identifier (letters, digits, _ - .)" if identifier else "a non-empty string"
        value = self.get(t, key, path, what)
        if not isinstance(value, str):
            raise self.fail(f"{path}.{key}", f"is {_kind(value)}; expected {what}")
        if not value.strip() or (identifier and not _NAME_RE.match(value)):
            raise self.fail(f"{path}.{key}", f"is {value!r}; expected {what}")
        return value

    def number(self, value: Any, field: str, what: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"is {_kind(value)}; expected a number ({what})")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(field, f"is {value!r}; expected a finite number ({what})")
        return x

    def scalar(self, t: dict[str, Any], key: str, path: str, *, minimum: float | None = None, strict: bool = True,
               what: str) -> float:
        x = self.number(self.get(t, key, path, what), f"{path}.{key}", what)
        if minimum is not None and (x <= minimum if strict else x < minimum):
            bound = f"> {minimum:g}" if strict else f">= {minimum:g}"
            raise self.fail(f"{path}.{key}", f"is {x:g}; expected {bound} ({what})")
        return x

    def vector(self, value: Any, field: str, n: int, what: str) -> tuple[float, ...]:
        if not isinstance(value, list):
            raise self.fail(field, f"is {_kind(value)}; expected an array of {n} numbers {what}")
        if len(value) != n:
            count = f"{len(value)} value" + ("" if len(value) == 1 else "s")
            raise self.fail(field, f"has {count}; expected {n} numbers {what}")
        return tuple(self.number(v, f"{field}[{i}]", f"element {i} of {what}") for i, v in enumerate(value))

    def vector3(self, value: Any, field: str, what: str) -> Vec3:
        x, y, z = self.vector(value, field, 3, what)
        return (x, y, z)

    def matrix(self, value: Any, field: str, n: int, what: str) -> Matrix:
        if not isinstance(value, list) or len(value) != n:
            length = f"{len(value)} rows" if isinstance(value, list) else _kind(value)
            raise self.fail(field, f"is {length}; expected a {n}x{n} matrix (an array of {n} rows of {n} numbers) "
                                   f"{what}")
        return tuple(
            self.vector(row, f"{field}[{i}]", n, f"(row {i} of the {n}x{n} {what})") for i, row in enumerate(value)
        )

    def symmetric(self, a: Matrix, field: str, what: str) -> None:
        bad = _asymmetry(a)
        if bad is not None:
            i, j = bad
            raise self.fail(field, f"is not symmetric: [{i}][{j}] = {a[i][j]:g} but [{j}][{i}] = {a[j][i]:g}; "
                                   f"expected a symmetric {what}")

    # -- sections

    def vehicle(self, doc: dict[str, Any]) -> Vehicle:
        self.no_unknown(doc, "", ("vehicle", "mass", "added_mass", "hydrostatics", "damping", "hull",
                                  "thruster_model", "thruster", "adaptation", "parameters", "sensors"))
        meta = self.table(doc, "vehicle", "", ("name", "description", "source"))
        name = self.string(meta, "name", "vehicle", identifier=True)
        description = self.string(meta, "description", "vehicle")
        source = self.string(meta, "source", "vehicle")

        mass = self.table(doc, "mass", "", ("mass_kg", "inertia_kgm2", "r_g_m"))
        m = self.scalar(mass, "mass_kg", "mass", minimum=0.0, what="the vehicle's mass in kg")
        inertia = self.inertia(self.get(mass, "inertia_kgm2", "mass", "[Ixx, Iyy, Izz] or a 3x3 matrix"))
        r_g = self.vector3(self.get(mass, "r_g_m", "mass", "[x, y, z] in m"), "mass.r_g_m",
                           "[x, y, z] (centre of gravity, m, body frame FRD)")
        m_rb = rigid_body_mass_matrix(m, inertia, r_g)

        m_a = self.added_mass(self.table(doc, "added_mass", "", ("diagonal", "matrix")))
        total = tuple(tuple(m_rb[i][j] + m_a[i][j] for j in range(6)) for i in range(6))
        pivot = _first_non_positive_pivot(total)
        if pivot is not None:
            raise self.fail("M (= M_RB from [mass] + M_A from [added_mass])",
                            f"is not positive definite (leading {pivot + 1}x{pivot + 1} minor <= 0); expected a "
                            "symmetric positive-definite total mass matrix: check mass_kg, inertia_kgm2, r_g_m "
                            "and the added mass")

        hydro = self.table(doc, "hydrostatics", "", ("displaced_volume_m3", "buoyancy_n", "r_b_m",
                                                      "water_density_kgm3", "gravity_ms2"))
        rho = self.scalar(hydro, "water_density_kgm3", "hydrostatics", minimum=0.0,
                          what="water density in kg/m^3, e.g. 1000 fresh, 1025 sea")
        g = self.scalar(hydro, "gravity_ms2", "hydrostatics", minimum=0.0, what="gravity in m/s^2, e.g. 9.81")
        has_v, has_b = "displaced_volume_m3" in hydro, "buoyancy_n" in hydro
        if has_v == has_b:
            state = "both are given" if has_v else "neither is given"
            raise self.fail("hydrostatics", f"{state}; expected exactly one of displaced_volume_m3 or buoyancy_n")
        if has_v:
            volume = self.scalar(hydro, "displaced_volume_m3", "hydrostatics", minimum=0.0,
                                 what="displaced volume in m^3")
            # (rho V) g, like m g for the weight, so that a file with rho V = m is exactly neutral
            buoyancy = rho * volume * g
        else:
            buoyancy = self.scalar(hydro, "buoyancy_n", "hydrostatics", minimum=0.0, what="buoyancy force in N")
        r_b = self.vector3(self.get(hydro, "r_b_m", "hydrostatics", "[x, y, z] in m"), "hydrostatics.r_b_m",
                           "[x, y, z] (centre of buoyancy, m, body frame FRD)")

        damping = self.table(doc, "damping", "", ("linear", "quadratic"))
        lin = self.damping(damping, "linear", "N s/m and N m s/rad")
        quad = self.damping(damping, "quadratic", "N s^2/m^2 and N m s^2/rad^2")

        hull = self.table(doc, "hull", "", ("height_m",))
        height = self.scalar(hull, "height_m", "hull", minimum=0.0, what="hull height in m")

        models = self.thruster_models(doc)
        thrusters = self.thrusters(doc, models)
        sensors = parse_sensors(doc.get("sensors"), self)

        return Vehicle(
            name=name, description=description, mass_kg=m, mass_matrix=total, linear_damping=lin,
            quadratic_damping=quad, weight_n=m * g, buoyancy_n=buoyancy, r_g_m=r_g, r_b_m=r_b,
            thrusters=thrusters, hull_height_m=height, water_density_kgm3=rho, gravity_ms2=g, source=source,
            rigid_body_mass_matrix=m_rb, added_mass_matrix=m_a, origin=self.origin, sensors=sensors,
            adaptation_bounds=self.adaptation(doc), parameters=self.parameters(doc),
        )

    def adaptation(self, doc: dict[str, Any]) -> AdaptationBounds:
        keys = ("inertia_range", "damping_range", "net_weight_fraction", "moment_arm_m", "disturbance_fraction")
        if "adaptation" not in doc:
            return AdaptationBounds()
        t = self.table(doc, "adaptation", "", keys)
        values: dict[str, Any] = {}
        for key in ("inertia_range", "damping_range"):
            if key in t:
                values[key] = self.vector(t[key], f"adaptation.{key}", 2, "[low, high] factors of the nominal")
        for key in ("net_weight_fraction", "moment_arm_m", "disturbance_fraction"):
            if key in t:
                values[key] = self.number(t[key], f"adaptation.{key}", "a number >= 0")
        try:
            return AdaptationBounds(**values)
        except ValueError as ex:
            raise self.fail("adaptation", str(ex)) from None

    def parameters(self, doc: dict[str, Any]) -> tuple[tuple[str, float], ...]:
        if "parameters" not in doc:
            return ()
        t = doc["parameters"]
        if not isinstance(t, dict):
            raise self.fail("parameters", f"is {_kind(t)}; expected a table of NAME = value")
        out = []
        for name, value in t.items():
            if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
                raise self.fail(f"parameters.{name}", "is not a parameter name (A-Z, 0-9, _, at most 16 characters)")
            out.append((name, self.number(value, f"parameters.{name}", "a number")))
        return tuple(out)

    def inertia(self, value: Any) -> Matrix:
        field = "mass.inertia_kgm2"
        if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
            inertia = self.matrix(value, field, 3, "inertia about the body origin, kg m^2")
            self.symmetric(inertia, field, "3x3 inertia tensor")
        else:
            diag = self.vector(value, field, 3, "[Ixx, Iyy, Izz] in kg m^2 (or a 3x3 matrix)")
            inertia = tuple(tuple(diag[i] if i == j else 0.0 for j in range(3)) for i in range(3))
        pivot = _first_non_positive_pivot(inertia)
        if pivot is not None:
            raise self.fail(field, "is not positive definite; expected positive principal moments of inertia in kg m^2")
        return inertia

    def added_mass(self, t: dict[str, Any]) -> Matrix:
        if ("diagonal" in t) == ("matrix" in t):
            state = "both are given" if "diagonal" in t else "neither is given"
            raise self.fail("added_mass", f"{state}; expected exactly one of diagonal (6 values) or matrix (6x6)")
        if "diagonal" in t:
            diag = self.vector(t["diagonal"], "added_mass.diagonal", 6, f"{_AXES6} in kg and kg m^2")
            m_a = tuple(tuple(diag[i] if i == j else 0.0 for j in range(6)) for i in range(6))
            field = "added_mass.diagonal"
        else:
            field = "added_mass.matrix"
            m_a = self.matrix(t["matrix"], field, 6, "added mass M_A in kg and kg m^2")
            self.symmetric(m_a, field, "6x6 added mass matrix")
        for i in range(6):
            if m_a[i][i] < 0.0:
                raise self.fail(f"{field}[{i}]" if field.endswith("diagonal") else f"{field}[{i}][{i}]",
                                f"is {m_a[i][i]:g}; expected >= 0: enter the added mass as a positive number "
                                "(M_A = -X_udot etc., Fossen's sign convention)")
        return m_a

    def damping(self, t: dict[str, Any], key: str, units: str) -> tuple[float, ...]:
        field = f"damping.{key}"
        values = self.vector(self.get(t, key, "damping", f"6 numbers {_AXES6}"), field, 6, f"{_AXES6} in {units}")
        for i, v in enumerate(values):
            if v < 0.0:
                raise self.fail(f"{field}[{i}]", f"is {v:g}; expected >= 0 (damping coefficients are entered as "
                                                 "positive numbers: D = -X_u etc.)")
        return values

    def thruster_models(self, doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
        if "thruster_model" not in doc:
            raise self.fail("thruster_model", "missing table; expected at least one [thruster_model.<model>] table")
        models = doc["thruster_model"]
        if not isinstance(models, dict) or not models:
            raise self.fail("thruster_model", f"is {_kind(models)}; expected [thruster_model.<model>] tables")
        out = {}
        keys = ("description", "time_constant_s", "supply_voltage_v", "max_rpm", "max_current_a",
                "max_reverse_current_a", "current_exponent", "curve")
        for model_name, t in models.items():
            path = f"thruster_model.{model_name}"
            if not isinstance(t, dict):
                raise self.fail(path, f"is {_kind(t)}; expected a table [{path}]")
            if not _NAME_RE.match(model_name):
                raise self.fail(path, "has an invalid name; expected an identifier (letters, digits, _ - .)")
            self.no_unknown(t, path, keys)
            curve_t = self.table(t, "curve", path, ("deadband", "points"))
            out[model_name] = {
                "time_constant_s": self.scalar(t, "time_constant_s", path, minimum=0.0,
                                               what="first-order thrust lag in s, e.g. 0.1"),
                "supply_voltage_v": self.scalar(t, "supply_voltage_v", path, minimum=0.0, what="ESC supply in V"),
                "max_rpm": self.scalar(t, "max_rpm", path, minimum=0.0, what="rotor rev/min at full thrust"),
                "max_current_a": self.scalar(t, "max_current_a", path, minimum=0.0, what="ESC current in A at u = +1"),
                "max_reverse_current_a": self.scalar(t, "max_reverse_current_a", path, minimum=0.0,
                                                     what="ESC current in A at u = -1"),
                "current_exponent": self.scalar(t, "current_exponent", path, minimum=0.0,
                                                what="exponent of current ~ thrust^k, e.g. 1.5"),
                "curve": self.curve(curve_t, f"{path}.curve"),
            }
            self.string(t, "description", path)
        return out

    def curve(self, t: dict[str, Any], path: str) -> ThrustCurve:
        deadband = self.scalar(t, "deadband", path, minimum=0.0, strict=False, what="deadband in [0, 1) of u")
        raw = self.get(t, "points", path, "an array of [u, thrust_n] pairs")
        if not isinstance(raw, list):
            raise self.fail(f"{path}.points", f"is {_kind(raw)}; expected an array of [u, thrust_n] pairs")
        points = tuple(self.vector(p, f"{path}.points[{i}]", 2, "[u, thrust_n]") for i, p in enumerate(raw))
        try:
            return ThrustCurve(points=points, deadband=deadband)
        except ValueError as ex:
            raise self.fail(path, str(ex)) from ex

    def thrusters(self, doc: dict[str, Any], models: dict[str, dict[str, Any]]) -> tuple[Thruster, ...]:
        raw = doc.get("thruster")
        if not isinstance(raw, list) or not raw or not all(isinstance(t, dict) for t in raw):
            got = "missing" if raw is None else f"is {_kind(raw)}"
            raise self.fail("thruster", f"{got}; expected 1 to {MAX_THRUSTERS} [[thruster]] tables")
        if len(raw) > MAX_THRUSTERS:
            raise self.fail("thruster", f"has {len(raw)} thrusters; expected at most {MAX_THRUSTERS} "
                                        "(uavcan.equipment.esc.RawCommand carries 20 commands)")
        out: list[Thruster] = []
        names: dict[str, int] = {}
        escs: dict[int, int] = {}
        for i, t in enumerate(raw):
            path = f"thruster[{i}]"
            self.no_unknown(t, path, ("name", "esc_index", "model", "position_m", "direction"))
            name = self.string(t, "name", path, identifier=True)
            if name in names:
                raise self.fail(f"{path}.name", f"{name!r} is already the name of thruster[{names[name]}]; "
                                                "expected unique names")
            names[name] = i
            esc = self.get(t, "esc_index", path, f"an integer 0..{MAX_THRUSTERS - 1}")
            if isinstance(esc, bool) or not isinstance(esc, int) or not 0 <= esc < MAX_THRUSTERS:
                raise self.fail(f"{path}.esc_index", f"is {esc!r}; expected an integer 0..{MAX_THRUSTERS - 1} "
                                                     "(index into uavcan.equipment.esc.RawCommand)")
            if esc in escs:
                raise self.fail(f"{path}.esc_index", f"{esc} is already used by thruster[{escs[esc]}]; "
                                                     "expected unique ESC indices")
            escs[esc] = i
            model = self.string(t, "model", path, identifier=True)
            if model not in models:
                raise self.fail(f"{path}.model", f"{model!r} is not defined; expected one of the "
                                                 f"[thruster_model.<model>] tables: {', '.join(models)}")
            position = self.vector3(self.get(t, "position_m", path, "[x, y, z] in m"), f"{path}.position_m",
                                    "[x, y, z] (m, body frame FRD)")
            direction = self.direction(self.get(t, "direction", path, "a unit vector [x, y, z]"), f"{path}.direction")
            out.append(Thruster(name=name, esc_index=esc, position_m=position, direction=direction,
                                model=model, **models[model]))
        return tuple(out)

    def direction(self, value: Any, field: str) -> Vec3:
        d = self.vector3(value, field, "[x, y, z] (unit vector of positive thrust, body frame FRD)")
        norm = math.sqrt(sum(c * c for c in d))
        if abs(norm - 1.0) > DIRECTION_NORM_TOLERANCE:
            raise self.fail(field, f"has length {norm:.6g}; expected a unit vector (length 1 within "
                                   f"{DIRECTION_NORM_TOLERANCE:g}), e.g. [0.70710678, -0.70710678, 0.0]")
        return (d[0] / norm, d[1] / norm, d[2] / norm)


def _kind(value: Any) -> str:
    """How a TOML value reads in an error message."""
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return f"an array of {len(value)} values"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__
