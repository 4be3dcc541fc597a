"""hil.parallel: the free-core policy the figures and the stop runs share, and its spawned map."""

from __future__ import annotations

import math
import os

import pytest

from hil import parallel


def _pid(_: int) -> int:
    return os.getpid()


def test_map_spawned_keeps_the_order_and_runs_elsewhere() -> None:
    """Two workers: the results in the order of the items, computed in other processes."""
    assert parallel.map_spawned(math.factorial, [5, 3, 10, 0], n=2) == [120, 6, 3628800, 1]
    pids = parallel.map_spawned(_pid, list(range(4)), n=2)
    assert os.getpid() not in pids


def test_one_worker_or_one_item_runs_here() -> None:
    """One worker, or a single item: no process is started."""
    assert parallel.map_spawned(_pid, [0, 1], n=1) == [os.getpid()] * 2
    assert parallel.map_spawned(_pid, [0], n=2) == [os.getpid()]


@pytest.mark.parametrize(("cores", "load", "expected"),
                         [(2, 0.2, 2), (2, 1.4, 2), (2, 1.6, 1), (2, 3.0, 1), (1, 0.0, 1), (8, 0.0, 2)])
def test_workers_two_only_with_a_core_free(monkeypatch: pytest.MonkeyPatch, cores: int,
                                           load: float, expected: int) -> None:
    """Two processes where the load average (this process's own work counted) leaves a core
    free by half a core, else one; never more than two."""
    monkeypatch.setattr(os, "cpu_count", lambda: cores)
    monkeypatch.setattr(os, "getloadavg", lambda: (load, load, load))
    assert parallel.workers() == expected
