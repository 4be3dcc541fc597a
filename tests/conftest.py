from __future__ import annotations

import pytest

from axis_fw.board import Board
from axis_fw.firmware import AxisFirmware
from tests.helpers import FixedRdc


@pytest.fixture
def rdc() -> FixedRdc:
    return FixedRdc(0)


@pytest.fixture
def dut(rdc: FixedRdc) -> AxisFirmware:
    """An axis firmware (node 1) on a board whose resolver reads ``rdc.value``."""
    board = Board()
    board.rdc = rdc
    fw = AxisFirmware(1, board)
    fw.tx.clear()
    return fw
