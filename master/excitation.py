"""Excitation inputs for identification (section 3.5.2, errata 8) and the energy profile (Eq 3-22).

Types I and III follow the text; II and IV are this project's (Fig 3.2 is lost):

* I   square wave: +L for the first half period, -L for the second;
* II  sine wave: L sin(2π f t);
* III pulse train: +L for the first 1/8 of each period, -L for 1/8 starting at half period, else 0
      (a weak excitation, as the thesis finds type III to be);
* IV  staircase: L, L/2, -L, -L/2, each for a quarter period (zero mean, "generally enough").

Levels are fractions of the input range 30720 counts (Table 3.3); each joint has its own level,
frequency and phase (a phase in [0, 1) of a period).
"""

from __future__ import annotations

import numpy as np

#: Full input range [counts] (Table 3.3).
INPUT_RANGE: float = 30720.0
TYPES: tuple[str, ...] = ("I", "II", "III", "IV")


def waveform(kind: str, t_s: np.ndarray, freq_hz: float, phase: float = 0.0) -> np.ndarray:
    """Unit-amplitude excitation of type ``kind`` at times ``t_s``."""
    if kind not in TYPES:
        raise ValueError(f"excitation type must be one of {', '.join(TYPES)}, got {kind!r}")
    if freq_hz <= 0:
        raise ValueError(f"frequency must be > 0, got {freq_hz}")
    x = np.mod(np.asarray(t_s) * freq_hz + phase, 1.0)
    if kind == "I":
        return np.where(x < 0.5, 1.0, -1.0)
    if kind == "II":
        return np.sin(2 * np.pi * x)
    if kind == "III":
        return np.where(x < 0.125, 1.0, np.where((x >= 0.5) & (x < 0.625), -1.0, 0.0))
    levels = np.array([1.0, 0.5, -1.0, -0.5])
    return np.asarray(levels[np.minimum((x * 4).astype(int), 3)])


def excitation(kind: str, n: int, dt: float, levels: tuple[float, float],
               freqs: tuple[float, float], phases: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Input sequence U (n, 2) [counts], sampled at k Δt and held over each sample."""
    t = np.arange(n) * dt
    return np.stack([levels[j] * INPUT_RANGE * waveform(kind, t, freqs[j], phases[j])
                     for j in range(2)], axis=1)


def energy_profile(U: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Eq 3-22: cumulative Σ_k Σ_i U_i(k) [A_i(k+1) - A_i(k)] (work in input-count units)."""
    dA = A[1:] - A[:-1]
    n = min(len(U), len(dA))
    return np.asarray(np.cumsum(np.sum(U[:n] * dA[:n], axis=1)))
