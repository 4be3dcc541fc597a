"""The plant's kernel (hil/plant/equations.py behind ``Plant.step``) against the independent
per-phase model (tests/plant_oracle.py), state by state."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.physical import RigParams
from hil.plant import Plant
from hil.plant.equations import jit_available
from tests.plant_oracle import PerPhasePlant

CASES = {"design": RigParams(inductance=False, resolver_noise_bits=0),
         "as_built": dataclasses.replace(RigParams.as_built(), resolver_noise_bits=0)}


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("off", [None, 0, 1])
def test_hot_path_equals_the_generic_derivative(off: int | None, case: str, jit: bool) -> None:
    """2000 random states (some past the hard stops) and duties, either stage possibly off: one
    kernel step of 1 us from each state (Python and compiled; the design robot static, the
    as-built one with inductance, currents 0, and Coulomb friction) equals one RK4 step of the
    per-phase model, in angle, velocity and the four energies, to 1e-9 relative (plus 1e-12
    absolute)."""
    if jit and not jit_available():
        pytest.skip("HIL_PLANT_JIT=0")
    p = CASES[case]
    fast, ref = Plant(p, jit=jit), PerPhasePlant(p)
    rng = np.random.default_rng(11)
    worst = 0.0
    h = 1e-6
    for _ in range(2000):
        A = rng.uniform(-3.3, 3.3, 2)  # beyond ±175 deg / ±165 deg sometimes: stop torques on
        W = rng.uniform(-20, 20, 2)
        d = [tuple(rng.uniform(0, 1, 3)), tuple(rng.uniform(0, 1, 3))]
        if off is not None:
            d[off] = None  # type: ignore[call-overload]
        for dut in (fast, ref):
            s = dut.state
            s.A1, s.A2, s.W1, s.W2 = float(A[0]), float(A[1]), float(W[0]), float(W[1])
            s.E_in = s.E_cu = s.E_fric = s.E_stop = 0.0
            s.ia1 = s.ib1 = s.ia2 = s.ib2 = 0.0
        fast.step(h, d[0], d[1])  # type: ignore[arg-type]
        ref.step(h, d[0], d[1])  # type: ignore[arg-type]
        for name in ("A1", "A2", "W1", "W2", "E_in", "E_cu", "E_fric", "E_stop", "ia1", "ib1", "ia2",
                     "ib2"):
            g, w = getattr(fast.state, name), getattr(ref.state, name)
            assert math.isfinite(g)
            if name.startswith(("E", "i")):
                scale = max(abs(w), 1e-12)
            else:  # compare the change over the step, not the state itself
                g0 = {"A1": A[0], "A2": A[1], "W1": W[0], "W2": W[1]}[name]
                g, w, scale = g - g0, w - g0, max(abs(w - g0), 1e-12)
            worst = max(worst, abs(g - w) / scale)
    assert worst < 1e-9, worst
