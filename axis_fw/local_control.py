"""Axis-local motion: the cycloid (Eq 5-3) and the independent-joint controller (Eq 5-4).

Both run in the Application slot, once per 16-slice cycle (1.5 kHz). Positions are RDC counts
(multi-turn, unwrapped); the controller output is a voltage demand in counts.

Each equation is one plain function (:func:`cycloid`, :func:`ij_demand`): the classes below hold
their state for the Python tasks, and the compiled quiet slices (``axis_fw.quiet_cycle``, through
``axis_fw.motion.profile_step``) call the same functions compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class IjCoefficients:
    """Coefficients of Eq 5-4: U(k) = b1 U(k-1) + a1 E(k) + a2 E(k-1) + a3 E(k-2).

    E in counts, U in demand counts. The defaults are ``master.ij_design.design_axis_ij`` for the
    design data of Table 3.3 at 1.5 kHz (critically damped triple pole at 8 Hz, one at the origin);
    ``tests/test_ij_design.py`` checks that they match. The master normally writes its own.
    """

    b1: float
    a1: float
    a2: float
    a3: float


def cycloid(start: float, delta: float, duration_s: float, t_s: float) -> float:
    """Eq 5-3: A_d(t) = A_0 + delta [t/t_f - sin(2 pi t/t_f) / (2 pi)], held at A_0 before t = 0
    and at A_0 + delta from t_f on [counts]."""
    if t_s <= 0.0:
        return start
    if t_s >= duration_s:
        return start + delta
    x = t_s / duration_s
    return start + delta * (x - math.sin(2.0 * math.pi * x) / (2.0 * math.pi))


def ij_demand(b1: float, a1: float, a2: float, a3: float, u_prev: float, e: float, e1: float,
              e2: float) -> float:
    """Eq 5-4: U(k) = b1 U(k-1) + a1 E(k) + a2 E(k-1) + a3 E(k-2) [demand counts]."""
    return b1 * u_prev + a1 * e + a2 * e1 + a3 * e2


class Cycloid:
    """Eq 5-3: A_d(t) = A_0 + delta [t/t_f - sin(2 pi t/t_f) / (2 pi)], t in [0, t_f]."""

    def __init__(self, start: float, target: float, duration_s: float) -> None:
        self.start = start
        self.delta = target - start
        self.duration_s = duration_s

    def position(self, t_s: float) -> float:
        """:func:`cycloid` at ``t_s`` [counts]."""
        return cycloid(self.start, self.delta, self.duration_s, t_s)


class IjController:
    """Eq 5-4 with anti-windup: the U(k-1) it remembers is the demand after limits."""

    def __init__(self, coeffs: IjCoefficients) -> None:
        self.coeffs = coeffs
        self.reset()

    def reset(self) -> None:
        self.u_prev = 0.0
        self.e1 = 0.0
        self.e2 = 0.0

    def update(self, error_counts: float) -> float:
        """:func:`ij_demand` on this error, remembered as E(k-1) for the next step."""
        c = self.coeffs
        u = ij_demand(c.b1, c.a1, c.a2, c.a3, self.u_prev, error_counts, self.e1, self.e2)
        self.e2 = self.e1
        self.e1 = error_counts
        return u

    def applied(self, u_applied: float) -> None:
        """Tell the controller which demand was actually applied (after limits)."""
        self.u_prev = u_applied
