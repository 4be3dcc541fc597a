"""The parallel-drive arm's parameters in actuator angles, Eq 2-53 (+ rotor inertia).

    [P1+Jr1   P2 C ] [Ä1]   [T1 - P4 Ȧ1 + P2 S Ȧ2²]
    [P2 C   P3+Jr2 ] [Ä2] = [T2 - P5 Ȧ2 - P2 S Ȧ1²],   C = cos(A2 - A1), S = sin(A2 - A1)

With the motor law T = Ch U - bh Ȧ (Eq 2-62) and dividing by Ch this is Eq 2-65. The equation is
written once, in hil/plant/equations.py (``arm_rates``, with the hard stops and Coulomb friction).
"""

from __future__ import annotations

import math

from hil.physical import RigParams


class Arm:
    """The arm's mass matrix and friction constants, and its kinetic energy."""

    def __init__(self, p: RigParams) -> None:
        a = p.arm
        self.M11 = a.P1 + a.J_r1  #: [kg m²]
        self.M22 = a.P3 + a.J_r2  #: [kg m²]
        self.P2 = a.P2  #: [kg m²]
        self.P4 = a.P4  #: [N m s/rad]
        self.P5 = a.P5  #: [N m s/rad]
        self.Tc1 = a.Tc1  #: Coulomb friction, shoulder [N m]
        self.Tc2 = a.Tc2  #: Coulomb friction, elbow [N m]
        self.w0 = a.coulomb_w0_rad_s  #: its smoothing velocity [rad/s]

    def kinetic_energy(self, A1: float, A2: float, W1: float, W2: float) -> float:
        """½ Ȧᵀ M Ȧ [J]."""
        C = math.cos(A2 - A1)
        return 0.5 * self.M11 * W1 * W1 + 0.5 * self.M22 * W2 * W2 + self.P2 * C * W1 * W2
