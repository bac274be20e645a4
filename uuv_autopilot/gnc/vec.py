"""Small fixed-size vector and matrix helpers on plain Python floats.

On 3- and 6-element quantities plain floats are an order of magnitude faster
than numpy (array creation dominates), and the controller and the plant run
this math thousands of times per second. Vectors are tuples (or lists) of
floats; matrices are tuples of row tuples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec = Sequence[float]
Mat = Sequence[Sequence[float]]
Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
# unit quaternion (eta, eps1, eps2, eps3), scalar first
Quat = tuple[float, float, float, float]


def cross3(a: Vec, b: Vec) -> tuple[float, float, float]:
    """a x b = S(a) b."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def norm3(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def skew(a: Vec) -> tuple[tuple[float, ...], ...]:
    """S(a), with S(a) b = a x b and S(a) = -S(a)^T."""
    return (
        (0.0, -a[2], a[1]),
        (a[2], 0.0, -a[0]),
        (-a[1], a[0], 0.0),
    )


def mat3_vec(m: Mat, x: Vec) -> tuple[float, float, float]:
    r0, r1, r2 = m
    return (
        r0[0] * x[0] + r0[1] * x[1] + r0[2] * x[2],
        r1[0] * x[0] + r1[1] * x[1] + r1[2] * x[2],
        r2[0] * x[0] + r2[1] * x[1] + r2[2] * x[2],
    )


def mat3_t_vec(m: Mat, x: Vec) -> tuple[float, float, float]:
    """m^T x."""
    r0, r1, r2 = m
    return (
        r0[0] * x[0] + r1[0] * x[1] + r2[0] * x[2],
        r0[1] * x[0] + r1[1] * x[1] + r2[1] * x[2],
        r0[2] * x[0] + r1[2] * x[1] + r2[2] * x[2],
    )






def mat6_vec(m: Mat, x: Vec) -> tuple[float, ...]:
    """m x for a 6x6 matrix; unrolled because it sits in every dynamics evaluation."""
    x0, x1, x2, x3, x4, x5 = x
    return tuple(
        r[0] * x0 + r[1] * x1 + r[2] * x2 + r[3] * x3 + r[4] * x4 + r[5] * x5 for r in m
    )


def dot(a: Vec, b: Vec) -> float:
    return sum(x * y for x, y in zip(a, b))


def is_finite(values: Vec) -> bool:
    return all(math.isfinite(v) for v in values)
