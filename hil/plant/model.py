"""The plant: arm + two motors + two resolvers, integrated with fixed-step RK4.

The rig holds the PWM duties constant between firmware writes (every two MSRC ticks) and calls
:meth:`Plant.step` over each such interval. Energy flows are integrated alongside the state so the
balance  E_in = ΔKE + ΔE_L + E_copper + E_friction + E_stops  can be checked.

The equations and the RK4 kernel are written once, in hil/plant/equations.py: :meth:`Plant.step`
and :meth:`Plant.step_many` run that kernel, compiled by numba (a dependency), or as plain Python
with ``jit=False`` or HIL_PLANT_JIT=0 in the environment (the same functions); :meth:`Plant._deriv`
evaluates the same derivative at one state. ``step_many`` is bit-identical to the same number of
``step`` calls. The independent check is a per-phase model of the same physics written for the
tests (tests/plant_oracle.py): the kernel gives its result to rounding, positions within 1e-9 rad
after 1 s of random 12 kHz duties (tests/test_plant_fast.py).

Batching in the rig. Within a 16-slice cycle the firmware's duties are fixed when slice 0 swaps
the SMPV buffers (axis_fw: Actuation writes set k = slice/2 of the front buffer), unless a fault,
the watchdog or the power-stage enable changes them mid-cycle. The firmware reads the resolver in
slices 1, 5, 9 and 13, i.e. after PWM intervals 0, 2, 4 and 6 of the cycle. So a rig can, after
slice 0, call ``step_many(h, eight_sets_1, eight_sets_2, record=(0, 2, 4, 6))`` once per cycle, serve
the four readings with :meth:`Plant.read_resolver_at` from the recorded positions (same noise
stream), and, if ``board.duties()`` at an odd tick differs from the planned set, :meth:`Plant.restore`
a :meth:`Plant.snapshot` taken at the cycle start and replay the intervals one by one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import chain
from typing import Any

import numpy as np

from hil.physical import RigParams
from hil.plant import equations as eq
from hil.plant.arm import Arm
from hil.plant.motor import Motor
from hil.plant.resolver import Resolver

_R3 = math.sqrt(3.0) / 2.0
#: Time constant of the phase currents with the power stage off [s] (the reference path's 1e-4).
OFF_TAU_S: float = 1e-4

Duties = tuple[float, float, float] | None
_OFF = eq.OFF
_chain = chain.from_iterable


_FIELDS = ("A1", "A2", "W1", "W2", "ia1", "ib1", "ia2", "ib2", "E_in", "E_cu", "E_fric", "E_stop")


def _slot(i: int, doc: str) -> Any:
    def get(self: PlantState) -> float:
        return float(self.x[i])

    def put(self: PlantState, v: float) -> None:
        self.x[i] = v

    return property(get, put, doc=doc)


def _phase(x: Any, j: int) -> tuple[float, float]:
    """Phase a and b currents [A] of the Clarke sums x[j], x[j+1] (phase c carries -ia - ib)."""
    ia = float(x[j]) / 1.5
    return ia, 0.5 * (float(x[j + 1]) / _R3 - ia)


def _current(j: int, which: int, doc: str) -> Any:
    """A phase current (0: a, 1: b) of the motor whose Clarke sums are x[j], x[j+1]."""
    def get(self: PlantState) -> float:
        return _phase(self.x, j)[which]

    def put(self: PlantState, v: float) -> None:
        ab = list(_phase(self.x, j))
        ab[which] = v
        self.x[j] = 1.5 * ab[0]
        self.x[j + 1] = _R3 * (ab[0] + 2.0 * ab[1])

    return property(get, put, doc=doc)


class PlantState:
    """Joint state [rad, rad/s], phase currents [A] and the energy ledger [J].

    The numbers live in :attr:`x`, the fast path's state vector [A1, A2, W1, W2, iα1, iβ1, iα2, iβ2,
    E_in, E_cu, E_fric, E_stop] (the currents as Clarke sums iα = Σ i_k cos φ_k, iβ = Σ i_k sin φ_k),
    a numpy array for the compiled kernels or a list for the Python ones; the attributes read and
    write it."""

    __slots__ = ("x", "t_s")

    def __init__(self, A1: float = 0.0, A2: float = 0.0, W1: float = 0.0, W2: float = 0.0,
                 ia1: float = 0.0, ib1: float = 0.0, ia2: float = 0.0, ib2: float = 0.0,
                 E_in: float = 0.0, E_cu: float = 0.0, E_fric: float = 0.0, E_stop: float = 0.0,
                 t_s: float = 0.0) -> None:
        self.x: Any = np.array([A1, A2, W1, W2, 0.0, 0.0, 0.0, 0.0, E_in, E_cu, E_fric, E_stop])
        self.t_s = t_s  #: plant time [s]
        self.ia1, self.ib1, self.ia2, self.ib2 = ia1, ib1, ia2, ib2

    A1 = _slot(0, "shoulder actuator angle [rad]")
    A2 = _slot(1, "elbow actuator angle [rad]")
    W1 = _slot(2, "Ȧ1 [rad/s]")
    W2 = _slot(3, "Ȧ2 [rad/s]")
    E_in = _slot(8, "electrical energy delivered to the windings [J]")
    E_cu = _slot(9, "copper loss [J]")
    E_fric = _slot(10, "joint friction loss, viscous and Coulomb [J]")
    E_stop = _slot(11, "energy absorbed by the hard stops [J]")

    ia1 = _current(4, 0, "motor 1 phase a current [A] (inductance only; phase c carries -ia - ib)")
    ib1 = _current(4, 1, "motor 1 phase b current [A]")
    ia2 = _current(6, 0, "motor 2 phase a current [A]")
    ib2 = _current(6, 1, "motor 2 phase b current [A]")

    def copy(self) -> PlantState:
        c = PlantState(t_s=self.t_s)
        c.x = self.x.copy()
        return c

    def __repr__(self) -> str:
        body = ", ".join(f"{f}={getattr(self, f)!r}" for f in _FIELDS)
        return f"PlantState({body}, t_s={self.t_s!r})"


def _off_decay(h: float) -> float:
    """Factor by which the currents decay over ``h`` [s] with the stage off: RK4's own factor for
    di/dt = -i/τ where RK4 is stable and accurate (h/τ < 1.5), else the exact exponential."""
    z = -h / OFF_TAU_S
    if z > -1.5:
        return 1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0
    return math.exp(z)


class Plant:
    """Physics of the emulated IC DDR."""

    def __init__(self, params: RigParams, seed: int = 0, jit: bool | None = None) -> None:
        """``jit``: use the numba-compiled kernels (None: unless the environment has
        HIL_PLANT_JIT=0; False: the same kernels run as Python)."""
        self.params = params
        self.arm = Arm(params)
        self.motors = (Motor(params.motor, params.rotor_alignment_rad[0]),
                       Motor(params.motor, params.rotor_alignment_rad[1]))
        rng = np.random.default_rng(seed)
        self.resolvers = (Resolver(params.resolver_noise_bits, rng),
                          Resolver(params.resolver_noise_bits, rng))
        self.inductance = params.inductance
        self.state = PlantState()
        self._init_fast(jit)

    # ------------------------------------------------------------------ sensors and energy
    def read_resolver(self, axis: int) -> int:
        """16-bit RDC reading of motor ``axis`` (0 or 1)."""
        return self.resolvers[axis].read(float(self.state.x[1 if axis else 0]))

    def read_resolver_at(self, axis: int, angle_rad: float) -> int:
        """16-bit RDC reading of motor ``axis`` at shaft angle ``angle_rad`` (e.g. a position that
        :meth:`step_many` recorded): the same noise stream as :meth:`read_resolver`."""
        return self.resolvers[axis].read(angle_rad)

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

    def snapshot(self) -> PlantState:
        """A copy of the state (for a rig that steps speculatively and may need to go back)."""
        return self.state.copy()

    def restore(self, state: PlantState) -> None:
        """Go back to a :meth:`snapshot` (the resolver noise stream is not rewound)."""
        self.state = state.copy()

    # ------------------------------------------------------------------ one state's derivative
    def _deriv(self, x: Sequence[float], d1: Duties, d2: Duties) -> list[float]:
        """d/dt of the state vector ``x`` (:class:`PlantState`'s layout, the currents as Clarke
        sums) with the duties held: the kernel's derivative (``equations.rates``). With a stage
        off its currents' derivative is 0 here: the kernel decays them per interval."""
        k = self._k
        ind = self.inductance
        Vs, g = k[24], k[28] if ind else k[25]
        on1, g1a, g1b, v1sq = eq.drive(d1 or _OFF, 0, Vs, g)
        on2, g2a, g2b, v2sq = eq.drive(d2 or _OFF, 0, Vs, g)
        acc1, acc2, d1a, d1b, d2a, d2b, e1, e2, fr, sp = eq.rates(
            ind, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], on1, g1a, g1b, on2, g2a, g2b, k,
            k[15] != 0.0 or k[16] != 0.0)
        if not ind:
            e1, e2 = eq.static_ledger(k[27] * v1sq + k[27] * v2sq, k[18], 1.0, 1.0, e1, e2)
        return [x[2], x[3], acc1, acc2, d1a, d1b, d2a, d2b, e1, e2, fr, sp]

    # ------------------------------------------------------------------ fast path
    def _init_fast(self, jit: bool | None) -> None:
        p, arm = self.params, self.arm
        m1, m2 = self.motors
        R, L, kt, ke = m1.R, m1.L, m1.kt, m1.ke
        #: constants of the kernel in hil/plant/equations.py, by index
        self._k: tuple[float, ...] = (
            float(m1.pp), m1.align, float(m2.pp), m2.align,  # 0-3
            arm.M11, arm.M22, arm.P2, arm.P4, arm.P5,  # 4-8
            p.stop_A1_rad[0], p.stop_A1_rad[1], p.stop_q2_rad[0], p.stop_q2_rad[1],  # 9-12
            p.stop_stiffness, p.stop_damping,  # 13-14
            arm.Tc1, arm.Tc2, 1.0 / arm.w0, ke / kt,  # 15-18
            kt, R / L, 1.5 * ke / L, 2.0 / 3.0 * L, 2.0 / 3.0 * R,  # 19-23 (inductance)
            m1.Vs, kt / R, 1.5 * kt * ke / R, 1.0 / R, 1.0 / L,  # 24-28
        )
        self._decay: dict[float, float] = {}
        self._py_kernel: eq.Kernel = eq.inductive_kernel if self.inductance else eq.static_kernel
        self._jit_kernel = _jit_kernels()[1 if self.inductance else 0] if jit is not False else None
        if jit and self._jit_kernel is None:
            raise ValueError("jit=True needs HIL_PLANT_JIT unset (or 1)")
        self.jit = self._jit_kernel is not None  #: the compiled kernel is in use
        self._k_arr: Any = np.array(self._k)
        self._pos = np.zeros(2 * 64)

    def _foff(self, h: float) -> float:
        f = self._decay.get(h)
        if f is None:
            f = self._decay[h] = _off_decay(h)
        return f

    def _run(self, h: float, seq1: Sequence[Duties], seq2: Sequence[Duties]) -> Any:
        """Integrate ``len(seq1)`` intervals of ``h`` [s]; returns the buffer whose first 2 n values
        are the positions (A1, A2) after each interval."""
        n = len(seq1)
        q1: Sequence[tuple[float, float, float]] = (
            [d or _OFF for d in seq1] if None in seq1 else seq1)  # type: ignore[assignment]
        q2: Sequence[tuple[float, float, float]] = (
            [d or _OFF for d in seq2] if None in seq2 else seq2)  # type: ignore[assignment]
        s = self.state
        foff = self._foff(h) if self.inductance else 0.0
        kern = self._jit_kernel
        pa: Any
        x = s.x
        if kern is not None:
            if type(x) is list:
                x = s.x = np.array(x)
            pa = self._pos if 2 * n <= len(self._pos) else np.zeros(2 * n)
            m = 3 * n
            kern(x, self._k_arr, np.fromiter(_chain(q1), float, m), np.fromiter(_chain(q2), float, m),
                 n, h, foff, pa)
        else:
            if type(x) is not list:  # the Python kernel is fastest on a list of floats
                x = s.x = x.tolist()
            pa = [0.0] * (2 * n)
            self._py_kernel(x, self._k, list(_chain(q1)), list(_chain(q2)), n, h, foff, pa)
        s.t_s += n * h
        return pa

    def step(self, dt_s: float, duties1: Duties, duties2: Duties) -> None:
        """Advance by ``dt_s`` [s] with the duties held (None = power stage off): the fast path."""
        self._run(dt_s, (duties1,), (duties2,))

    def step_many(self, h: float, duties1: Sequence[Duties], duties2: Sequence[Duties],
                  record: Sequence[int] = ()) -> list[tuple[float, float]]:
        """Advance through ``len(duties1)`` intervals of ``h`` [s] each, interval j with
        ``duties1[j]``, ``duties2[j]`` held: the same result as that many :meth:`step` calls.

        Returns (A1, A2) [rad] at the end of each interval j in ``record``, for the resolver
        readings that fall inside the run (pass them to :meth:`read_resolver_at`). For the rig: the
        eight PWM hold intervals of a 16-slice cycle are known when slice 0 swaps the SMPV buffers,
        and the firmware reads the resolver after intervals 0, 2, 4 and 6 (slices 1, 5, 9, 13)."""
        n = len(duties1)
        if len(duties2) != n:
            raise ValueError(f"duties1 has {n} intervals, duties2 {len(duties2)}")
        pos = self._run(h, duties1, duties2)
        if not record:
            return []
        p = pos[:2 * n].tolist() if self._jit_kernel is not None else pos
        return [(p[2 * j], p[2 * j + 1]) for j in record]


def _jit_kernels() -> list[eq.Kernel | None]:
    """The compiled (static, inductive) kernels; [None, None] with HIL_PLANT_JIT=0."""
    if not eq.jit_available():
        return [None, None]
    return [eq.STATIC_JIT, eq.INDUCTIVE_JIT]
