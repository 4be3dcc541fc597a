"""RotOffset commissioning (appendix B) as the CALIBRATE mode.

The phases are driven at a sequence of fixed field angles (no position feedback), so the rotor is
pulled to each field equilibrium. When it has settled, each equilibrium gives one RotOffset
candidate (:func:`axis_fw.commutation.offset_from_equilibrium`); the average of the N candidates
(taken on the circle of one electrical period) is RotOffset.

A cycle's step is plain functions (:func:`accumulate`, :func:`decides`, :func:`ramp_angle`) that
:class:`Calibrator` runs, and that the compiled quiet slices (``axis_fw.quiet_cycle._application``,
``refuses``) run compiled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from axis_fw.commutation import ELECTRICAL_PERIOD_COUNTS, offset_from_equilibrium

#: Field angles applied in turn [16-bit electrical, multiples of 32 so that the sine table's 11-bit
#: input represents them exactly]: A_f = 4.9 deg, A_f + 90 deg, A_f again, so the
#: rotor swings 15 deg mechanical and returns (N = 3 equilibria are averaged). Each swing rings
#: down with the time constant 2 J_eff / b_h ~ 0.5 s, so one equilibrium takes 2 to 3 s.
CAL_ANGLES: tuple[int, ...] = (896, 17280, 896)
#: Minimum dwell per angle [cycles of 1.5 kHz] (0.7 s, ramp included) and the settling test
#: window (0.3 s, about one period of the ringing).
MIN_DWELL_CYCLES: int = 1050
SETTLE_WINDOW_CYCLES: int = 450
#: Settled when the mean position of two windows in a row moved less than this from the window
#: before [counts]; the candidate is then that window's mean (it averages out resolver noise and ringing).
SETTLE_COUNTS: float = 4.0
#: Give up after this long at one angle [cycles] (8 s).
MAX_DWELL_CYCLES: int = 12000
#: The swing between two angles is a ramp of this long [cycles] (0.5 s).
RAMP_CYCLES: int = 750


def accumulate(cycles: int, window_ref: int, window_sum: float,
               position16: int) -> tuple[int, int, float]:
    """One cycle's count and its position in the settling window: (cycles at this angle, the
    window's first 16-bit position [counts], the sum of the positions since, unwrapped around it
    [counts])."""
    cycles += 1
    if cycles % SETTLE_WINDOW_CYCLES == 1:
        window_sum = 0.0
        window_ref = position16
    window_sum += ((position16 - window_ref + 32768) & 0xFFFF) - 32768
    return cycles, window_ref, window_sum


def decides(cycles: int) -> bool:
    """Whether the cycle counted ``cycles`` (:func:`accumulate`) does more than accumulate: a
    settling window ends (settled or not) or the dwell limit is reached."""
    return cycles % SETTLE_WINDOW_CYCLES == 0 or cycles >= MAX_DWELL_CYCLES


def ramp_angle(step: int, cycles: int, angles: Sequence[int] = CAL_ANGLES) -> int:
    """The field angle to apply at ``cycles`` into ``step`` [16-bit electrical]: the step's angle,
    reached by a slow ramp (:data:`RAMP_CYCLES`) from the previous one (a quasi-static swing rings
    far less than a jump). ``angles``: :data:`CAL_ANGLES`, or the same as an array."""
    last = len(angles) - 1
    target = angles[step if step < last else last]
    if step == 0:
        return target
    prev = angles[step - 1]
    d = ((target - prev + 32768) & 0xFFFF) - 32768
    frac = min(1.0, cycles / RAMP_CYCLES)
    return (prev + int(round(d * frac))) & 0xFFE0


class Calibrator:
    """State of one commissioning run; stepped once per cycle by the Application task."""

    def __init__(self) -> None:
        self.step = 0
        self.cycles = 0
        self._window_sum = 0.0  # sum of the 16-bit positions over the window, unwrapped
        self._window_ref = 0
        self._prev_mean = -1e9
        self._quiet = 0  # consecutive windows that moved less than SETTLE_COUNTS
        self.candidates: list[float] = []
        self.failed = False
        self.done = False

    @property
    def angle16(self) -> int:
        """The field angle to apply now (:func:`ramp_angle`)."""
        return ramp_angle(self.step, self.cycles)

    @property
    def _step_angle(self) -> int:
        return CAL_ANGLES[min(self.step, len(CAL_ANGLES) - 1)]

    def update(self, position16: int) -> None:
        """Advance by one cycle given the filtered position (the 16-bit resolver angle)."""
        if self.done:
            return
        self.cycles, self._window_ref, self._window_sum = accumulate(
            self.cycles, self._window_ref, self._window_sum, position16)
        if not decides(self.cycles):
            return
        if self.cycles % SETTLE_WINDOW_CYCLES == 0:
            mean16 = self._window_ref + self._window_sum / SETTLE_WINDOW_CYCLES
            moved = abs(((mean16 - self._prev_mean + 32768) % 65536) - 32768)
            self._prev_mean = mean16
            self._quiet = self._quiet + 1 if moved <= SETTLE_COUNTS else 0
            if self.cycles >= MIN_DWELL_CYCLES and self._quiet >= 2:
                self.candidates.append(offset_from_equilibrium(mean16, self._step_angle))
                self.step += 1
                self.cycles = 0
                self._prev_mean = -1e9
                self._quiet = 0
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
