"""Virtual clocks for the master: lockstep (as fast as possible) and real time (paced).

Both count the rig's MSRC ticks. Like simpy's environments, the real-time clock differs only in
pacing: it waits until the wall clock catches up and raises ClockOverrunError if the emulation
falls too far behind.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Iterator

from hil.plant import Plant
from hil.rig import Rig
from master.clock import FINE_SLEEP_S
from master.gc_pacing import GcPacing
from master.heap_reserve import HeapReserve
from master.rtstats import RtStats, WorkMeter
from protocol.errors import ClockOverrunError
from protocol.timing import SLICES_PER_CYCLE, TICK_HZ, TICK_S


def spin_until(t_s: float) -> None:
    """Wait on the CPU until the wall clock (``time.monotonic``) reaches ``t_s`` [s].

    :class:`RealTimeClock` waits so, instead of sleeping, for the last stretch of each of its
    waits (at most :data:`master.clock.FINE_SLEEP_S`; longer waits sleep on the event loop until
    then). A thread that sleeps gives its CPU away: other processes run there (in a VM the
    virtual CPU halts and the host runs other work on the core), and the loop's work after the
    wake-up starts on cold caches. Measured in real-time movements runs on this project's 2-core
    development VM: the 1 ms after a SYNC took 2-4 times its median CPU time (1.7-3 ms against
    0.5-0.7) in a few periods of every run, without a page fault or a preemption, each an
    ``rt_missed_work`` (3-47 a run, load 1-3). Sleeping only before the master's wake-ups did not
    help (1-47); waiting hot throughout, 0 in each of 5 runs at load 1.8-3, and a tenth of the host
    misses. The wait is slack, not the emulation's work: the meter starts after it
    (``master.rtstats.WorkMeter.on_time``). The price: a real-time run keeps one core busy."""
    while time.monotonic() < t_s:
        pass


class LockstepClock:
    """The master's sleep runs the rig up to the wake-up time; virtual time never goes back."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig

    def now(self) -> float:
        return self.rig.now * TICK_S

    async def sleep_until(self, t_s: float) -> None:
        target = int(round(t_s * TICK_HZ))
        if target > self.rig.now:
            self.rig.advance_to(target)
        await asyncio.sleep(0)


class RealTimeClock:
    """The rig advanced in small chunks, paced to the wall clock.

    :attr:`stats` keeps the rig's side of the measurements: the lag behind the wall clock after
    each chunk, and a missed deadline for every chunk that ends more than ``deadline_s`` behind,
    the host's or the emulation's own work (:attr:`meter`, ``master.rtstats.WorkMeter``).
    Within ``with clock.paced():`` the garbage collector runs only in the time the clock would
    wait (:mod:`master.gc_pacing`), and the memory the run grows into is faulted in beforehand
    (:mod:`master.heap_reserve`). It waits on the CPU, not asleep (:func:`spin_until`).
    """

    def __init__(self, rig: Rig, chunk_s: float = 0.001, max_lag_s: float = 0.05,
                 deadline_s: float = SLICES_PER_CYCLE * TICK_S) -> None:
        self.rig = rig
        self.chunk_s = chunk_s
        self.max_lag_s = max_lag_s
        self.deadline_s = deadline_s
        self.stats = RtStats()
        self.meter = WorkMeter()
        self.gc = GcPacing()
        self.heap = HeapReserve()
        # load the plant's compiled kernels (numba: from its disk cache, or compiled) before the
        # clock starts, on a throwaway plant: the first step would otherwise be ~1 s late
        Plant(rig.params).step(2 * TICK_S, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
        self._t0 = time.monotonic() - rig.now * TICK_S
        self._anchored = True  #: the wall clock runs (False: from the next sleep on, paced())

    def now(self) -> float:
        return self.rig.now * TICK_S

    def _anchor(self) -> None:
        """Start the wall clock at the rig's present time: on time from here."""
        self._t0 = time.monotonic() - self.rig.now * TICK_S
        self.meter.on_time(self.now())
        self._anchored = True

    @contextlib.contextmanager
    def paced(self) -> Iterator[None]:
        """The run: memory reserved (:attr:`heap`), the garbage collector paced (:attr:`gc`), and
        the wall clock anchored at the rig's present time when the master first waits on the clock
        (:meth:`sleep_until`): the start-up before it (the reserve, the collector's start-up
        collection, the event loop's creation, the master's first step) has no deadline, and is no
        deadline's miss."""
        with self.heap, self.gc:
            self._anchored = False
            yield

    def wall_s(self) -> float:
        """The wall clock since the start [s]."""
        return time.monotonic() - self._t0 if self._anchored else self.now()

    async def sleep_until(self, t_s: float) -> None:
        if not self._anchored:
            self._anchor()
        target = int(round(t_s * TICK_HZ))
        chunk = max(1, int(round(self.chunk_s * TICK_HZ)))
        while self.rig.now < target:
            self.rig.advance_to(min(target, self.rig.now + chunk))
            lag = (time.monotonic() - self._t0) - self.now()
            self.stats.lag(max(0.0, lag))
            if lag > self.deadline_s:
                self.stats.miss(self.meter.overrun_s(self.now()) > self.deadline_s)
            if lag > self.max_lag_s:
                raise ClockOverrunError(
                    f"Simulation too slow for real time: {lag * 1000:.1f} ms behind the wall clock"
                )
            ahead = self.now() - (time.monotonic() - self._t0)
            if ahead > 0:
                self.gc.idle(ahead)  # the loop's own work, in its slack
                ahead = self.now() - (time.monotonic() - self._t0)
            # still ahead: it waits until the rig's present time, on time from there (waking
            # late is the host's); not ahead (behind, or the slack spent collecting): it is not
            sleeps = ahead > 0
            if ahead > FINE_SLEEP_S:
                await asyncio.sleep(ahead - FINE_SLEEP_S)
                ahead = self.now() - (time.monotonic() - self._t0)
            if ahead > 0:  # the last stretch precisely (epoll waits whole milliseconds), hot
                spin_until(self._t0 + self.now())
            if sleeps:
                self.meter.on_time(self.now())
            await asyncio.sleep(0)
