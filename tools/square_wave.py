"""The target signals of the paper's section 4 study, which its reference filters smooth.

The filters themselves are :mod:`uuv_autopilot.gnc.reference_position` (the
third-order position filter) and :mod:`uuv_autopilot.gnc.reference_attitude`
(the paper's angle-axis generator).

Section 4: x_d is a third-order filtered square wave between 0 and 5 m with
a period of 20 s; alpha_d a third-order filtered square wave between 0 and
2 pi/3 rad, period 20 s, about n_d = [1 1 1]/sqrt(3). The paper does not say
on which level the wave starts nor along which axis x moves. Here the wave
is high during the first half of each period (so the first cycle moves from
t = 0) and the position steps along all three NED axes at once (x_d is a
vector: direction (1, 1, 1)); both are arguments.

Symbols
=======
=========  ====================================  =====  =====
symbol     meaning                               unit   frame
=========  ====================================  =====  =====
t_s        time since the start of the run       s      -
x_t        square-wave position target           m      NED
alpha_t    square-wave angle target about n_d    rad    -
n_d        the paper's rotation axis [1 1 1]/√3  -      NED
=========  ====================================  =====  =====
"""

from __future__ import annotations

import math
from collections.abc import Sequence

PAPER_PERIOD_S = 20.0
PAPER_POSITION_HIGH_M = 5.0
PAPER_ANGLE_HIGH_RAD = 2.0 * math.pi / 3.0
PAPER_AXIS = (1.0 / math.sqrt(3.0),) * 3


def square_wave(t_s: float, *, low: float, high: float, period_s: float, high_first: bool = True) -> float:
    """high for the first half of every period and low for the second (or the other way round).

    Periodic for all t_s, negative times included; each half period is
    closed on the left, so the value switches exactly at k period_s / 2.
    """
    if not math.isfinite(period_s) or period_s <= 0.0:
        raise ValueError(f"period_s must be a finite number > 0, got {period_s!r}")
    if not math.isfinite(t_s):
        raise ValueError(f"t_s must be finite, got {t_s!r}")
    first_half = (t_s % period_s) < 0.5 * period_s
    return high if first_half == high_first else low


def paper_position_target_m(
    t_s: float,
    *,
    direction: Sequence[float] = (1.0, 1.0, 1.0),
    high_m: float = PAPER_POSITION_HIGH_M,
    period_s: float = PAPER_PERIOD_S,
    high_first: bool = True,
) -> tuple[float, float, float]:
    """Section 4's position target: a 0 <-> high_m square wave along direction (NED)."""
    s = square_wave(t_s, low=0.0, high=high_m, period_s=period_s, high_first=high_first)
    return (s * direction[0], s * direction[1], s * direction[2])


def paper_angle_target_rad(
    t_s: float,
    *,
    high_rad: float = PAPER_ANGLE_HIGH_RAD,
    period_s: float = PAPER_PERIOD_S,
    high_first: bool = True,
) -> float:
    """Section 4's angle target about PAPER_AXIS: a 0 <-> 2 pi/3 square wave."""
    return square_wave(t_s, low=0.0, high=high_rad, period_s=period_s, high_first=high_first)
