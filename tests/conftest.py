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


#: The files that take longest here (10-25 s each: module fixtures of many runs, subprocesses, a
#: browser, wall-clock rigs), measured with --durations. Under pytest-xdist they are handed out
#: first, so that no worker starts one of them when the other has run out of files (longest
#: first); in one process the order is pytest's own.
LONGEST_FIRST = ("test_stops.py", "test_view_browser.py", "test_nothing_lost.py", "test_pytest_plugin.py",
                 "test_conformance.py", "test_conformance_generic.py", "test_live_faults.py",
                 "test_cross_process.py", "test_generic_modes.py", "test_ij_csp_run.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    # a stable sort: each file's tests stay together and in their order (every worker collects
    # the same list, as xdist requires)
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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
