"""The attitude Lyapunov functions W(eta~) of Table 1 (Fjellstad & Fossen), with W' and W''.

Symbols
=======
==========  ==================================================  ====  =====
symbol      meaning                                             unit  frame
==========  ==================================================  ====  =====
eta~        scalar part of the error quaternion q~ = conj(q_d) q  -     -
W           attitude Lyapunov function W(eta~) >= 0 (eq. 38)    -     -
W'          dW / deta~, enters nu_r2 = omega_d + 2c W' eps~     -     -
W''         d2W / deta~2, enters nu_r_dot                       -     -
p           positive integer exponent of the power rows         -     -
L           dw_limit: bound on |W'| near a singular point       -     -
==========  ==================================================  ====  =====

The rotational feedback of eq. (29)/(32) is omega~ = 2c W'(eta~) eps~, which
gives eta~_dot = -c W' |eps~|^2 (eq. 38): W' < 0 drives eta~ to +1, W' > 0 to
-1. The table's text lost its absolute-value bars; the rows here are the
corrected ones listed in DESIGN.md. sgn(0) = +1 (eq. 41) in every |eta~| row.

Four rows are singular (W and W' unbounded): -ln|eta~| and 1/|eta~|^p - 1 at
eta~ = 0, (2/(1+eta~))^p - 1 at eta~ = -1, (2/(1-eta~))^p - 1 at eta~ = +1.
There the function is continued by its tangent at the point where |W'| = L,
so W stays C1 and finite, W' is clamped to +-L, W'' = 0, and the result says
``clamped``. The continuation is itself a valid shaping function, so the
exact nu_r_dot of the clamped law stays exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple


class WKind(Enum):
    """The nine rows of Table 1, by formula."""

    ONE_MINUS_ABS = "1-|eta|"  # eq. (39): vector-quaternion feedback
    ONE_MINUS = "1-eta"
    ONE_PLUS = "1+eta"
    ONE_MINUS_ABS_POW = "1-|eta|^(p+1)"
    COS_POW = "cos^p(pi*eta/2)"
    NEG_LOG_ABS = "-ln|eta|"  # eq. (43): Rodrigues-parameter feedback
    INV_ABS_POW = "1/|eta|^p-1"
    INV_ONE_PLUS_POW = "(2/(1+eta))^p-1"
    INV_ONE_MINUS_POW = "(2/(1-eta))^p-1"

    @property
    def stable_equilibria(self) -> tuple[float, ...]:
        """Asymptotically stable equilibria in eta~ (Table 1, a.s.e.p.)."""
        return _TABLE[self][0]

    @property
    def unstable_equilibria(self) -> tuple[float, ...]:
        """Unstable equilibria in eta~ (Table 1, u.e.p.)."""
        return _TABLE[self][1]

    @property
    def singular_points(self) -> tuple[float, ...]:
        """Points where W and W' are unbounded (Table 1, s.p.)."""
        return _TABLE[self][2]


_BOTH = (-1.0, 1.0)
_TABLE = {
    WKind.ONE_MINUS_ABS: (_BOTH, (), ()),
    WKind.ONE_MINUS: ((1.0,), (-1.0,), ()),
    WKind.ONE_PLUS: ((-1.0,), (1.0,), ()),
    WKind.ONE_MINUS_ABS_POW: (_BOTH, (0.0,), ()),
    WKind.COS_POW: (_BOTH, (0.0,), ()),
    WKind.NEG_LOG_ABS: (_BOTH, (), (0.0,)),
    WKind.INV_ABS_POW: (_BOTH, (), (0.0,)),
    WKind.INV_ONE_PLUS_POW: ((1.0,), (), (-1.0,)),
    WKind.INV_ONE_MINUS_POW: ((-1.0,), (), (1.0,)),
}


class WValue(NamedTuple):
    """W, W' = dW/deta~, W'' = d2W/deta~2 at one eta~, and whether W' was clamped."""

    w: float
    dw: float
    d2w: float
    clamped: bool


_HALF_PI = 0.5 * math.pi

WEvaluator = Callable[[float], tuple[float, float, float, bool]]


def _make_evaluator(kind: WKind, p: int, limit: float) -> WEvaluator:
    """A closure eta -> (W, W', W'', clamped) with the constants of (kind, p, limit) bound."""
    if kind is WKind.ONE_MINUS_ABS:

        def f(eta):
            if eta >= 0.0:  # sgn(0) = +1, eq. (41)
                return 1.0 - eta, -1.0, 0.0, False
            return 1.0 + eta, 1.0, 0.0, False

    elif kind is WKind.ONE_MINUS:

        def f(eta):
            return 1.0 - eta, -1.0, 0.0, False

    elif kind is WKind.ONE_PLUS:

        def f(eta):
            return 1.0 + eta, 1.0, 0.0, False

    elif kind is WKind.ONE_MINUS_ABS_POW:
        p1 = p + 1

        def f(eta):
            a = abs(eta)
            sg = 1.0 if eta >= 0.0 else -1.0
            ap = a ** p
            return 1.0 - ap * a, -p1 * ap * sg, -p1 * p * a ** (p - 1), False

    elif kind is WKind.COS_POW:
        k2 = _HALF_PI * _HALF_PI * p

        def f(eta):
            x = _HALF_PI * eta
            c, s = math.cos(x), math.sin(x)
            cp1 = c ** (p - 1)
            d2 = k2 * ((p - 1) * c ** (p - 2) * s * s - cp1 * c) if p > 1 else -k2 * c
            return cp1 * c, -p * cp1 * s * _HALF_PI, d2, False

    elif kind is WKind.NEG_LOG_ABS:
        th = 1.0 / limit  # |W'| = 1/|eta| = L
        w_th = -math.log(th)

        def f(eta):
            a = abs(eta)
            if a >= th:
                return -math.log(a), -1.0 / eta, 1.0 / (eta * eta), False
            sg = 1.0 if eta >= 0.0 else -1.0
            return w_th + limit * (th - a), -limit * sg, 0.0, True

    elif kind is WKind.INV_ABS_POW:
        th = (p / limit) ** (1.0 / (p + 1))  # |W'| = p |eta|^-(p+1) = L
        w_th = th ** -p - 1.0
        pp1 = p * (p + 1)

        def f(eta):
            a = abs(eta)
            sg = 1.0 if eta >= 0.0 else -1.0
            if a >= th:
                inv = 1.0 / a
                ip = inv ** p
                return ip - 1.0, -p * ip * inv * sg, pp1 * ip * inv * inv, False
            return w_th + limit * (th - a), -limit * sg, 0.0, True

    else:  # INV_ONE_PLUS_POW or INV_ONE_MINUS_POW
        two_p = 2.0 ** p
        th = (p * two_p / limit) ** (1.0 / (p + 1))  # distance b to the singular point where |W'| = L
        w_th = (2.0 / th) ** p - 1.0
        pp1 = p * (p + 1)
        # b = 1 + eta (singular at -1, W' < 0) or b = 1 - eta (singular at +1, W' > 0)
        side = 1.0 if kind is WKind.INV_ONE_PLUS_POW else -1.0

        def f(eta):
            b = 1.0 + side * eta
            if b >= th:
                inv = 1.0 / b
                ip = (2.0 * inv) ** p
                return ip - 1.0, -side * p * ip * inv, pp1 * ip * inv * inv, False
            return w_th + limit * (th - b), -side * limit, 0.0, True

    return f


# c |W'| dt_s above this made sampled loops diverge on the singular rows (see WShape)
SAMPLED_GAIN_LIMIT = 0.5


def _max_regular_dw(kind: WKind, p: int) -> float:
    """|W'| at the stable equilibria; the clamp region must not reach them."""
    if kind is WKind.NEG_LOG_ABS:
        return 1.0
    if kind is WKind.INV_ABS_POW:
        return float(p)
    if kind in (WKind.INV_ONE_PLUS_POW, WKind.INV_ONE_MINUS_POW):
        return 0.5 * p
    return 0.0


@dataclass(frozen=True)
class WShape:
    """One W of Table 1 with its exponent p and the |W'| limit used near singular points.

    ``dw_limit`` only matters for the four singular rows; it must exceed |W'|
    at the stable equilibria (1 for -ln|eta~|, p for 1/|eta~|^p - 1, p/2 for
    the last two rows) so that clamping acts only near the singular point.
    It also bounds the attitude gain 2c|W'|, which a sampled controller must
    keep well below its rate: with c dw_limit dt_s above about 0.5 the loop
    can diverge on the singular rows (measured, c = 1, K_d = I, ideal
    actuation: the paper's vehicle at dt_s = 0.1 s and the BlueROV2 Heavy at
    0.05 s with the default 20 fail from some starts; at 0.5 none did).
    """

    kind: WKind = WKind.ONE_MINUS_ABS
    p: int = 1
    dw_limit: float = 20.0
    _f: WEvaluator = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.kind, WKind):
            raise ValueError(f"kind must be a WKind member, e.g. WKind.ONE_MINUS_ABS, not {self.kind!r}")
        if isinstance(self.p, bool) or not isinstance(self.p, int) or self.p < 1:
            raise ValueError(f"p must be a positive integer (Table 1), got {self.p!r}")
        if not (isinstance(self.dw_limit, (int, float)) and math.isfinite(self.dw_limit)):
            raise ValueError(f"dw_limit must be a finite number, got {self.dw_limit!r}")
        floor = _max_regular_dw(self.kind, self.p)
        if not self.dw_limit > floor:
            raise ValueError(
                f"dw_limit {self.dw_limit} for W = {self.kind.value} with p = {self.p} must exceed "
                f"{floor}, the |W'| at its stable equilibria; otherwise clamping would reach them"
            )
        object.__setattr__(self, "_f", _make_evaluator(self.kind, self.p, float(self.dw_limit)))

    def for_sample_time(self, *, c: float, dt_s: float) -> WShape:
        """This W with dw_limit lowered, if needed, so that c dw_limit dt_s <= SAMPLED_GAIN_LIMIT.

        Only the singular rows have a dw_limit to lower; raises ValueError when
        even the smallest admissible dw_limit (just above |W'| at the stable
        equilibria) is too large for this c and sample time.
        """
        if not self.kind.singular_points:
            return self
        limit = SAMPLED_GAIN_LIMIT / (c * dt_s)
        if self.dw_limit <= limit:
            return self
        floor = _max_regular_dw(self.kind, self.p)
        if not limit > floor:
            raise ValueError(
                f"W = {self.kind.value} with p = {self.p} has |W'| = {floor:g} at its stable equilibria, "
                f"too steep for c = {c:g} at dt_s = {dt_s:g} s (needs c |W'| dt_s <= {SAMPLED_GAIN_LIMIT}): "
                f"lower c or p, raise the control rate, or choose a W without singular points"
            )
        return WShape(self.kind, self.p, limit)

    def evaluate(self, eta: float) -> WValue:
        """W, W', W'' at eta~ (clamped to [-1, 1] against rounding), never inf or NaN."""
        return WValue(*self._f(max(-1.0, min(1.0, eta))))

    @property
    def evaluator(self) -> WEvaluator:
        """The bare eta -> (W, W', W'', clamped) function for hot loops (eta must be in [-1, 1])."""
        return self._f
