"""16-bit resolver + RDC with bounded noise in the low bits (chapter 5: the lowest 3 bits lost)."""

from __future__ import annotations

import math

import numpy as np

from hil.plant.equations import shared

COUNTS_PER_TURN: int = 65536
#: Counts per radian of shaft angle.
COUNTS_PER_RAD: float = COUNTS_PER_TURN / (2 * math.pi)
_BLOCK = 8192


@shared
def reading(angle_rad: float, noise_counts: int) -> int:
    """The RDC's 16-bit word [counts] at shaft angle ``angle_rad``: rounded to the nearest count,
    plus ``noise_counts``, wrapped to 0..65535 (one turn)."""
    return (int(math.floor(angle_rad * COUNTS_PER_RAD + 0.5)) + noise_counts) & 0xFFFF


class Resolver:
    """Reads a shaft angle as 16-bit counts; noise is an integer uniform in ±2^(bits-1)."""

    def __init__(self, noise_bits: int, rng: np.random.Generator) -> None:
        if not 0 <= noise_bits <= 8:
            raise ValueError(f"noise_bits must be 0..8, got {noise_bits}")
        self.amplitude = (1 << (noise_bits - 1)) if noise_bits > 0 else 0  #: [counts]
        self._rng = rng
        self._noise: list[int] = []
        #: the same block as an array, for the compiled quiet cycles (``hil.quiet_run``), which
        #: take their readings' noise from it and advance ``_i``
        self.noise_block: np.ndarray = np.zeros(0, dtype=np.int64)
        self._i = 0

    def read(self, angle_rad: float) -> int:
        """One reading [counts] at ``angle_rad`` (:func:`reading`, with the next noise value)."""
        noise = 0
        if self.amplitude:
            if self._i >= len(self._noise):
                a = self.amplitude
                self.noise_block = self._rng.integers(-a, a + 1, size=_BLOCK)
                self._noise = self.noise_block.tolist()
                self._i = 0
            noise = self._noise[self._i]
            self._i += 1
        return reading(angle_rad, noise)
