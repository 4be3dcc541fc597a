"""Dynamic models of the IC DDR in the lumped parameters Θ (Eq 2-64).

Inputs U are amplifier counts; angles are actuator (absolute) angles A1, A2 [rad].
C = cos(A2 - A1), S = sin(A2 - A1). Each model's inverse dynamics gives U from states:

* SC, Eq 2-65 (continuous); GD, Eq 3-3 (forward-Euler acceleration);
* VD, Eq 2-79 with errata 2; PD, Eq 4-33 with errata 14 (positions only);
* the first integrals behind MD and ED: momentum (Eq 2-77a,c), energy (Eq 2-77b,d) and the friction
  dissipation (Eq 3-6's form; errata 3).

The regressors linear in Θ of all six identifier structures are in ``master.identifiers``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


def coriolis_ratio(A0: np.ndarray, A1: np.ndarray) -> np.ndarray:
    """r = (C(k+1) - C(k)) / (ΔA1 - ΔA2) without 0/0 (errata 2): 2 sin(φ̄) sin(Δφ/2)/Δφ."""
    phi0 = A0[..., 1] - A0[..., 0]
    phi1 = A1[..., 1] - A1[..., 0]
    dphi = phi1 - phi0
    half = 0.5 * dphi
    sinc = np.where(np.abs(half) < 1e-8, 1.0 - half * half / 6.0,
                    np.sin(half) / np.where(half == 0, 1.0, half))
    return np.sin(0.5 * (phi0 + phi1)) * sinc


def inverse_vd(th: Theta, A0: np.ndarray, A1: np.ndarray, W0: np.ndarray, W1: np.ndarray,
               dt: float) -> np.ndarray:
    """Eq 2-79 (VD) as corrected in errata 2: U(k) from A(k), A(k+1), Ȧ(k), Ȧ(k+1).

    U(k) = [H(k+1) Ȧ(k+1) - H(k) Ȧ(k)]/Δt + c [-1, +1] + [Θ4 Ā1, Θ5 Ā2],
    c = ½ Θ2 (Ȧ1(k+1) Ȧ2(k) + Ȧ1(k) Ȧ2(k+1)) r.
    """
    C0 = np.cos(A0[..., 1] - A0[..., 0])
    C1 = np.cos(A1[..., 1] - A1[..., 0])
    h1 = (th.t1 * W1[..., 0] + th.t2 * C1 * W1[..., 1]) - (th.t1 * W0[..., 0] + th.t2 * C0 * W0[..., 1])
    h2 = (th.t2 * C1 * W1[..., 0] + th.t3 * W1[..., 1]) - (th.t2 * C0 * W0[..., 0] + th.t3 * W0[..., 1])
    c = 0.5 * th.t2 * (W1[..., 0] * W0[..., 1] + W0[..., 0] * W1[..., 1]) * coriolis_ratio(A0, A1)
    u1 = h1 / dt - c + th.t4 * 0.5 * (W0[..., 0] + W1[..., 0])
    u2 = h2 / dt + c + th.t5 * 0.5 * (W0[..., 1] + W1[..., 1])
    return np.stack([u1, u2], axis=-1)


def four_point_velocity(a0: np.ndarray, am1: np.ndarray, am2: np.ndarray, am3: np.ndarray,
                        dt: float) -> np.ndarray:
    """Eq 4-32: ḟ(k) = [11 f(k) - 18 f(k-1) + 9 f(k-2) - 2 f(k-3)] / (6 Δt)."""
    return (11.0 * a0 - 18.0 * am1 + 9.0 * am2 - 2.0 * am3) / (6.0 * dt)


def inverse_pd(th: Theta, Ap1: np.ndarray, A0: np.ndarray, Am1: np.ndarray, Am2: np.ndarray,
               Am3: np.ndarray, dt: float) -> np.ndarray:
    """Eq 4-33 (PD): U(k) from positions A(k+1) .. A(k-3) only.

    Errata 14: evaluating VD with velocities from the four-point formula (Eq 4-32) at k and k+1 is
    algebraically identical to Eq 4-33 (G1..G5 with G5 = +H(k)/(3Δt²), C_p, D_p of appendix A).
    """
    W1 = four_point_velocity(Ap1, A0, Am1, Am2, dt)
    W0 = four_point_velocity(A0, Am1, Am2, Am3, dt)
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
