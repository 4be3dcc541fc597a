"""The six identifier structures of chapter 3 (Table 3.2, plus PD of Eq 4-33): regressions that are
linear in Θ, y = Ψ Θ, built from sampled inputs and states.

Every structure takes :class:`Samples` (positions A, velocities W, accelerations Acc, inputs U, the
sample period) and returns ``(y, Psi)``; multi-row structures stack the two joints' rows sample by
sample, so :attr:`Regression.groups` tells the recursive estimator which rows belong together.

* SC (Eq 3-1): the continuous model Eq 2-65 at each sample; needs accelerations.
* GD (Eq 3-3): Eq 2-65 with the forward-Euler acceleration (W(k+1) - W(k))/Δt.
* MD (Eq 3-5): generalised momentum difference; exact for inputs held over the sample.
* ED (Eq 3-6): energy difference; friction dissipation by the mean of the squared velocities
  (Eq 3-6's form; errata 3 says 2-77e's square-of-mean form is equally good: this one is used).
* VD (Eq 2-79, errata 2): the velocity-dependent discrete model.
* PD (Eq 4-33, errata 14): VD with velocities from the four-point formula (Eq 4-32); positions only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from master.models import coriolis_ratio, four_point_velocity


@dataclass(frozen=True)
class Samples:
    """Sampled data: arrays of shape (N, 2) [rad, rad/s, rad/s², counts]; dt [s].

    ``U[k]`` is the input held over [k, k+1]; ``Acc[k]`` the acceleration just after t_k.
    ``W`` and ``Acc`` may be None for position-only data (structure PD).
    """

    A: np.ndarray
    U: np.ndarray
    dt: float
    W: np.ndarray | None = None
    Acc: np.ndarray | None = None


@dataclass(frozen=True)
class Regression:
    y: np.ndarray  #: observations (M,)
    Psi: np.ndarray  #: regressors (M, 5)
    groups: int  #: rows per sample (1 for MD/ED, 2 otherwise)


def _need(x: np.ndarray | None, what: str, name: str) -> np.ndarray:
    if x is None:
        raise ValueError(f"structure {name} needs {what}")
    return x


def _stack2(r1: np.ndarray, r2: np.ndarray, y1: np.ndarray, y2: np.ndarray) -> Regression:
    Psi = np.empty((2 * len(y1), 5))
    Psi[0::2] = r1
    Psi[1::2] = r2
    y = np.empty(2 * len(y1))
    y[0::2] = y1
    y[1::2] = y2
    return Regression(y, Psi, 2)


def _sc_rows(A: np.ndarray, W: np.ndarray, Acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = A[:, 1] - A[:, 0]
    C, S = np.cos(d), np.sin(d)
    z = np.zeros(len(A))
    r1 = np.stack([Acc[:, 0], C * Acc[:, 1] - S * W[:, 1] ** 2, z, W[:, 0], z], axis=1)
    r2 = np.stack([z, C * Acc[:, 0] + S * W[:, 0] ** 2, Acc[:, 1], z, W[:, 1]], axis=1)
    return r1, r2


def sc(s: Samples) -> Regression:
    """Eq 3-1."""
    W, Acc = _need(s.W, "velocities", "SC"), _need(s.Acc, "accelerations", "SC")
    r1, r2 = _sc_rows(s.A, W, Acc)
    return _stack2(r1, r2, s.U[:, 0], s.U[:, 1])


def gd(s: Samples) -> Regression:
    """Eq 3-3: acceleration by forward Euler, other terms at sample k."""
    W = _need(s.W, "velocities", "GD")
    acc = (W[1:] - W[:-1]) / s.dt
    r1, r2 = _sc_rows(s.A[:-1], W[:-1], acc)
    n = len(acc)
    return _stack2(r1, r2, s.U[:n, 0], s.U[:n, 1])


def md(s: Samples, horizon: int = 1) -> Regression:
    """Eq 3-5: Δt (U1 + U2) = Θ1 ΔW1 + Θ2 Δ[C (W1 + W2)] + Θ3 ΔW2 + Θ4 ΔA1 + Θ5 ΔA2.

    ``horizon`` m > 1 takes the differences over m samples (k to k+m, sliding) and sums the inputs
    between: the momentum balance is exact over any interval, and with noisy or filtered states the
    signal grows with m while the noise of the end points does not (docs/reproduction.md).
    """
    A, W = s.A, _need(s.W, "velocities", "MD")
    m = _horizon(horizon, len(A))
    C = np.cos(A[:, 1] - A[:, 0])
    mom = C * (W[:, 0] + W[:, 1])
    n = len(A) - 1
    cu = np.concatenate([[0.0], np.cumsum(s.U[:n, 0] + s.U[:n, 1])])
    k = np.arange(0, n - m + 1)
    Psi = np.stack([W[k + m, 0] - W[k, 0], mom[k + m] - mom[k], W[k + m, 1] - W[k, 1],
                    A[k + m, 0] - A[k, 0], A[k + m, 1] - A[k, 1]], axis=1)
    return Regression(s.dt * (cu[k + m] - cu[k]), Psi, 1)


def ed(s: Samples, horizon: int = 1) -> Regression:
    """Eq 3-6: U1 ΔA1 + U2 ΔA2 = ΔE(Θ1..Θ3) + Θ4,5 (W²(k+1) + W²(k)) Δt/2.

    ``horizon`` m > 1: the energy balance from k to k+m (work and dissipation summed over the m
    samples between), as for :func:`md`.
    """
    A, W = s.A, _need(s.W, "velocities", "ED")
    m = _horizon(horizon, len(A))
    C = np.cos(A[:, 1] - A[:, 0])
    w2 = W**2
    e12 = C * W[:, 0] * W[:, 1]
    dA = A[1:] - A[:-1]
    n = len(dA)
    work = np.concatenate([[0.0], np.cumsum(s.U[:n, 0] * dA[:, 0] + s.U[:n, 1] * dA[:, 1])])
    d4 = np.concatenate([[0.0], np.cumsum(0.5 * s.dt * (w2[1:, 0] + w2[:-1, 0]))])
    d5 = np.concatenate([[0.0], np.cumsum(0.5 * s.dt * (w2[1:, 1] + w2[:-1, 1]))])
    k = np.arange(0, n - m + 1)
    Psi = np.stack([0.5 * (w2[k + m, 0] - w2[k, 0]), e12[k + m] - e12[k],
                    0.5 * (w2[k + m, 1] - w2[k, 1]), d4[k + m] - d4[k], d5[k + m] - d5[k]], axis=1)
    return Regression(work[k + m] - work[k], Psi, 1)


def _horizon(m: int, n: int) -> int:
    if not 1 <= m < n - 5:
        raise ValueError(f"horizon must be 1 <= m < {n - 5} samples, got {m}")
    return m


def vd_rows(A0: np.ndarray, A1: np.ndarray, W0: np.ndarray, W1: np.ndarray, dt: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Regressor rows of Eq 2-79 (errata 2) for sample pairs (k, k+1)."""
    C0 = np.cos(A0[:, 1] - A0[:, 0])
    C1 = np.cos(A1[:, 1] - A1[:, 0])
    r = coriolis_ratio(A0, A1)
    cor = 0.5 * (W1[:, 0] * W0[:, 1] + W0[:, 0] * W1[:, 1]) * r
    z = np.zeros(len(A0))
    row1 = np.stack([(W1[:, 0] - W0[:, 0]) / dt, (C1 * W1[:, 1] - C0 * W0[:, 1]) / dt - cor, z,
                     0.5 * (W0[:, 0] + W1[:, 0]), z], axis=1)
    row2 = np.stack([z, (C1 * W1[:, 0] - C0 * W0[:, 0]) / dt + cor, (W1[:, 1] - W0[:, 1]) / dt,
                     z, 0.5 * (W0[:, 1] + W1[:, 1])], axis=1)
    return row1, row2


def vd(s: Samples) -> Regression:
    """Eq 2-79 with the corrected Coriolis term (errata 2)."""
    A, W = s.A, _need(s.W, "velocities", "VD")
    r1, r2 = vd_rows(A[:-1], A[1:], W[:-1], W[1:], s.dt)
    n = len(A) - 1
    return _stack2(r1, r2, s.U[:n, 0], s.U[:n, 1])


def pd(s: Samples) -> Regression:
    """Eq 4-33: positions only; samples k = 3 .. N-2 (four-point velocities at k and k+1)."""
    A = s.A
    W = four_point_velocity(A[3:], A[2:-1], A[1:-2], A[:-3], s.dt)  # W[j] is at sample j + 3
    r1, r2 = vd_rows(A[3:-1], A[4:], W[:-1], W[1:], s.dt)
    k = np.arange(3, len(A) - 1)
    return _stack2(r1, r2, s.U[k, 0], s.U[k, 1])


STRUCTURES: dict[str, Callable[[Samples], Regression]] = {
    "MD": md, "ED": ed, "SC": sc, "GD": gd, "VD": vd, "PD": pd,
}
