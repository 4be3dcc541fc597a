"""Three-phase brushless motor fed by PWM duties (star winding, sinusoidal back EMF).

Phase x (x = 0, 1, 2 at phi_x = x * 120 deg) with rotor electrical angle theta_e = p * A + alignment:

    e_x = k_e ω cos(theta_e - phi_x),   T = k_t Σ i_x cos(theta_e - phi_x)
    v_x = V_s (d_x - mean(d))           (floating star point)
    i_x = (v_x - e_x) / R               (no inductance) or  L di_x/dt = v_x - R i_x - e_x

Driving v_x = V sin(theta_f - phi_x) with theta_f = theta_e + 90 deg (ideal commutation) gives
T = 1.5 k_t (V - k_e ω)/R. The per-phase constants (hil.physical.MotorParams) are chosen so that with
V = κ U this is exactly Eq 2-62, T = Ch U - bh ω, with Ch and bh from Table 2.3 and Ka of Table 3.3.

The plant integrates this model in Clarke sums (the three phases reduced to two), written once in
hil/plant/equations.py (``drive``, ``static_motor``, ``inductive_motor``); the per-phase form above
is the tests' independent check (tests/plant_oracle.py).
"""

from __future__ import annotations

from hil.physical import MotorParams


class Motor:
    """The electrical constants of one motor (the model: hil/plant/equations.py)."""

    def __init__(self, p: MotorParams, alignment_rad: float) -> None:
        self.pp = p.pole_pairs
        self.align = alignment_rad  #: electrical angle at A = 0 [rad]
        self.Vs = p.supply_V  #: [V]
        self.R = p.R_phase  #: [ohm]
        self.L = p.L_phase  #: [H]
        self.kt = p.k_t_phase  #: [N m/A]
        self.ke = p.k_e_phase  #: [V s/rad]

    def theta_e(self, A: float) -> float:
        """Rotor electrical angle [rad] at shaft angle ``A`` [rad]."""
        return self.pp * A + self.align
