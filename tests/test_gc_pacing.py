"""master.gc_pacing: the cyclic collector runs only where the real-time loop would wait.

Checked against CPython's own collector (gc.callbacks report every collection it runs)."""

from __future__ import annotations

import gc
import weakref
from collections.abc import Iterator

import pytest

from master.gc_pacing import GcPacing


class Node:
    def __init__(self) -> None:
        self.other: Node | None = None


def cycle() -> weakref.ref[Node]:
    """Two objects that only a collection can free; a weak reference tells whether it did."""
    a, b = Node(), Node()
    a.other, b.other = b, a
    return weakref.ref(a)


@pytest.fixture
def collections() -> Iterator[list[int]]:
    seen: list[int] = []

    def cb(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            seen.append(info["generation"])

    gc.callbacks.append(cb)
    yield seen
    gc.callbacks.remove(cb)


def test_no_automatic_collection_while_paced(collections: list[int]) -> None:
    threshold = gc.get_threshold()[0]
    with GcPacing():
        collections.clear()
        garbage = [cycle() for _ in range(5 * threshold)]  # far past the gen-0 threshold
        assert collections == []
        assert all(r() is not None for r in garbage)  # nobody collected them
    assert gc.isenabled()


def test_idle_collects_the_young_generations_only_with_slack(collections: list[int]) -> None:
    with GcPacing(min_slack_s=0.001, batch=10) as pacing:
        collections.clear()
        refs = [cycle() for _ in range(50)]
        pacing.idle(0.0005)  # not enough slack: nothing
        assert collections == [] and all(r() is not None for r in refs)
        pacing.idle(0.002)
        assert collections == [1]  # generations 0 and 1, never a full collection
        assert all(r() is None for r in refs)
        assert pacing.collections == 1 and pacing.max_pause_s > 0


def test_start_up_objects_are_frozen_and_restored() -> None:
    was = gc.isenabled()
    with GcPacing():
        assert gc.get_freeze_count() > 0
        assert not gc.isenabled()
    assert gc.get_freeze_count() == 0
    assert gc.isenabled() == was


def test_the_collector_stays_off_if_it_was_off() -> None:
    gc.disable()
    try:
        with GcPacing():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_idle_collects_young_objects_that_old_ones_dying_hide_from_the_count(
        collections: list[int]) -> None:
    """The collector's count is allocations less deallocations: old objects dying as fast as
    young ones are made (the rig's plan cache: one in, the oldest out) keep it at 0 while the
    young generation fills. Past ``interval_s`` since the last young collection, :meth:`idle`
    collects anyway; before it, it waits for the count."""
    wall = [0.0]
    old = [[k] for k in range(400)]  # containers alive before the run: frozen on entering
    with GcPacing(min_slack_s=0.001, batch=200, interval_s=0.005, clock_s=lambda: wall[0]) as p:
        p.idle(0.002)  # the first idle collects (nothing yet): the interval starts
        collections.clear()
        refs = []
        for _ in range(100):
            refs.append(cycle())  # two young containers ...
            old.pop()  # ... and an old one gone: the count moves by +1 only
            old.pop()
        assert gc.get_count()[0] < 200
        wall[0] += 0.004
        p.idle(0.002)  # within the interval, under the batch: not yet
        assert collections == [] and all(r() is not None for r in refs)
        wall[0] += 0.002
        p.idle(0.002)
        assert collections == [1] and all(r() is None for r in refs)
