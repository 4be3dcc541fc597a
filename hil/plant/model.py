"""The plant: arm + two motors + two resolvers, integrated with fixed-step RK4.

The rig holds the PWM duties constant between firmware writes (every two MSRC ticks) and calls
:meth:`Plant.step` over each such interval. Energy flows are integrated alongside the state so the
balance  E_in = ΔKE + ΔE_L + E_copper + E_friction + E_stops  can be checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hil.physical import RigParams
from hil.plant.arm import Arm
from hil.plant.motor import Motor
from hil.plant.resolver import Resolver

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

    def step(self, dt_s: float, duties1: Duties, duties2: Duties) -> None:
        """Advance by ``dt_s`` with the duties held (None = power stage off)."""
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
