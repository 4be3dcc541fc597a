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


@pytest.fixture(autouse=True)
def no_bus_left_open(monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """Guard (as python-can's conftest): a test must shut down every bus it opens."""
    from can.interfaces.virtual import VirtualBus

    opened: list[VirtualBus] = []
    original = VirtualBus.__init__

    def tracking_init(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        original(self, *args, **kwargs)
        opened.append(self)

    monkeypatch.setattr(VirtualBus, "__init__", tracking_init)
    yield
    left = [b for b in opened if not b._is_shutdown]
    for b in left:
        b.shutdown()
    assert not left, f"{len(left)} virtual bus(es) left open by the test"
