"""RotOffset commissioning (appendix B) as the CALIBRATE mode.

The phases are driven at a sequence of fixed field angles (no position feedback), so the rotor is
pulled to each field equilibrium. When it has settled, each equilibrium gives one RotOffset
candidate (:func:`axis_fw.commutation.offset_from_equilibrium`); the average of the N candidates
(taken on the circle of one electrical period) is RotOffset.
"""

from __future__ import annotations

import math

from axis_fw.commutation import ELECTRICAL_PERIOD_COUNTS, offset_from_equilibrium

#: Field angles applied in turn [16-bit electrical]: A_f = 5 deg, then +-90 deg around it, so the
#: rotor swings at most 15 deg mechanical from its start and returns.
CAL_ANGLES: tuple[int, ...] = (910, 17294, 910, 50062, 910)
#: Minimum dwell per angle [cycles of 1.5 kHz] (0.4 s) and the settling test window (0.1 s).
MIN_DWELL_CYCLES: int = 600
SETTLE_WINDOW_CYCLES: int = 150
#: Settled when the position moved less than this over the window [counts].
SETTLE_COUNTS: int = 6
#: Give up after this long at one angle [cycles] (4 s).
MAX_DWELL_CYCLES: int = 6000


class Calibrator:
    """State of one commissioning run; stepped once per cycle by the Application task."""

    def __init__(self) -> None:
        self.step = 0
        self.cycles = 0
        self.window_start_pos = 0
        self.candidates: list[float] = []
        self.failed = False
        self.done = False

    @property
    def angle16(self) -> int:
        return CAL_ANGLES[min(self.step, len(CAL_ANGLES) - 1)]

    def update(self, position16: int, position_unwrapped: int) -> None:
        """Advance by one cycle given the filtered position."""
        if self.done:
            return
        self.cycles += 1
        if self.cycles % SETTLE_WINDOW_CYCLES == 1:
            self.window_start_pos = position_unwrapped
        if self.cycles >= MIN_DWELL_CYCLES and self.cycles % SETTLE_WINDOW_CYCLES == 0:
            if abs(position_unwrapped - self.window_start_pos) <= SETTLE_COUNTS:
                self.candidates.append(offset_from_equilibrium(position16, self.angle16))
                self.step += 1
                self.cycles = 0
                if self.step >= len(CAL_ANGLES):
                    self.done = True
                return
        if self.cycles >= MAX_DWELL_CYCLES:
            self.failed = True
            self.done = True

    def result(self) -> int:
        """RotOffset [counts]: circular mean of the candidates over one electrical period."""
        period = ELECTRICAL_PERIOD_COUNTS
        s = sum(math.sin(2 * math.pi * c / period) for c in self.candidates)
        c_ = sum(math.cos(2 * math.pi * c / period) for c in self.candidates)
        mean = (math.atan2(s, c_) / (2 * math.pi)) * period
        return int(round(mean % period)) & 0xFFFF
