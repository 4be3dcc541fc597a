"""The heap reserve of a real-time run (``master.heap_reserve``): while it is entered, new small
objects and glibc heap blocks land in memory that is faulted in already (counted as the thread's
minor page faults, ``getrusage``: outcomes, no timings), and the real-time clocks enter it."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hil.buses import fresh_virtual_channel, open_bus
from hil.clock import RealTimeClock
from hil.rig import Rig
from master.clock import WallClock
from master.heap_reserve import HeapReserve, _glibc

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="minor page faults as Linux counts them")

#: in a fresh interpreter (whose allocator holds no free pools yet): the faults of making about
#: 4 MiB of small objects (tuples of floats) outside the reserve, and inside it
_SMALL_OBJECTS = """
import resource
from master.heap_reserve import HeapReserve
def made():
    f = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
    objects = [(float(i), float(-i)) for i in range(60_000)]
    n = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - f
    del objects
    return n
outside = min(made() for _ in range(2))
with HeapReserve():
    inside = made()
print(outside, inside)
"""


def _fresh(script: str) -> tuple[int, int]:
    """The two fault counts ``script`` prints, run in a fresh interpreter (this one's allocators
    hold whatever earlier tests freed)."""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, timeout=120)
    outside, inside = map(int, out.stdout.split())
    return outside, inside


def test_new_small_objects_take_no_fresh_pages_inside_the_reserve() -> None:
    """The same small objects made outside the reserve fault in hundreds of pages (the reference:
    the allocator returns emptied arenas to the system, so every fresh batch faults again);
    inside it, under a tenth of that."""
    outside, inside = _fresh(_SMALL_OBJECTS)
    assert outside > 300
    assert inside < outside / 10


#: in a fresh interpreter (whose heap holds no large free block yet): the faults of writing an
#: 8 MiB malloc'd block outside the reserve and inside it
_HEAP_BLOCK = """
import ctypes, resource
from master.heap_reserve import HeapReserve, _glibc
libc = _glibc()
def written_block():
    f = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
    p = libc.malloc(8 << 20)
    ctypes.memset(p, 1, 8 << 20)
    n = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - f
    libc.free(p)
    return n
outside = written_block()
with HeapReserve():
    inside = written_block()
print(outside, inside)
"""


@pytest.mark.skipif(_glibc() is None, reason="glibc's malloc")
def test_a_heap_block_takes_no_fresh_pages_inside_the_reserve() -> None:
    """An 8 MiB malloc'd block, written, faults in its 2048 pages outside the reserve (glibc maps
    it afresh and unmaps it on free); inside, it comes from the heap the reserve touched: under a
    tenth. In a fresh interpreter, so that no earlier test's freed heap serves it."""
    outside, inside = _fresh(_HEAP_BLOCK)
    assert outside > 1500
    assert inside < outside / 10


def test_leaving_releases_what_it_kept() -> None:
    """Inside, one small object per 256 KiB of the reserve keeps its arena; leaving lets them go
    (and entering twice keeps one set)."""
    r = HeapReserve(arena_bytes=4 << 20)
    with r:
        kept = len(r.kept)
        assert 4 <= kept <= 64
        with r:
            assert len(r.kept) == kept
    assert r.kept == [] and not r.active


def test_the_real_time_clocks_enter_the_reserve_for_the_run() -> None:
    """The rig's real-time clock and the master's wall clock hold a reserve entered within
    ``paced()`` and left after it."""
    ch = fresh_virtual_channel()
    buses = [open_bus("virtual", ch) for _ in range(2)]
    try:
        for clock in (WallClock(), RealTimeClock(Rig(buses))):
            assert not clock.heap.active
            with clock.paced():
                assert clock.heap.active and clock.heap.kept
            assert not clock.heap.active and clock.heap.kept == []
    finally:
        for b in buses:
            b.shutdown()
