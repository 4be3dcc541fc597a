"""Table 5.2: 11-to-8-bit submodulation."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from axis_fw.submodulation import D_MAX, PATTERN, smpvs

#: Table 5.2 transcribed column by column: the SMPVs (1-based) that get +1 for each residual.
TABLE_5_2 = {
    0: set(),
    1: {1},
    2: {1, 5},
    3: {1, 4, 7},
    4: {1, 3, 5, 7},
    5: {1, 2, 4, 5, 7},
    6: {1, 2, 3, 5, 6, 7},
    7: {1, 2, 3, 4, 5, 6, 7},
}


def test_pattern_is_table_5_2_for_all_residuals() -> None:
    """For every residual r, exactly the SMPVs that Table 5.2 stars get +1 (errata 19)."""
    for r in range(8):
        d = 100 * 8 + r
        got = smpvs(d)
        plus = {j + 1 for j, v in enumerate(got) if v == 100 + 1}
        assert plus == TABLE_5_2[r]
        assert all(v in (100, 101) for v in got)
        assert sum(PATTERN[r]) == r
        assert PATTERN[r][7] == 0  # SMPV(8) never gets the +1


@given(st.integers(min_value=0, max_value=D_MAX))
def test_smpv_mean_is_demand_over_8(d: int) -> None:
    """The eight SMPVs average to the 11-bit demand / 8, and fit 8 bits."""
    v = smpvs(d)
    assert len(v) == 8
    assert sum(v) == d  # mean = d / 8 exactly
    assert all(0 <= x <= 255 for x in v)


def test_out_of_range_demands_clamp() -> None:
    assert smpvs(-5) == (0,) * 8
    assert sum(smpvs(5000)) == D_MAX
