"""Candidate noise models for Tables 3.11 and 3.12 (issue 9, item 4).

Errata 9's model (uniform within ± the Table 3.10 bound, independent per sample and per signal) is
the baseline. The others change which signals are perturbed, the bound, or the correlation in
time. Each takes the exact sampled states and returns perturbed copies; ``docs/reproduction.md``
compares their effect on the estimates with the thesis's.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hil.studies.identify import NOISE_BOUNDS_DEG, IdentifyConfig, exact_run
from master.estimation import batch_ls
from master.identifiers import STRUCTURES, Samples

States = tuple[np.ndarray, np.ndarray, np.ndarray]
Model = Callable[[np.random.Generator, np.ndarray, np.ndarray, np.ndarray, float], States]
_B = tuple(math.radians(b) for b in NOISE_BOUNDS_DEG)


def _u(rng: np.random.Generator, i: int, x: np.ndarray, scale: float = 1.0) -> np.ndarray:
    return rng.uniform(-_B[i] * scale, _B[i] * scale, x.shape)


def _scaled(sp: float, sv: float, sa: float) -> Model:
    def f(rng: np.random.Generator, A: np.ndarray, W: np.ndarray, Acc: np.ndarray,
          dt: float) -> States:
        return A + _u(rng, 0, A, sp), W + _u(rng, 1, W, sv), Acc + _u(rng, 2, Acc, sa)
    return f


def _quantised(rng: np.random.Generator, A: np.ndarray, W: np.ndarray, Acc: np.ndarray,
               dt: float) -> States:
    q = [2 * b for b in _B]  # a step of twice the bound: rounding error within ± the bound
    return np.round(A / q[0]) * q[0], np.round(W / q[1]) * q[1], np.round(Acc / q[2]) * q[2]


def _offset(rng: np.random.Generator, A: np.ndarray, W: np.ndarray, Acc: np.ndarray,
            dt: float) -> States:
    return (A + rng.uniform(-_B[0], _B[0], 2), W + rng.uniform(-_B[1], _B[1], 2),
            Acc + rng.uniform(-_B[2], _B[2], 2))


def _held(rng: np.random.Generator, A: np.ndarray, W: np.ndarray, Acc: np.ndarray,
          dt: float) -> States:
    n, m = len(A), 10

    def e(i: int) -> np.ndarray:
        return np.repeat(rng.uniform(-_B[i], _B[i], (n // m + 1, 2)), m, axis=0)[:n]
    return A + e(0), W + e(1), Acc + e(2)


def _integrated(rng: np.random.Generator, A: np.ndarray, W: np.ndarray, Acc: np.ndarray,
                dt: float) -> States:
    e = _u(rng, 2, Acc)
    z = np.zeros((1, 2))
    Wi = dt * np.concatenate([z, np.cumsum(e[:-1], axis=0)])
    Ai = dt * np.concatenate([z, np.cumsum(Wi[:-1], axis=0)])
    return A + Ai, W + Wi, Acc + e


#: name -> model; the first is errata 9's.
MODELS: dict[str, Model] = {
    "errata 9: all three signals, Table 3.10 bounds": _scaled(1, 1, 1),
    "position only": _scaled(1, 0, 0),
    "velocity only": _scaled(0, 1, 0),
    "acceleration only": _scaled(0, 0, 1),
    "velocity and acceleration": _scaled(0, 1, 1),
    "all three, bounds x 0.1": _scaled(0.1, 0.1, 0.1),
    "all three, bounds x π/180 (converted twice)": _scaled(*(3 * (math.pi / 180,))),
    "quantised to steps of twice the bound": _quantised,
    "one constant offset per run": _offset,
    "each value held for 10 samples": _held,
    "acceleration noise integrated into W and A": _integrated,
}


def exact_states(excitation_type: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """(U, A, W, Acc, dt) of the default identification run with the given excitation."""
    c = IdentifyConfig(excitation=excitation_type)
    U, A, W, Acc = exact_run(c.theta, c.excitation, c.samples, c.rate_hz, c.levels, c.freqs,
                             c.phases, c.posture)
    return U, A, W, Acc, 1.0 / c.rate_hz


def estimates(model: Model, excitation_type: str, seeds: int,
              names: tuple[str, ...] = ("MD", "ED", "SC", "GD", "VD")) -> dict[str, np.ndarray]:
    """Estimates per structure over seeds, (seeds, 5), with the model's noise."""
    U, A, W, Acc, dt = exact_states(excitation_type)
    out: dict[str, list[np.ndarray]] = {k: [] for k in names}
    for seed in range(seeds):
        An, Wn, Accn = model(np.random.default_rng(seed), A, W, Acc, dt)
        s = Samples(An, U, dt, Wn, Accn)
        for k in names:
            reg = STRUCTURES[k](s)
            out[k].append(batch_ls(reg.y, reg.Psi).theta)
    return {k: np.array(v) for k, v in out.items()}
