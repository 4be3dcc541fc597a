"""Sine look-up table of appendix B (with errata 18).

Layout chosen (the thesis states the size inconsistently): the input is a 16-bit angle (65536 per
turn); it is right-shifted to an 11-bit angle (2048 per turn, 0.176 deg). A quarter-wave table of
``QUARTER + 1 = 513`` entries covers 0..90 deg inclusive; the other quadrants fold onto it:

* if the 11-bit angle is at least half (1024 = 180 deg): subtract half, sign = -1;
* if it is then above quarter (512 = 90 deg): angle = half - angle   (errata 18: *half*, not quarter).

Output is signed Q15 (full scale 32767), which is within 1 LSB of ``round(32767 sin x)`` at every one
of the 2048 angles (tested against numpy).

:func:`sine11` and :func:`sine16` are the one implementation: the Python tasks call them with the
ROM's tuple, the compiled quiet slices (``axis_fw.quiet_cycle``) call the same functions compiled,
with the ROM as an array (``table``), which is faster there than a tuple of 513 constants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

#: Output full scale (Q15).
FULL_SCALE: int = 32767
#: 11-bit angles per turn.
ANGLES_PER_TURN: int = 2048
HALF: int = ANGLES_PER_TURN // 2
QUARTER: int = ANGLES_PER_TURN // 4

#: The ROM: round(32767 * sin(90 deg * i / 512)) for i = 0..512.
TABLE: tuple[int, ...] = tuple(
    int(round(FULL_SCALE * math.sin(0.5 * math.pi * i / QUARTER))) for i in range(QUARTER + 1)
)


def sine11(angle11: int, table: Sequence[int] = TABLE) -> int:
    """Q15 sine of an 11-bit angle (0..2047 = 0..360 deg), by the folding algorithm of appendix B
    (``table``: :data:`TABLE`, or the same values as an array)."""
    n = angle11 & (ANGLES_PER_TURN - 1)
    sign = 1
    if n >= HALF:
        n -= HALF
        sign = -1
    if n > QUARTER:
        n = HALF - n
    return sign * table[n]


def sine16(angle16: int, table: Sequence[int] = TABLE) -> int:
    """Q15 sine of a 16-bit angle (right-shifted to 11 bits first)."""
    return sine11((angle16 & 0xFFFF) >> 5, table)
