"""The master's notion of time. The master's code is identical in lockstep and real time; only the
clock object it is given differs (the one-process lockstep one lives in ``hil``, the cross-process
one in :mod:`master.lockstep`)."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Iterator
from typing import Protocol

from master.gc_pacing import GcPacing
from master.heap_reserve import HeapReserve
from master.rtstats import WorkMeter


class Clock(Protocol):
    """What the master needs of a clock (seconds since the clock's start)."""

    def now(self) -> float: ...

    async def sleep_until(self, t_s: float) -> None: ...


#: Below this much wall time left, :meth:`WallClock.sleep_until` sleeps in the thread (precise to
#: tens of microseconds) instead of on the event loop (whose epoll timeouts are whole milliseconds).
FINE_SLEEP_S: float = 0.0015


class WallClock:
    """Real time, for real axis boards or a rig paced to the wall clock.

    ``time_scale`` S runs protocol time at S x the wall clock (slow motion for a slow machine or a
    VM: every period, heartbeat, timeout and window stretches by 1/S); 1.0 for real boards.
    """

    def __init__(self, time_scale: float = 1.0) -> None:
        if not time_scale > 0:
            raise ValueError(f"time_scale must be > 0, got {time_scale}")
        self.time_scale = time_scale
        self._t0 = time.monotonic()
        #: the garbage collector in idle time only, while entered (:mod:`master.gc_pacing`)
        self.gc = GcPacing()
        #: the memory the run grows into faulted in, while entered (:mod:`master.heap_reserve`)
        self.heap = HeapReserve()
        #: whose a missed deadline is (``master.rtstats.WorkMeter``): on time after each sleep
        self.meter = WorkMeter(time_scale)

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.time_scale

    @contextlib.contextmanager
    def paced(self) -> Iterator[None]:
        """The run: memory reserved (:attr:`heap`), the garbage collector paced (:attr:`gc`); the
        clock starts at 0 once the reserve and the collector's start-up collection are done."""
        with self.heap, self.gc:
            self._t0 = time.monotonic()
            self.meter.on_time(0.0)
            yield

    def wall_s(self) -> float:
        """The wall clock, in protocol seconds (here the same as :meth:`now`)."""
        return self.now()

    async def sleep_until(self, t_s: float) -> None:
        delay = (t_s - self.now()) / self.time_scale
        if delay > 0:
            self.gc.idle(delay)  # the loop's own work, in its slack
            delay = (t_s - self.now()) / self.time_scale
        slept = delay > 0  # on time from t_s (waking late is the host's), unless the slack is spent
        if delay > FINE_SLEEP_S:
            await asyncio.sleep(delay - FINE_SLEEP_S)
            delay = (t_s - self.now()) / self.time_scale
        if delay > 0:
            time.sleep(delay)
        if slept:
            self.meter.on_time(t_s)
        await asyncio.sleep(0)
