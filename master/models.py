"""Dynamic models of the IC DDR in the lumped parameters Θ (Eq 2-64).

Inputs U are amplifier counts; angles are actuator (absolute) angles A1, A2 [rad].
C = cos(A2 - A1), S = sin(A2 - A1). Each model's inverse dynamics gives U from states:

* SC, Eq 2-65 (continuous); GD, Eq 3-3 (forward-Euler acceleration);
* VD, Eq 2-79 with errata 2; PD, Eq 4-33 with errata 14 (positions only);
* the first integrals behind MD and ED: momentum (Eq 2-77a,c), energy (Eq 2-77b,d) and the friction
  dissipation (Eq 3-6's form; errata 3).

The regressors linear in Θ of all six identifier structures are in ``master.identifiers``.

VD and PD (and r) take either arrays [..., 2] of samples or, for the control laws that evaluate
them once a sample, pairs of floats (joint 1, joint 2): the same operations in the same order, so
a pair gives bit for bit the row an array would, in a fraction of the time (no array per scalar).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np

#: Samples: an array [..., 2] (joint on the last axis) or one sample as a pair of floats.
Joints = Union[np.ndarray, Sequence[float]]  # noqa: UP007  (a runtime alias)


@dataclass(frozen=True)
class Theta:
    """Lumped parameters Θ1..Θ5 (Eq 2-64) [counts s²/rad ×3, counts s/rad ×2]."""

    t1: float
    t2: float
    t3: float
    t4: float
    t5: float

    def as_array(self) -> np.ndarray:
        return np.array([self.t1, self.t2, self.t3, self.t4, self.t5])

    def scaled(self, factor: float) -> Theta:
        return Theta(*(factor * self.as_array()))

    @classmethod
    def from_array(cls, a: np.ndarray | list[float]) -> Theta:
        return cls(*(float(x) for x in a))


#: Design data, Table 3.3 (the values the thesis simulates with). The master's model uses these;
#: the emulated plant derives its own from physical data (hil/physical.py), which may differ.
THETA_TABLE_3_3: Theta = Theta(213.0, 102.0, 99.0, 877.0, 850.0)


def inverse_sc(th: Theta, A: np.ndarray, W: np.ndarray, Acc: np.ndarray) -> np.ndarray:
    """Eq 2-65 (SC): U from position, velocity, acceleration (arrays [..., 2])."""
    d = A[..., 1] - A[..., 0]
    C, S = np.cos(d), np.sin(d)
    u1 = th.t1 * Acc[..., 0] + th.t2 * C * Acc[..., 1] - th.t2 * S * W[..., 1] ** 2 + th.t4 * W[..., 0]
    u2 = th.t2 * C * Acc[..., 0] + th.t3 * Acc[..., 1] + th.t2 * S * W[..., 0] ** 2 + th.t5 * W[..., 1]
    return np.stack([u1, u2], axis=-1)


def inverse_gd(th: Theta, A0: np.ndarray, W0: np.ndarray, W1: np.ndarray, dt: float) -> np.ndarray:
    """Eq 3-3 (GD): forward-Euler acceleration (W(k+1) - W(k))/Δt in Eq 2-65 at sample k."""
    return inverse_sc(th, A0, W0, (W1 - W0) / dt)


def _joints(X: Joints) -> tuple[Any, Any]:
    """(joint 1, joint 2) of samples: the columns of an array [..., 2], or a pair as it is."""
    return (X[..., 0], X[..., 1]) if isinstance(X, np.ndarray) else (X[0], X[1])


def _cos(x: Any) -> Any:
    return np.cos(x) if isinstance(x, np.ndarray) else math.cos(x)


def _phase_ratio(phi0: Any, phi1: Any) -> Any:
    """r of :func:`coriolis_ratio` from φ = A2 - A1 at k and k+1 [rad] (floats or arrays)."""
    half = 0.5 * (phi1 - phi0)
    if not isinstance(half, np.ndarray):
        sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-8 else math.sin(half) / half
        return math.sin(0.5 * (phi0 + phi1)) * sinc
    sinc = np.where(np.abs(half) < 1e-8, 1.0 - half * half / 6.0,
                    np.sin(half) / np.where(half == 0, 1.0, half))
    return np.sin(0.5 * (phi0 + phi1)) * sinc


def coriolis_ratio(A0: Joints, A1: Joints) -> Any:
    """r = (C(k+1) - C(k)) / (ΔA1 - ΔA2) without 0/0 (errata 2): 2 sin(φ̄) sin(Δφ/2)/Δφ."""
    a0, a1 = _joints(A0), _joints(A1)
    return _phase_ratio(a0[1] - a0[0], a1[1] - a1[0])


def inverse_vd(th: Theta, A0: Joints, A1: Joints, W0: Joints, W1: Joints, dt: float) -> Any:
    """Eq 2-79 (VD) as corrected in errata 2: U(k) [counts] from A(k), A(k+1) [rad], Ȧ(k),
    Ȧ(k+1) [rad/s]; an array [..., 2] for arrays, a pair (u1, u2) for pairs.

    U(k) = [H(k+1) Ȧ(k+1) - H(k) Ȧ(k)]/Δt + c [-1, +1] + [Θ4 Ā1, Θ5 Ā2],
    c = ½ Θ2 (Ȧ1(k+1) Ȧ2(k) + Ȧ1(k) Ȧ2(k+1)) r.
    """
    (a01, a02), (a11, a12) = _joints(A0), _joints(A1)
    (w01, w02), (w11, w12) = _joints(W0), _joints(W1)
    C0 = _cos(a02 - a01)
    C1 = _cos(a12 - a11)
    h1 = (th.t1 * w11 + th.t2 * C1 * w12) - (th.t1 * w01 + th.t2 * C0 * w02)
    h2 = (th.t2 * C1 * w11 + th.t3 * w12) - (th.t2 * C0 * w01 + th.t3 * w02)
    c = 0.5 * th.t2 * (w11 * w02 + w01 * w12) * _phase_ratio(a02 - a01, a12 - a11)
    u1 = h1 / dt - c + th.t4 * 0.5 * (w01 + w11)
    u2 = h2 / dt + c + th.t5 * 0.5 * (w02 + w12)
    if isinstance(A0, np.ndarray):
        return np.stack([u1, u2], axis=-1)
    return u1, u2


def four_point_velocity(a0: Any, am1: Any, am2: Any, am3: Any, dt: float) -> Any:
    """Eq 4-32: ḟ(k) = [11 f(k) - 18 f(k-1) + 9 f(k-2) - 2 f(k-3)] / (6 Δt) (floats or arrays)."""
    return (11.0 * a0 - 18.0 * am1 + 9.0 * am2 - 2.0 * am3) / (6.0 * dt)


def four_point_velocities(a0: Joints, am1: Joints, am2: Joints, am3: Joints, dt: float) -> Joints:
    """Eq 4-32 for both joints: an array for arrays, a pair for pairs."""
    if isinstance(a0, np.ndarray):
        return four_point_velocity(a0, am1, am2, am3, dt)
    return tuple(four_point_velocity(a0[j], am1[j], am2[j], am3[j], dt) for j in range(2))


def inverse_pd(th: Theta, Ap1: Joints, A0: Joints, Am1: Joints, Am2: Joints, Am3: Joints,
               dt: float) -> Any:
    """Eq 4-33 (PD): U(k) [counts] from positions A(k+1) .. A(k-3) [rad] only (arrays [..., 2],
    or pairs: :func:`inverse_vd`).

    Errata 14: evaluating VD with velocities from the four-point formula (Eq 4-32) at k and k+1 is
    algebraically identical to Eq 4-33 (G1..G5 with G5 = +H(k)/(3Δt²), C_p, D_p of appendix A).
    """
    W1 = four_point_velocities(Ap1, A0, Am1, Am2, dt)
    W0 = four_point_velocities(A0, Am1, Am2, Am3, dt)
    return inverse_vd(th, A0, Ap1, W0, W1, dt)


def momentum(th: Theta, A: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Eq 2-77c: generalised momentum M(k) (its difference over a sample is Δt (U1 + U2), Eq 2-77a)."""
    C = np.cos(A[..., 1] - A[..., 0])
    return np.asarray((th.t1 + th.t2 * C) * W[..., 0] + (th.t3 + th.t2 * C) * W[..., 1]
                      + th.t4 * A[..., 0] + th.t5 * A[..., 1])


def energy(th: Theta, A: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Eq 2-77d: kinetic energy E(k) in input-count units (Eq 2-77b is its balance)."""
    C = np.cos(A[..., 1] - A[..., 0])
    return np.asarray(0.5 * th.t1 * W[..., 0] ** 2 + 0.5 * th.t3 * W[..., 1] ** 2
                      + th.t2 * C * W[..., 0] * W[..., 1])


def dissipation(th: Theta, W0: np.ndarray, W1: np.ndarray, dt: float) -> np.ndarray:
    """Friction work over a sample by the mean of the squared velocities (Eq 3-6's form)."""
    return np.asarray(0.5 * dt * (th.t4 * (W0[..., 0] ** 2 + W1[..., 0] ** 2)
                                  + th.t5 * (W0[..., 1] ** 2 + W1[..., 1] ** 2)))
