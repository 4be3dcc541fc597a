"""An independent model of the plant, for the tests only: the same physics as hil/plant/equations.py
written the other way round, per phase (hil/plant/motor.py's docstring) and with the arm's torques
summed before the mass matrix is solved, integrated by a generic RK4 over lists.

It shares no code with the plant's kernel (only the parameters, from ``hil.physical``), so a change
to an equation there shows up as a difference here (tests/test_plant_fast.py, test_plant_rates.py).
Slow: a check, not a path of the emulator.
"""

from __future__ import annotations

import math

from hil.physical import RigParams
from hil.plant import PlantState

Duties = tuple[float, float, float] | None
_R3 = math.sqrt(3.0) / 2.0
#: Time constant of the phase currents with the power stage off [s].
OFF_TAU_S = 1e-4


class PerPhasePlant:
    """The plant's state (:class:`PlantState`) advanced by the per-phase model."""

    def __init__(self, p: RigParams) -> None:
        a, m = p.arm, p.motor
        self.M11, self.M22, self.P2, self.P4, self.P5 = a.P1 + a.J_r1, a.P3 + a.J_r2, a.P2, a.P4, a.P5
        self.Tc, self.w0 = (a.Tc1, a.Tc2), a.coulomb_w0_rad_s
        self.stops = (p.stop_A1_rad, p.stop_q2_rad)
        self.k_stop, self.c_stop = p.stop_stiffness, p.stop_damping
        self.pp, self.align = m.pole_pairs, p.rotor_alignment_rad
        self.Vs, self.R, self.L, self.kt, self.ke = m.supply_V, m.R_phase, m.L_phase, m.k_t_phase, m.k_e_phase
        self.inductance = p.inductance
        self.state = PlantState()

    def motor(self, axis: int, A: float, W: float, ia: float, ib: float, duties: Duties
              ) -> tuple[float, float, float, float, float]:
        """(torque [N m], power in [W], copper loss [W], dia/dt, dib/dt [A/s]) of one motor."""
        if duties is None:
            if self.inductance:
                return 0.0, 0.0, 0.0, -ia / OFF_TAU_S, -ib / OFF_TAU_S
            return 0.0, 0.0, 0.0, 0.0, 0.0
        th = self.pp * A + self.align[axis]
        c = [math.cos(th - x * 2.0 * math.pi / 3.0) for x in range(3)]
        mean = sum(duties) / 3.0
        v = [self.Vs * (d - mean) for d in duties]
        R = self.R
        if self.inductance:
            i = [ia, ib, -ia - ib]
            di = [(v[x] - R * i[x] - self.ke * W * c[x]) / self.L for x in range(2)]
        else:
            i = [(v[x] - self.ke * W * c[x]) / R for x in range(3)]
            di = [0.0, 0.0]
        torque = self.kt * sum(i[x] * c[x] for x in range(3))
        p_in = sum(v[x] * i[x] for x in range(3))
        p_cu = R * sum(i[x] * i[x] for x in range(3))
        return torque, p_in, p_cu, di[0], di[1]

    def stop(self, q: float, w: float, lo_hi: tuple[float, float]) -> float:
        """One hard stop's generalised torque [N m]."""
        lo, hi = lo_hi
        if q < lo:
            return -self.k_stop * (q - lo) - self.c_stop * min(w, 0.0)
        if q > hi:
            return -self.k_stop * (q - hi) - self.c_stop * max(w, 0.0)
        return 0.0

    def deriv(self, x: list[float], d1: Duties, d2: Duties) -> list[float]:
        """d/dt of [A1, A2, W1, W2, ia1, ib1, ia2, ib2, E_in, E_cu, E_fric, E_stop] (phase currents)."""
        A1, A2, W1, W2, ia1, ib1, ia2, ib2 = x[:8]
        T1, p1, c1, dia1, dib1 = self.motor(0, A1, W1, ia1, ib1, d1)
        T2, p2, c2, dia2, dib2 = self.motor(1, A2, W2, ia2, ib2, d2)
        t1 = self.stop(A1, W1, self.stops[0])
        tq = self.stop(A2 - A1, W2 - W1, self.stops[1])
        s1, s2 = t1 - tq, tq  # virtual work: tq on A2 - A1
        f1 = self.Tc[0] * math.tanh(W1 / self.w0)
        f2 = self.Tc[1] * math.tanh(W2 / self.w0)
        C, S = math.cos(A2 - A1), math.sin(A2 - A1)
        r1 = T1 + s1 - f1 - self.P4 * W1 + self.P2 * S * W2 * W2
        r2 = T2 + s2 - f2 - self.P5 * W2 - self.P2 * S * W1 * W1
        m12 = self.P2 * C
        det = self.M11 * self.M22 - m12 * m12
        acc1, acc2 = (self.M22 * r1 - m12 * r2) / det, (self.M11 * r2 - m12 * r1) / det
        fric = self.P4 * W1 * W1 + self.P5 * W2 * W2 + f1 * W1 + f2 * W2
        return [W1, W2, acc1, acc2, dia1, dib1, dia2, dib2, p1 + p2, c1 + c2, fric,
                -(s1 * W1 + s2 * W2)]

    def step(self, dt_s: float, duties1: Duties, duties2: Duties) -> None:
        """Advance by ``dt_s`` [s] with the duties held: generic RK4 over :meth:`deriv`."""
        s = self.state
        x = [s.A1, s.A2, s.W1, s.W2, s.ia1, s.ib1, s.ia2, s.ib2, s.E_in, s.E_cu, s.E_fric, s.E_stop]
        f = self.deriv
        h = dt_s
        k1 = f(x, duties1, duties2)
        k2 = f([a + 0.5 * h * b for a, b in zip(x, k1)], duties1, duties2)
        k3 = f([a + 0.5 * h * b for a, b in zip(x, k2)], duties1, duties2)
        k4 = f([a + h * b for a, b in zip(x, k3)], duties1, duties2)
        y = [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        (s.A1, s.A2, s.W1, s.W2, s.ia1, s.ib1, s.ia2, s.ib2,
         s.E_in, s.E_cu, s.E_fric, s.E_stop) = y
        s.t_s += h
