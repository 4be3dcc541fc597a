"""Design of the axis-local independent-joint controller, Eq 5-4, by pole placement.

Decoupled joint model (section 4.3, Eq 4-7 without coupling): Θ_i Ä + Θ_f Ȧ = U with Θ_i = Θ1 or Θ3
[counts s²/rad] and Θ_f = Θ4 or Θ5 [counts s/rad]. Its zero-order-hold discretisation at period T:

    G(z) = (n1 z + n0) / ((z - 1)(z - p)),  p = exp(-T/τ), τ = Θ_i/Θ_f   [counts/count]

Controller (Eq 5-4): C(z) = (a1 z² + a2 z + a3) / (z (z - b1)). The closed loop has degree 4, and
the four coefficients (b1, a1, a2, a3) place its four poles exactly (one 4x4 linear solve):

* a triple pole at exp(-2π f_n T): critically damped at the bandwidth rule's natural frequency
  (section 4.3: at most half the first structural resonance of 16 Hz, so f_n = 8 Hz);
* one pole at the origin (the fastest possible, and it keeps the gain at high frequency low).

Why not faster poles: the resolver's low 3 bits are noise (chapter 5), and at 1.5 kHz any fast pole
pair multiplies that noise into the demand by 10^4 or more (a design with a fast pole pair at 200 Hz
chattered between the ±26000 limits). This design's gain at the Nyquist frequency is a few hundred
counts per count. There is no integral action (b1 < 1): the arm is horizontal and its friction
viscous, so no steady input is needed at rest and none is lost to a steady error.

Units: E in RDC counts and U in demand counts.
"""

from __future__ import annotations

import math

import numpy as np

#: RDC counts per radian.
COUNTS_PER_RAD: float = 65536 / (2 * math.pi)


def joint_model(theta_inertia: float, theta_friction: float, rate_hz: float
                ) -> tuple[float, float, float]:
    """(p, n1, n0) of the ZOH model G(z) = (n1 z + n0)/((z - 1)(z - p)) [counts/count]."""
    if theta_inertia <= 0 or theta_friction <= 0:
        raise ValueError("theta_inertia and theta_friction must be positive")
    T = 1.0 / rate_hz
    tau = theta_inertia / theta_friction
    p = math.exp(-T / tau)
    n1 = (T - tau * (1 - p)) / theta_friction * COUNTS_PER_RAD
    n0 = (tau * (1 - p) - p * T) / theta_friction * COUNTS_PER_RAD
    return p, n1, n0


def place_axis_ij(theta_inertia: float, theta_friction: float, rate_hz: float,
                  poles: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """(b1, a1, a2, a3) of Eq 5-4 placing the closed loop's four poles at ``poles``."""
    p, n1, n0 = joint_model(theta_inertia, theta_friction, rate_hz)
    d = np.real(np.poly(poles))  # [1, d3, d2, d1, d0]
    # z(z - b1)(z - 1)(z - p) + (n1 z + n0)(a1 z² + a2 z + a3), unknowns (b1, a1, a2, a3):
    # z³: -(1 + p) - b1 + n1 a1          z²: p + b1 (1 + p) + n1 a2 + n0 a1
    # z¹: -b1 p + n1 a3 + n0 a2          z⁰: n0 a3
    M = np.array([
        [-1.0, n1, 0.0, 0.0],
        [1.0 + p, n0, n1, 0.0],
        [-p, 0.0, n0, n1],
        [0.0, 0.0, 0.0, n0],
    ])
    rhs = np.array([d[1] + 1.0 + p, d[2] - p, d[3], d[4]])
    b1, a1, a2, a3 = np.linalg.solve(M, rhs)
    return float(b1), float(a1), float(a2), float(a3)


def design_axis_ij(theta_inertia: float, theta_friction: float, rate_hz: float = 1500.0,
                   natural_hz: float = 8.0) -> tuple[float, float, float, float]:
    """Eq 5-4 coefficients: triple pole at ``natural_hz`` (critically damped) and one at z = 0."""
    zs = math.exp(-2 * math.pi * natural_hz / rate_hz)
    return place_axis_ij(theta_inertia, theta_friction, rate_hz, (zs, zs, zs, 0.0))


def closed_loop_poles(coeffs: tuple[float, float, float, float], theta_inertia: float,
                      theta_friction: float, rate_hz: float = 1500.0) -> np.ndarray:
    """Poles of the loop that ``coeffs`` close around the decoupled joint model (for checking)."""
    b1, a1, a2, a3 = coeffs
    p, n1, n0 = joint_model(theta_inertia, theta_friction, rate_hz)
    den = np.polymul([1.0, -b1, 0.0], np.polymul([1.0, -1.0], [1.0, -p]))
    return np.roots(np.polyadd(den, np.polymul([n1, n0], [a1, a2, a3])))


def nyquist_gain(coeffs: tuple[float, float, float, float]) -> float:
    """|C(-1)|: how much resolver noise at the Nyquist frequency reaches the demand [counts/count]."""
    b1, a1, a2, a3 = coeffs
    return abs((a1 - a2 + a3) / (1.0 + b1))
