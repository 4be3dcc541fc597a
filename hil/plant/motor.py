"""Three-phase brushless motor fed by PWM duties (star winding, sinusoidal back EMF).

Phase x (x = 0, 1, 2 at phi_x = x * 120 deg) with rotor electrical angle theta_e = p * A + alignment:

    e_x = k_e ω cos(theta_e - phi_x),   T = k_t Σ i_x cos(theta_e - phi_x)
    v_x = V_s (d_x - mean(d))           (floating star point)
    i_x = (v_x - e_x) / R               (no inductance) or  L di_x/dt = v_x - R i_x - e_x

Driving v_x = V sin(theta_f - phi_x) with theta_f = theta_e + 90 deg (ideal commutation) gives
T = 1.5 k_t (V - k_e ω)/R. The per-phase constants (hil.physical.MotorParams) are chosen so that with
V = κ U this is exactly Eq 2-62, T = Ch U - bh ω, with Ch and bh from Table 2.3 and Ka of Table 3.3.
"""

from __future__ import annotations

import math

from hil.physical import MotorParams

_H = -0.5
_R3 = math.sqrt(3.0) / 2.0


def phase_cosines(theta_e: float) -> tuple[float, float, float]:
    """cos(theta_e - phi_x) for the three phases."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    return c, _H * c + _R3 * s, _H * c - _R3 * s


class Motor:
    """Electrical model of one motor."""

    def __init__(self, p: MotorParams, alignment_rad: float) -> None:
        self.pp = p.pole_pairs
        self.align = alignment_rad  #: electrical angle at A = 0 [rad]
        self.Vs = p.supply_V  #: [V]
        self.R = p.R_phase  #: [ohm]
        self.L = p.L_phase  #: [H]
        self.kt = p.k_t_phase  #: [N m/A]
        self.ke = p.k_e_phase  #: [V s/rad]

    def theta_e(self, A: float) -> float:
        return self.pp * A + self.align

    def phase_voltages(self, duties: tuple[float, float, float] | None) -> tuple[float, float, float]:
        if duties is None:
            return 0.0, 0.0, 0.0
        da, db, dc = duties
        mean = (da + db + dc) / 3.0
        Vs = self.Vs
        return Vs * (da - mean), Vs * (db - mean), Vs * (dc - mean)

    def static(self, A: float, W: float, duties: tuple[float, float, float] | None
               ) -> tuple[float, float, float, float, float]:
        """No inductance: (torque [N m], electrical power in [W], copper loss [W], i_a, i_b)."""
        if duties is None:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        c0, c1, c2 = phase_cosines(self.theta_e(A))
        va, vb, vc = self.phase_voltages(duties)
        kew = self.ke * W
        R = self.R
        ia, ib, ic = (va - kew * c0) / R, (vb - kew * c1) / R, (vc - kew * c2) / R
        torque = self.kt * (ia * c0 + ib * c1 + ic * c2)
        p_in = va * ia + vb * ib + vc * ic
        p_cu = R * (ia * ia + ib * ib + ic * ic)
        return torque, p_in, p_cu, ia, ib

    def dynamic(self, A: float, W: float, ia: float, ib: float,
                duties: tuple[float, float, float] | None
                ) -> tuple[float, float, float, float, float]:
        """With inductance: (torque, power in, copper loss, dia/dt, dib/dt)."""
        if duties is None:
            return 0.0, 0.0, 0.0, -ia / 1e-4, -ib / 1e-4  # stage off: currents die out fast
        c0, c1, c2 = phase_cosines(self.theta_e(A))
        va, vb, vc = self.phase_voltages(duties)
        ic = -ia - ib
        kew = self.ke * W
        R, L = self.R, self.L
        dia = (va - R * ia - kew * c0) / L
        dib = (vb - R * ib - kew * c1) / L
        torque = self.kt * (ia * c0 + ib * c1 + ic * c2)
        p_in = va * ia + vb * ib + vc * ic
        p_cu = R * (ia * ia + ib * ib + ic * ic)
        return torque, p_in, p_cu, dia, dib
