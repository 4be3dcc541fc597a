"""The plant: arm + two motors + two resolvers, integrated with fixed-step RK4.

The rig holds the PWM duties constant between firmware writes (every two MSRC ticks) and calls
:meth:`Plant.step` over each such interval. Energy flows are integrated alongside the state so the
balance  E_in = ΔKE + ΔE_L + E_copper + E_friction + E_stops  can be checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.physical import RigParams
from hil.plant.arm import Arm
from hil.plant.motor import Motor
from hil.plant.resolver import Resolver

_R3 = math.sqrt(3.0) / 2.0

Duties = tuple[float, float, float] | None


@dataclass
class PlantState:
    """Joint state [rad, rad/s] and the energy ledger [J]."""

    A1: float = 0.0
    A2: float = 0.0
    W1: float = 0.0
    W2: float = 0.0
    ia1: float = 0.0
    ib1: float = 0.0
    ia2: float = 0.0
    ib2: float = 0.0
    E_in: float = 0.0  #: electrical energy delivered to the windings
    E_cu: float = 0.0  #: copper loss
    E_fric: float = 0.0  #: joint viscous friction loss
    E_stop: float = 0.0  #: energy absorbed by the hard stops
    t_s: float = 0.0


class Plant:
    """Physics of the emulated IC DDR."""

    def __init__(self, params: RigParams, seed: int = 0) -> None:
        self.params = params
        self.arm = Arm(params)
        self.motors = (Motor(params.motor, params.rotor_alignment_rad[0]),
                       Motor(params.motor, params.rotor_alignment_rad[1]))
        rng = np.random.default_rng(seed)
        self.resolvers = (Resolver(params.resolver_noise_bits, rng),
                          Resolver(params.resolver_noise_bits, rng))
        self.inductance = params.inductance
        self.state = PlantState()

    def read_resolver(self, axis: int) -> int:
        """16-bit RDC reading of motor ``axis`` (0 or 1)."""
        s = self.state
        return self.resolvers[axis].read(s.A1 if axis == 0 else s.A2)

    def kinetic_energy(self) -> float:
        s = self.state
        return self.arm.kinetic_energy(s.A1, s.A2, s.W1, s.W2)

    def inductive_energy(self) -> float:
        s = self.state
        L = self.motors[0].L
        e = 0.0
        for ia, ib in ((s.ia1, s.ib1), (s.ia2, s.ib2)):
            e += 0.5 * L * (ia * ia + ib * ib + (ia + ib) ** 2)
        return e

    def _deriv(self, x: list[float], d1: Duties, d2: Duties) -> list[float]:
        A1, A2, W1, W2, ia1, ib1, ia2, ib2 = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
        m1, m2 = self.motors
        if self.inductance:
            T1, p1, c1, dia1, dib1 = m1.dynamic(A1, W1, ia1, ib1, d1)
            T2, p2, c2, dia2, dib2 = m2.dynamic(A2, W2, ia2, ib2, d2)
        else:
            T1, p1, c1, _, _ = m1.static(A1, W1, d1)
            T2, p2, c2, _, _ = m2.static(A2, W2, d2)
            dia1 = dib1 = dia2 = dib2 = 0.0
        arm = self.arm
        s1, s2 = arm.stop_torques(A1, A2, W1, W2)
        acc1, acc2 = arm.accelerations(A1, A2, W1, W2, T1, T2)
        return [W1, W2, acc1, acc2, dia1, dib1, dia2, dib2, p1 + p2, c1 + c2,
                arm.P4 * W1 * W1 + arm.P5 * W2 * W2, -(s1 * W1 + s2 * W2)]

    def _static_rates(self, A1: float, A2: float, W1: float, W2: float,
                      v1: tuple[float, float, float] | None, v2: tuple[float, float, float] | None
                      ) -> tuple[float, float, float, float, float, float]:
        """No inductance: (Ä1, Ä2, P_in, P_cu, P_friction, P_stops), the hot path of the rig.

        The same physics as :meth:`Motor.static` and :meth:`Arm.accelerations`, inlined."""
        T1 = T2 = p_in = p_cu = 0.0
        m1, m2 = self.motors
        if v1 is not None:
            th = m1.pp * A1 + m1.align
            c = math.cos(th)
            sn = math.sin(th)
            c1, c2 = -0.5 * c + _R3 * sn, -0.5 * c - _R3 * sn
            kew = m1.ke * W1
            ia, ib, ic = (v1[0] - kew * c) / m1.R, (v1[1] - kew * c1) / m1.R, (v1[2] - kew * c2) / m1.R
            T1 = m1.kt * (ia * c + ib * c1 + ic * c2)
            p_in += v1[0] * ia + v1[1] * ib + v1[2] * ic
            p_cu += m1.R * (ia * ia + ib * ib + ic * ic)
        if v2 is not None:
            th = m2.pp * A2 + m2.align
            c = math.cos(th)
            sn = math.sin(th)
            c1, c2 = -0.5 * c + _R3 * sn, -0.5 * c - _R3 * sn
            kew = m2.ke * W2
            ia, ib, ic = (v2[0] - kew * c) / m2.R, (v2[1] - kew * c1) / m2.R, (v2[2] - kew * c2) / m2.R
            T2 = m2.kt * (ia * c + ib * c1 + ic * c2)
            p_in += v2[0] * ia + v2[1] * ib + v2[2] * ic
            p_cu += m2.R * (ia * ia + ib * ib + ic * ic)
        arm = self.arm
        s1, s2 = arm.stop_torques(A1, A2, W1, W2)
        d = A2 - A1
        C, S = math.cos(d), math.sin(d)
        r1 = T1 + s1 - arm.P4 * W1 + arm.P2 * S * W2 * W2
        r2 = T2 + s2 - arm.P5 * W2 - arm.P2 * S * W1 * W1
        m12 = arm.P2 * C
        det = arm.M11 * arm.M22 - m12 * m12
        return ((arm.M22 * r1 - m12 * r2) / det, (arm.M11 * r2 - m12 * r1) / det, p_in, p_cu,
                arm.P4 * W1 * W1 + arm.P5 * W2 * W2, -(s1 * W1 + s2 * W2))

    def _step_static(self, h: float, duties1: Duties, duties2: Duties) -> None:
        """RK4 without inductance; phase voltages are constant over the step."""
        s = self.state
        v1 = self.motors[0].phase_voltages(duties1) if duties1 is not None else None
        v2 = self.motors[1].phase_voltages(duties2) if duties2 is not None else None
        f = self._static_rates
        A1, A2, W1, W2 = s.A1, s.A2, s.W1, s.W2
        a1, b1, e1, c1, r1, t1 = f(A1, A2, W1, W2, v1, v2)
        hh = 0.5 * h
        a2, b2, e2, c2, r2, t2 = f(A1 + hh * W1, A2 + hh * W2, W1 + hh * a1, W2 + hh * b1, v1, v2)
        W1b, W2b = W1 + hh * a1, W2 + hh * b1
        a3, b3, e3, c3, r3, t3 = f(A1 + hh * W1b, A2 + hh * W2b, W1 + hh * a2, W2 + hh * b2, v1, v2)
        W1c, W2c = W1 + hh * a2, W2 + hh * b2
        W1d, W2d = W1 + h * a3, W2 + h * b3
        a4, b4, e4, c4, r4, t4 = f(A1 + h * W1c, A2 + h * W2c, W1d, W2d, v1, v2)
        k = h / 6.0
        s.A1 = A1 + k * (W1 + 2 * W1b + 2 * W1c + W1d)
        s.A2 = A2 + k * (W2 + 2 * W2b + 2 * W2c + W2d)
        s.W1 = W1 + k * (a1 + 2 * a2 + 2 * a3 + a4)
        s.W2 = W2 + k * (b1 + 2 * b2 + 2 * b3 + b4)
        s.E_in += k * (e1 + 2 * e2 + 2 * e3 + e4)
        s.E_cu += k * (c1 + 2 * c2 + 2 * c3 + c4)
        s.E_fric += k * (r1 + 2 * r2 + 2 * r3 + r4)
        s.E_stop += k * (t1 + 2 * t2 + 2 * t3 + t4)
        s.t_s += h

    def step(self, dt_s: float, duties1: Duties, duties2: Duties) -> None:
        """Advance by ``dt_s`` with the duties held (None = power stage off)."""
        if not self.inductance:
            self._step_static(dt_s, duties1, duties2)
            return
        s = self.state
        x = [s.A1, s.A2, s.W1, s.W2, s.ia1, s.ib1, s.ia2, s.ib2, s.E_in, s.E_cu, s.E_fric, s.E_stop]
        f = self._deriv
        h = dt_s
        k1 = f(x, duties1, duties2)
        x2 = [a + 0.5 * h * b for a, b in zip(x, k1)]
        k2 = f(x2, duties1, duties2)
        x3 = [a + 0.5 * h * b for a, b in zip(x, k2)]
        k3 = f(x3, duties1, duties2)
        x4 = [a + h * b for a, b in zip(x, k3)]
        k4 = f(x4, duties1, duties2)
        y = [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        (s.A1, s.A2, s.W1, s.W2, s.ia1, s.ib1, s.ia2, s.ib2,
         s.E_in, s.E_cu, s.E_fric, s.E_stop) = y
        s.t_s += h
