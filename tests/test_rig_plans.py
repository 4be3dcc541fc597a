"""The rig's duty plans (``Rig._plan``): each interval's duties as the board computes them from
the SMPV counts (count / 256, ``axis_fw.board.Board.duties``), sharing one float per count so a
new plan allocates no floats (the real-time run's memory growth and page faults)."""

from __future__ import annotations

from collections import OrderedDict
from types import SimpleNamespace
from typing import Any

from axis_fw.submodulation import SMPV_TABLE
from hil.rig import PLAN_CACHE_SIZE, Rig


def _planner() -> Any:
    """A stand-in with just the rig's plan caches."""
    return SimpleNamespace(_plans=OrderedDict(), _last_plan={})


def _fw(node_id: int, sets: list[tuple[int, ...]]) -> Any:
    """A stand-in firmware, outputs on, whose front SMPV buffer holds ``sets`` (slices 1..15
    read the front buffer)."""
    return SimpleNamespace(node_id=node_id, board=SimpleNamespace(outputs_enabled=True),
                           _smb_front=sets, _smb_back=sets)


def test_plan_is_the_boards_duties_per_interval() -> None:
    """Every interval's duties equal count / 256 per phase (the board's formula, by hand), for
    SMPV rows of the table and for counts outside it."""
    rows = [SMPV_TABLE[0], SMPV_TABLE[700], SMPV_TABLE[-1]]
    odd = [(256, 0, 1, 2, 3, 4, 5, 6), (300, -1, 7, 8, 9, 10, 11, 12), tuple(range(8))]
    for sets in (rows, odd):
        plan = Rig._plan(_planner(), _fw(1, sets), 1)
        assert plan == [(sets[0][k] / 256.0, sets[1][k] / 256.0, sets[2][k] / 256.0)
                        for k in range(8)]


def test_new_plans_share_one_float_per_count() -> None:
    """Two plans from different SMPV sets hold the same float object for the same count: a new
    plan allocates no floats."""
    planner = _planner()
    a = Rig._plan(planner, _fw(1, [SMPV_TABLE[10], SMPV_TABLE[20], SMPV_TABLE[30]]), 1)
    b = Rig._plan(planner, _fw(2, [SMPV_TABLE[30], SMPV_TABLE[20], SMPV_TABLE[10]]), 1)
    assert a is not b
    for pa, pb in zip(a, b):
        assert pa is not None and pb is not None
        assert pb[1] is pa[1]  # phase 2's counts are the same row in both
        assert pb[0] is pa[2]
    assert len(planner._plans) == 2 <= PLAN_CACHE_SIZE
