"""The plant's equations at their boundaries, on every path that uses them: a hard stop exactly at
its angle and one step past it, the resolver's 16-bit wrap, and a power stage that is off against
one that is on with zero voltage.

Each equation lives once (hil/plant/equations.py, hil/plant/resolver.py); here it is checked
against hand-counted values, as plain Python and compiled by numba (the form ``hil.quiet_run`` and
the compiled kernels run), and through its callers (``Rig._check_stops``, ``Resolver.read``,
``Plant._deriv``, the kernel). The tests use the Python kernel (``jit=False``) where they can, so
that a mutant of an equation is caught without compiling.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numba
import numpy as np
import pytest

from hil.physical import RigParams
from hil.plant import Plant
from hil.plant import equations as eq
from hil.plant.model import _off_decay
from hil.plant.resolver import COUNTS_PER_RAD, Resolver, reading
from hil.quiet_run import _reading
from hil.rig import Rig
from tests.plant_oracle import PerPhasePlant

P = RigParams(resolver_noise_bits=0)
LO1, HI1 = P.stop_A1_rad
LOQ, HIQ = P.stop_q2_rad
H_S = 2 / 24000  #: one PWM hold interval [s]


@numba.njit
def _engaged_compiled(a1: float, q2: float, lo1: float, hi1: float, loq: float, hiq: float) -> bool:
    return eq.stop_engaged(a1, q2, lo1, hi1, loq, hiq)


def _up(x: float) -> float:
    return math.nextafter(x, math.inf)


def _down(x: float) -> float:
    return math.nextafter(x, -math.inf)


# ---------------------------------------------------------------------------------- hard stops
@pytest.mark.parametrize("a1, q2, want", [
    (HI1, 0.0, False), (_up(HI1), 0.0, True), (LO1, 0.0, False), (_down(LO1), 0.0, True),
    (0.0, HIQ, False), (0.0, _up(HIQ), True), (0.0, LOQ, False), (0.0, _down(LOQ), True),
])
def test_stop_contact_exactly_at_the_stop_angle(a1: float, q2: float, want: bool) -> None:
    """A hard stop is in contact only strictly past its angle (A1 for the shoulder, q2 = A2 - A1
    for the elbow): exactly at it, not; one float further, yes. The same as plain Python,
    compiled (as in hil.quiet_run), and through ``Rig._check_stops``, which counts the contact."""
    assert eq.stop_engaged(a1, q2, LO1, HI1, LOQ, HIQ) is want
    assert bool(_engaged_compiled(a1, q2, LO1, HI1, LOQ, HIQ)) is want
    plant = Plant(P, jit=False)
    plant.state.A1, plant.state.A2 = a1, a1 + q2  # a1 or q2 is 0: A2 - A1 is q2 exactly
    rig = SimpleNamespace(plant=plant, _stops=(LO1, HI1, LOQ, HIQ), _in_stop=False,
                          hard_stop_contacts=0)
    Rig._check_stops(rig)  # type: ignore[arg-type]
    assert rig.hard_stop_contacts == int(want) and bool(rig._in_stop) is want
    Rig._check_stops(rig)  # type: ignore[arg-type]
    assert rig.hard_stop_contacts == int(want), "a contact that lasts is counted once"


def test_stop_torque_is_zero_at_the_stop_and_the_damper_acts_only_inward() -> None:
    """Exactly at a stop angle the stop gives no torque, whatever the velocity; past it the spring
    pushes back (-k x) and the damper (-c ω) acts only while moving further in (hand values)."""
    ks, cs = P.stop_stiffness, P.stop_damping
    for w in (-2.0, 0.0, 2.0):
        assert eq.stop_torque(HI1, w, LO1, HI1, ks, cs) == 0.0
        assert eq.stop_torque(LO1, w, LO1, HI1, ks, cs) == 0.0
    x = 0.01  # [rad] past the stop
    assert eq.stop_torque(HI1 + x, -1.0, LO1, HI1, ks, cs) == pytest.approx(-ks * x)
    assert eq.stop_torque(HI1 + x, 1.0, LO1, HI1, ks, cs) == pytest.approx(-ks * x - cs)
    assert eq.stop_torque(LO1 - x, 1.0, LO1, HI1, ks, cs) == pytest.approx(ks * x)
    assert eq.stop_torque(LO1 - x, -1.0, LO1, HI1, ks, cs) == pytest.approx(ks * x + cs)


@pytest.mark.parametrize("jit", [False, True])
def test_arm_resting_exactly_at_a_stop_stays_put(jit: bool) -> None:
    """The shoulder at rest exactly on its stop, stages off, the elbow moving outward at the same
    angle as the shoulder (q2 inside): nothing acts, so the shoulder does not move and no stop
    energy is booked; one float past the stop, the spring pushes it back (the kernel, Python and
    compiled, and the tests' per-phase model agree)."""
    if jit and not eq.jit_available():
        pytest.skip("HIL_PLANT_JIT=0")
    for a1, moves in ((HI1, False), (_up(HI1), True)):
        dut, ref = Plant(P, jit=jit), PerPhasePlant(P)
        for s in (dut.state, ref.state):
            s.A1, s.A2, s.W1, s.W2 = a1, a1, 0.0, 0.0
        dut.step(H_S, None, None)
        ref.step(H_S, None, None)
        assert (dut.state.W1 < 0.0) is moves and (ref.state.W1 < 0.0) is moves
        assert (dut.state.E_stop != 0.0) is moves  # the spring's work, either sign
        if not moves:
            assert dut.state.A1 == a1 and dut.state.W1 == 0.0 and dut.state.E_stop == 0.0


# ---------------------------------------------------------------------------------- resolver
#: (angle [counts of 2π/65536], noise [counts], the RDC's word by hand)
WRAP = [
    (0.0, 0, 0), (0.49, 0, 0), (0.5, 0, 1), (-0.49, 0, 0), (-0.51, 0, 65535), (-1.0, 0, 65535),
    (65535.0, 0, 65535), (65535.4, 0, 65535), (65535.6, 0, 0), (65536.0, 0, 0), (65537.0, 0, 1),
    (-65536.0, 0, 0), (-65537.0, 0, 65535), (65534.0, 4, 2), (1.0, -4, 65533), (0.0, -1, 65535),
    (3 * 65536 + 7.0, 0, 7),
]


@pytest.mark.parametrize("counts, noise, want", WRAP)
def test_resolver_wraps_at_one_turn(counts: float, noise: int, want: int) -> None:
    """The 16-bit reading rounds the angle to the nearest count, adds the noise and wraps modulo
    one turn (65536 counts), also for negative angles and when the noise crosses 0/65535:
    ``resolver.reading``, ``Resolver.read`` with that noise drawn, and ``hil.quiet_run``'s compiled
    reading, all the hand-counted word."""
    angle = counts / COUNTS_PER_RAD
    assert reading(angle, noise) == want
    res = Resolver(3 if noise else 0, np.random.default_rng(0))
    if noise:
        res._noise, res._i = [noise], 0
    assert res.read(angle) == want
    got = _reading(angle, np.array([noise], dtype=np.int64), np.zeros(2, dtype=np.int64),
                   np.array([1 if noise else 0, 0], dtype=np.int64), 0)
    assert got & 0xFFFF == want


# ---------------------------------------------------------------------------------- power stage
def test_stage_off_is_not_zero_voltage() -> None:
    """A stage that is off (duties None) gives no torque; a stage on at equal duties (zero
    voltage) shorts the windings, so the back EMF brakes with bh = Kt Kb / R (Eq 2-62 with U = 0):
    Ä1 from ``Plant._deriv`` is M⁻¹ of (-bh - P4) Ȧ1 on, -P4 Ȧ1 off (A1 = A2, so C = 1, S = 0).
    A first duty of exactly 0 is a duty, not the stage off."""
    p = P
    a = p.arm
    M11, M22, P2 = a.P1 + a.J_r1, a.P3 + a.J_r2, a.P2
    det = M11 * M22 - P2 * P2
    W1 = 2.0
    x = [0.3, 0.3, W1, 0.0] + [0.0] * 8
    plant = Plant(p, jit=False)
    on = plant._deriv(x, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
    off = plant._deriv(x, None, None)
    assert on[2] == pytest.approx(M22 * (-p.motor.bh - a.P4) * W1 / det, rel=1e-9)
    assert off[2] == pytest.approx(M22 * (-a.P4) * W1 / det, rel=1e-9)
    assert off[8] == 0.0 and off[9] == 0.0  # no power in, no copper loss
    # on: no power in at zero voltage; the braking heats the copper, Σ R i² with i_k = -ke Ȧ c_k / R
    assert on[8] == 0.0
    assert on[9] == pytest.approx(1.5 * p.motor.k_e_phase ** 2 / p.motor.R_phase * W1 * W1, rel=1e-9)
    on_, ga, gb, _ = eq.drive((0.0, 1.0, 1.0), 0, 1.0, 1.0)
    assert on_ == 1.0 and ga == pytest.approx(-1.0) and gb == 0.0  # v = (-2/3, 1/3, 1/3) V


@pytest.mark.parametrize("jit", [False, True])
def test_inductive_currents_stage_off_against_on(jit: bool) -> None:
    """With inductance and the arm at rest: over an interval with the stage off, the currents
    decay by RK4's factor for τ = 0.1 ms (hand formula); with the stage on at zero voltage they
    decay through the winding, L di/dt = -R i: about exp(-R h / L), and the per-phase model's
    values to 1e-9."""
    if jit and not eq.jit_available():
        pytest.skip("HIL_PLANT_JIT=0")
    p = RigParams(inductance=True, resolver_noise_bits=0)
    z = -H_S / 1e-4
    factor_off = 1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0
    assert _off_decay(H_S) == pytest.approx(factor_off, rel=1e-15)
    R, L = p.motor.R_phase, p.motor.L_phase
    for duties, want in ((None, factor_off), ((0.5, 0.5, 0.5), math.exp(-R * H_S / L))):
        dut, ref = Plant(p, jit=jit), PerPhasePlant(p)
        for st in (dut.state, ref.state):
            st.ia1, st.ib1, st.ia2, st.ib2 = 2.0, -0.5, 1.0, 0.25
        dut.step(H_S, duties, duties)
        ref.step(H_S, duties, duties)
        s, r = dut.state, ref.state
        for f, was in (("ia1", 2.0), ("ib1", -0.5), ("ia2", 1.0), ("ib2", 0.25)):
            # the back EMF of the arm the currents start moving changes them by about 1e-6
            assert getattr(s, f) == pytest.approx(was * want, rel=1e-4)
            assert getattr(s, f) == pytest.approx(getattr(r, f), rel=1e-9)
