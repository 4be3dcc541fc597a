"""Differentiation of position-only data (section 3.5.5.1).

The non-recursive differentiating filter of Eq 3-30 with errata 6:

    h(0) = 0,  h(k) = (2 f_c / k) cos(2π k f_c/f_s) - (f_s / (π k²)) sin(2π k f_c/f_s),

applied as y(n) = Σ_{k=-N..N} h(k) x(n-k) (non-causal), length 61 (N = 30), times a Kaiser window
β = 4, cut-off 30 Hz. Applied twice for accelerations. The ends are padded by odd reflection about
the end samples (x(-j) = 2 x(0) - x(j)), which keeps the local slope, so no sample is lost.
A Savitzky-Golay differentiator is provided for comparison.
"""

from __future__ import annotations

import numpy as np


def differentiator_taps(fs_hz: float, fc_hz: float = 30.0, length: int = 61, beta: float = 4.0
                        ) -> np.ndarray:
    """h(k) for k = -N..N (index j = k + N), windowed."""
    if length % 2 != 1 or length < 3:
        raise ValueError(f"length must be odd and >= 3, got {length}")
    if not 0 < fc_hz < fs_hz / 2:
        raise ValueError(f"cut-off must be in (0, fs/2), got {fc_hz} Hz at fs = {fs_hz} Hz")
    N = length // 2
    k = np.arange(-N, N + 1, dtype=float)
    h = np.zeros(length)
    nz = k != 0
    kk = k[nz]
    w = 2 * np.pi * kk * fc_hz / fs_hz
    h[nz] = (2 * fc_hz / kk) * np.cos(w) - (fs_hz / (np.pi * kk**2)) * np.sin(w)
    return h * np.kaiser(length, beta)


def frequency_response(taps: np.ndarray, fs_hz: float, f_hz: np.ndarray) -> np.ndarray:
    """H(e^{jωT}) = Σ h(k) e^{-jωkT} at frequencies ``f_hz`` (compare with jω)."""
    N = len(taps) // 2
    k = np.arange(-N, N + 1)
    w = 2 * np.pi * np.asarray(f_hz)[:, None] / fs_hz
    return np.asarray((taps[None, :] * np.exp(-1j * w * k[None, :])).sum(axis=1))


def differentiate(x: np.ndarray, fs_hz: float, fc_hz: float = 30.0, length: int = 61,
                  beta: float = 4.0) -> np.ndarray:
    """Derivative of ``x`` (along axis 0) by the Eq 3-30 filter, non-causal, same length."""
    return apply_noncausal(differentiator_taps(fs_hz, fc_hz, length, beta), x)


def apply_noncausal(taps: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y(n) = Σ_{k=-N..N} h(k) x(n-k) along axis 0, same length, ends padded by odd reflection."""
    N = len(taps) // 2
    x = np.asarray(x, dtype=float)
    if x.shape[0] <= N:
        raise ValueError(f"need more than {N} samples, got {x.shape[0]}")
    head = 2 * x[:1] - x[N:0:-1]
    tail = 2 * x[-1:] - x[-2:-N - 2:-1]
    xp = np.concatenate([head, x, tail], axis=0)
    if x.ndim == 1:
        return np.convolve(xp, taps, mode="valid")
    return np.stack([np.convolve(xp[:, j], taps, mode="valid") for j in range(x.shape[1])], axis=1)


def savgol_differentiate(x: np.ndarray, fs_hz: float, window: int = 21, order: int = 3,
                         deriv: int = 1) -> np.ndarray:
    """Savitzky-Golay derivative (for comparison with Eq 3-30)."""
    from scipy import signal  # here: scipy.signal imports scipy.stats, a second the run need not pay

    return np.asarray(signal.savgol_filter(x, window, order, deriv=deriv, delta=1.0 / fs_hz, axis=0,
                                           mode="interp"))


def smoothing_taps(fs_hz: float, fc_hz: float = 30.0, length: int = 61, beta: float = 4.0
                   ) -> np.ndarray:
    """The even (smoothing) counterpart of Eq 3-30 (Eq 3-24): an ideal low-pass up to f_c,
    h(0) = 2 f_c/f_s, h(k) = sin(2π k f_c/f_s)/(π k), Kaiser-windowed, unit gain at DC."""
    if not 0 < fc_hz < fs_hz / 2:
        raise ValueError(f"cut-off must be in (0, fs/2), got {fc_hz} Hz at fs = {fs_hz} Hz")
    N = length // 2
    k = np.arange(-N, N + 1, dtype=float)
    h = np.where(k == 0, 2 * fc_hz / fs_hz,
                 np.sin(2 * np.pi * k * fc_hz / fs_hz) / (np.pi * np.where(k == 0, 1.0, k)))
    h = h * np.kaiser(length, beta)
    return np.asarray(h / h.sum())


def smooth(x: np.ndarray, fs_hz: float, fc_hz: float = 30.0, length: int = 61, beta: float = 4.0
           ) -> np.ndarray:
    """Zero-phase low-pass of ``x`` (along axis 0), odd-reflection padding, same length."""
    return apply_noncausal(smoothing_taps(fs_hz, fc_hz, length, beta), x)
