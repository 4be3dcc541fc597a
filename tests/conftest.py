from __future__ import annotations

import os

import pytest

from axis_fw.board import Board
from axis_fw.firmware import AxisFirmware
from tests.helpers import FixedRdc


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto`` (pyproject's addopts): two worker processes on a machine with two cores or
    more (this project's have two; more would only contend, as ``hil.parallel.MAX_WORKERS``) for
    a run of more than one test file; none (the tests in this process, as ``-n 0``) on one core
    or for one file (``--dist loadfile`` would give it to one worker: only their start-up more).
    Measured here, 2 cores: the quick suite in 132 s against 238 s in one process, the machine
    shared (load average 0.7-2.2)."""
    from hil.parallel import MAX_WORKERS

    cores = os.cpu_count() or 1
    files = {arg.split("::")[0] for arg in config.args}
    if cores < 2 or (len(files) == 1 and os.path.isfile(next(iter(files)))):
        return 0
    return min(MAX_WORKERS, cores)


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
