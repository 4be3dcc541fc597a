"""Control laws of chapters 4 and 5 that the master runs each sample.

* FDC with model VD (Eqs 4-22..4-28, gains Eq 4-27, errata 11);
* FDC with model PD (Eqs 4-34..4-37 / Eq 5-2, gains by errata 12).

Each law is an object with ``demand(...)`` returning U(k) [counts, 2 joints]; the same objects are
used over CAN and in the simulation studies.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from master.models import Theta, four_point_velocity, inverse_pd, inverse_vd


def fdc_vd_gains(pole: float) -> tuple[float, float]:
    """Eq 4-27 for a double pole z0: Kp = ½(1 - z0)², Kv = Kp - z0² (errata 11)."""
    kp = 0.5 * (1 - pole) ** 2
    return kp, kp - pole * pole


def pd_gains(pole: float, n: int = 4) -> np.ndarray:
    """Gains K0..K(n-1) so that z^n + K0 z^(n-1) + ... = (z - p)^n (errata 12; Eq 5-2 has n = 4)."""
    coeffs = np.poly([pole] * n)
    return np.asarray(coeffs[1:])


class FdcVd:
    """Full dynamic compensation with model VD (Eq 4-28): needs A(k) and Ȧ(k)."""

    name = "fdc-vd"

    def __init__(self, theta: Theta, dt: float, pole: float = 0.778) -> None:
        self.theta = theta
        self.dt = dt
        self.kp, self.kv = fdc_vd_gains(pole)

    def demand(self, A: np.ndarray, W: np.ndarray, Ad: np.ndarray, Wd: np.ndarray,
               Ad_next: np.ndarray, Wd_next: np.ndarray) -> np.ndarray:
        """U(k) from the state at k and the desired states at k and k+1 (arrays of 2)."""
        E = Ad - A
        Edot = Wd - W
        w_star = Wd_next + self.kv * Edot + (2.0 / self.dt) * self.kp * E  # Eq 4-22
        # Eq 4-28: R = H[Ad(k+1)], S = -H[A(k)]Ȧ(k) + C[A(k), Ad(k+1), Ȧ(k), Ȧd(k+1)] + D[...]
        th = self.theta
        base = inverse_vd(th, A, Ad_next, W, Wd_next, self.dt)
        C1 = math.cos(Ad_next[1] - Ad_next[0])
        H1 = np.array([[th.t1, th.t2 * C1], [th.t2 * C1, th.t3]])
        return np.asarray(base + H1 @ (w_star - Wd_next) / self.dt)


class FdcPd:
    """Full dynamic compensation with model PD (Eq 5-2 + Eq 4-35): positions only."""

    name = "fdc-pd"

    def __init__(self, theta: Theta, dt: float, pole: float = 0.6, n_gains: int = 4) -> None:
        self.theta = theta
        self.dt = dt
        self.gains = pd_gains(pole, n_gains)
        self.reset()

    def reset(self, A0: np.ndarray | None = None) -> None:
        a = np.zeros(2) if A0 is None else np.asarray(A0, dtype=float)
        self.A_hist: deque[np.ndarray] = deque([a.copy() for _ in range(4)], maxlen=4)  # k..k-3
        self.E_hist: deque[np.ndarray] = deque([np.zeros(2) for _ in range(4)], maxlen=4)

    def demand(self, A: np.ndarray, Ad: np.ndarray, Ad_next: np.ndarray) -> np.ndarray:
        """U(k) from the measured A(k), desired A_d(k) and A_d(k+1)."""
        self.A_hist.appendleft(np.asarray(A, dtype=float))
        self.E_hist.appendleft(np.asarray(Ad, dtype=float) - A)
        a_star = np.asarray(Ad_next, dtype=float).copy()
        for k, e in zip(self.gains, self.E_hist):
            a_star = a_star + k * e  # Eq 5-2
        h = self.A_hist
        return np.asarray(inverse_pd(self.theta, a_star, h[0], h[1], h[2], h[3], self.dt))


def velocity_from_positions(hist: deque[np.ndarray], dt: float) -> np.ndarray:
    """Four-point velocity (Eq 4-32) of the newest sample in a k, k-1, k-2, k-3 history."""
    return np.asarray(four_point_velocity(hist[0], hist[1], hist[2], hist[3], dt))
