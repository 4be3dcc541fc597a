"""The plant's fast path against its reference path, and the batched API.

The reference is tests/plant_oracle.py: generic RK4 over a per-phase model of the same physics. The
plant's kernel (hil/plant/equations.py) evaluates the same equations in closed form (Clarke sums),
so the two agree to rounding; the tolerances below are far below a resolver count
(2π/65536 = 9.6e-5 rad).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.physical import RigParams
from hil.plant import Plant
from hil.plant import equations as fast
from hil.plant.drive import INTERVAL_S
from hil.plant.model import Duties
from tests.plant_oracle import PerPhasePlant

#: Fast vs reference after 1 s of 12 kHz steps: positions [rad], velocities [rad/s], energies [J].
POS_TOL_RAD = 1e-9
VEL_TOL_RAD_S = 1e-7
ENERGY_TOL_REL = 1e-9

CASES = {
    "design": RigParams(resolver_noise_bits=0),
    "design+inductance": RigParams(resolver_noise_bits=0, inductance=True),
    "as_built": dataclasses.replace(RigParams.as_built(), resolver_noise_bits=0),
    "as_built-static": dataclasses.replace(RigParams.as_built(), resolver_noise_bits=0, inductance=False),
}


def random_duties(rng: np.random.Generator, n: int) -> list[Duties]:
    """n random duty sets, each phase uniform in [0.3, 0.7]; about 5 % of them stage-off (None)."""
    out: list[Duties] = []
    for _ in range(n):
        if rng.random() < 0.05:
            out.append(None)
        else:
            a, b, c = rng.uniform(0.3, 0.7, 3)
            out.append((float(a), float(b), float(c)))
    return out


def biased_random_duties(rng: np.random.Generator, n: int, seconds: float) -> list[Duties]:
    """Random duties around a slowly rotating field, so the arm really moves (and meets Coriolis
    terms and, for the shoulder, a hard stop) rather than jittering in place."""
    out = random_duties(rng, n)
    for k, d in enumerate(out):
        if d is not None:
            ph = 2 * math.pi * 1.3 * k * seconds / n
            out[k] = tuple(x + 0.25 * math.sin(ph - i * 2.0944) for i, x in enumerate(d))  # type: ignore[assignment]
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_fast_path_matches_reference_over_one_second(case: str) -> None:
    """1 s of 12 kHz steps with random duties (5 % stage off): the fast path's positions stay within
    1e-9 rad of the reference path's, velocities within 1e-7 rad/s, the energy ledger within 1e-9,
    for the Python kernels and, where numba is installed, the compiled ones."""
    p = CASES[case]
    rng = np.random.default_rng(11)
    n = 12000
    d1 = biased_random_duties(rng, n, 1.0)
    d2 = biased_random_duties(rng, n, 1.0)
    duts = [Plant(p, jit=False)] + ([Plant(p, jit=True)] if fast.jit_available() else [])
    ref = PerPhasePlant(p)
    for a, b in zip(d1, d2):
        for dut in duts:
            dut.step(INTERVAL_S, a, b)
        ref.step(INTERVAL_S, a, b)
    r = ref.state
    assert abs(r.A1) + abs(r.A2) > 0.5, "the run should move the arm"
    for dut in duts:
        s = dut.state
        assert abs(s.A1 - r.A1) < POS_TOL_RAD and abs(s.A2 - r.A2) < POS_TOL_RAD
        assert abs(s.W1 - r.W1) < VEL_TOL_RAD_S and abs(s.W2 - r.W2) < VEL_TOL_RAD_S
        for f in ("E_in", "E_cu", "E_fric", "E_stop"):
            assert abs(getattr(s, f) - getattr(r, f)) <= ENERGY_TOL_REL * max(1.0, abs(r.E_in)), f
        for f in ("ia1", "ib1", "ia2", "ib2"):
            assert abs(getattr(s, f) - getattr(r, f)) < 1e-9, f
        assert s.t_s == pytest.approx(r.t_s, abs=1e-12)


@pytest.mark.parametrize("case", sorted(CASES))
def test_step_many_is_the_same_as_single_steps(case: str) -> None:
    """step_many over a cycle's 8 intervals is bit-identical to 8 step calls, and the positions it
    records are those at the end of the requested intervals."""
    p = CASES[case]
    rng = np.random.default_rng(3)
    a, b = Plant(p), Plant(p)
    for _ in range(50):
        d1, d2 = biased_random_duties(rng, 8, 0.01), biased_random_duties(rng, 8, 0.01)
        seen = []
        for x, y in zip(d1, d2):
            a.step(INTERVAL_S, x, y)
            seen.append((a.state.A1, a.state.A2))
        got = b.step_many(INTERVAL_S, d1, d2, record=(0, 2, 4, 6))
        assert got == [seen[0], seen[2], seen[4], seen[6]]
    assert list(a.state.x) == list(b.state.x)


def test_compiled_kernel_matches_python_kernel() -> None:
    """The compiled kernels give the Python kernels' results to 1e-12 (with HIL_PLANT_JIT=0 in the
    environment there are no compiled kernels to compare)."""
    if not fast.jit_available():
        pytest.skip("HIL_PLANT_JIT=0: the compiled kernels are turned off")
    for p in (CASES["design"], CASES["as_built"]):
        jit, py = Plant(p, jit=True), Plant(p, jit=False)
        assert jit.jit and not py.jit
        rng = np.random.default_rng(5)
        d1, d2 = biased_random_duties(rng, 2400, 0.2), biased_random_duties(rng, 2400, 0.2)
        for i in range(0, 2400, 8):
            jit.step_many(INTERVAL_S, d1[i:i + 8], d2[i:i + 8])
            py.step_many(INTERVAL_S, d1[i:i + 8], d2[i:i + 8])
        assert np.allclose(list(jit.state.x), list(py.state.x), rtol=1e-12, atol=1e-12)


def test_energy_balance_as_built() -> None:
    """As built (inductance, Coulomb friction, series resistance): electrical energy in = ΔKE + ΔE_L
    + copper + friction + stops, within 0.1 % (the ledger integrates the same model). The stage
    stays on: with it off, the model drops the winding currents within 0.1 ms without booking
    their energy."""
    p = CASES["as_built"]
    dut = Plant(p)
    rng = np.random.default_rng(8)
    d1, d2 = biased_random_duties(rng, 12000, 1.0), biased_random_duties(rng, 12000, 1.0)
    d1 = [d if d is not None else (0.5, 0.5, 0.5) for d in d1]
    d2 = [d if d is not None else (0.5, 0.5, 0.5) for d in d2]
    for x, y in zip(d1, d2):
        dut.step(INTERVAL_S, x, y)
    s = dut.state
    rhs = dut.kinetic_energy() + dut.inductive_energy() + s.E_cu + s.E_fric + s.E_stop
    assert s.E_in > 1.0
    assert abs(s.E_in - rhs) / s.E_in < 1e-3


def test_resolver_at_recorded_positions_is_read_resolver() -> None:
    """read_resolver_at on a recorded position gives what read_resolver gives at that instant,
    with the same noise stream (same seed)."""
    p = RigParams()
    a, b = Plant(p, seed=4), Plant(p, seed=4)
    rng = np.random.default_rng(1)
    for _ in range(20):
        d1, d2 = biased_random_duties(rng, 8, 0.01), biased_random_duties(rng, 8, 0.01)
        want = []
        for j, (x, y) in enumerate(zip(d1, d2)):
            a.step(INTERVAL_S, x, y)
            if j % 2 == 0:
                want.append((a.read_resolver(0), a.read_resolver(1)))
        got = [(b.read_resolver_at(0, q1), b.read_resolver_at(1, q2))
               for q1, q2 in b.step_many(INTERVAL_S, d1, d2, record=(0, 2, 4, 6))]
        assert got == want


def test_snapshot_and_restore() -> None:
    """restore(snapshot()) puts the plant back exactly; the snapshot does not alias the state."""
    dut = Plant(CASES["as_built"])
    seq = [(0.6, 0.45, 0.45)] * 8
    dut.step_many(INTERVAL_S, seq, seq)
    snap = dut.snapshot()
    x0 = list(dut.state.x)
    dut.step_many(INTERVAL_S, seq, seq)
    assert list(snap.x) == x0 != list(dut.state.x)
    dut.restore(snap)
    assert list(dut.state.x) == x0 and dut.state.t_s == snap.t_s


def test_state_currents_round_trip() -> None:
    """PlantState keeps phase currents as Clarke sums; the phase view reads back what was set."""
    dut = Plant(CASES["design+inductance"])
    dut.state.ia1, dut.state.ib1 = 1.25, -0.5
    assert dut.state.ia1 == pytest.approx(1.25, abs=1e-14)
    assert dut.state.ib1 == pytest.approx(-0.5, abs=1e-14)
    ic = -1.25 + 0.5
    assert dut.inductive_energy() == pytest.approx(0.5 * dut.motors[0].L * (1.25**2 + 0.25 + ic**2))
