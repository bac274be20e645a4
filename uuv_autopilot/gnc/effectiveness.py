"""Thruster geometry: the 6 x n effectiveness matrix B with tau = B f.

Only geometry lives here; how a demanded tau is turned into thrusts within
limits is :mod:`uuv_autopilot.gnc.allocation` (PX4 keeps the two apart as well).

Symbols
=======
=======  =====================================================  =====  =====
symbol   meaning                                                unit   frame
=======  =====================================================  =====  =====
r_i      position of thruster i relative to the body origin     m      body
d_i      unit direction of positive thrust of thruster i        -      body
f_i      thrust of thruster i along d_i (negative = reverse)    N      -
B        effectiveness matrix, column i = [d_i ; r_i x d_i]     -, m   body
tau      [X Y Z K M N] = B f, the wrench about the body origin  N, N m body
=======  =====================================================  =====  =====

Thruster i pushes with force f_i d_i at r_i, so it adds f_i d_i to [X Y Z] and
r_i x (f_i d_i) to [K M N]; summing over thrusters gives tau = B f, the
generalised force of the model M nu_dot + C nu + D nu + g = tau (eq. 9).
Matrices are tuples of row tuples of plain floats (see uuv_autopilot.gnc.vec).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from uuv_autopilot.gnc.vec import Vec, cross3, is_finite, norm3

Matrix = tuple[tuple[float, ...], ...]

# a direction shorter than this is a typo, not a thruster
_MIN_DIRECTION_NORM = 1e-9


def _vector3(value: Vec, what: str) -> tuple[float, float, float]:
    if len(value) != 3:
        raise ValueError(f"{what} must have 3 components (x, y, z in the FRD body frame), got {len(value)}")
    vec = (float(value[0]), float(value[1]), float(value[2]))
    if not is_finite(vec):
        raise ValueError(f"{what} must be finite, got {vec}")
    return vec


def effectiveness_matrix(positions_m: Sequence[Vec], directions: Sequence[Vec]) -> Matrix:
    """B (6 rows, one column per thruster) from thruster positions and directions; tau = B f (eq. 9).

    Directions need not be unit length: each is normalised, because thrust
    f_i is measured along d_i. A zero direction raises ValueError.
    """
    if len(positions_m) != len(directions):
        raise ValueError(
            f"need one direction per thruster position: got {len(positions_m)} positions "
            f"and {len(directions)} directions"
        )
    if not positions_m:
        raise ValueError("need at least one thruster to build an effectiveness matrix")
    columns = []
    for i, (position, direction) in enumerate(zip(positions_m, directions)):
        r = _vector3(position, f"position_m of thruster {i}")
        d = _vector3(direction, f"direction of thruster {i}")
        length = norm3(d)
        if length < _MIN_DIRECTION_NORM:
            raise ValueError(f"direction of thruster {i} is zero ({d}); give the axis along which it pushes")
        d = (d[0] / length, d[1] / length, d[2] / length)
        columns.append(d + cross3(r, d))
    return tuple(tuple(col[row] for col in columns) for row in range(6))


def wrench(b: Sequence[Sequence[float]], thrust_n: Sequence[float]) -> tuple[float, ...]:
    """tau = B f: the wrench [X Y Z K M N] that thrusts f produce through B."""
    if any(len(row) != len(thrust_n) for row in b):
        raise ValueError(f"B has {len(b[0])} columns but {len(thrust_n)} thrusts were given")
    return tuple(math.fsum(bij * fj for bij, fj in zip(row, thrust_n)) for row in b)
