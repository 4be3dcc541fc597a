"""Appendix B sine table (errata 18) against numpy at every index."""

from __future__ import annotations

import numpy as np

from axis_fw.sine_table import ANGLES_PER_TURN, FULL_SCALE, QUARTER, TABLE, sine11, sine16


def test_table_entries_match_numpy() -> None:
    """Every ROM entry is round(32767 sin(90 deg i/512)) within 1 LSB."""
    i = np.arange(QUARTER + 1)
    ref = FULL_SCALE * np.sin(0.5 * np.pi * i / QUARTER)
    assert len(TABLE) == QUARTER + 1
    assert np.max(np.abs(np.array(TABLE) - ref)) <= 1.0


def test_folded_sine_matches_numpy_at_every_angle() -> None:
    """The folding algorithm (with 'half - number') gives sin within 1 LSB at all 2048 angles."""
    a = np.arange(ANGLES_PER_TURN)
    ref = FULL_SCALE * np.sin(2 * np.pi * a / ANGLES_PER_TURN)
    got = np.array([sine11(int(x)) for x in a])
    assert np.max(np.abs(got - ref)) <= 1.0


def test_quarter_minus_number_would_be_wrong() -> None:
    """The printed fold 'quarter - number' breaks the second quadrant (why errata 18 exists)."""
    n = 600  # 105.5 deg
    wrong = TABLE[min(max(QUARTER - n, 0), QUARTER)]
    assert abs(wrong - FULL_SCALE * np.sin(2 * np.pi * n / 2048)) > 1000
    assert abs(sine11(n) - FULL_SCALE * np.sin(2 * np.pi * n / 2048)) <= 1


def test_sine16_uses_top_11_bits() -> None:
    assert sine16(0x4000) == FULL_SCALE
    assert sine16(0xC000) == -FULL_SCALE
    assert sine16(0x401F) == sine16(0x4000)
