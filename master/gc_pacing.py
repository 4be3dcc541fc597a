"""The cyclic garbage collector kept off a real-time run's deadlines.

CPython runs an automatic collection wherever the program happens to be when its allocation
counters cross a threshold. In a real-time `hil run` a full (generation 2) collection took
50-68 ms, five to seven SYNC periods, and the generation 1 ones 1-2 ms, twice the rig's 0.67 ms
deadline (measured with ``gc.callbacks`` on this project's 2-core development machine): they were
the missed deadlines and the run that stopped 75 ms behind the wall clock.

:class:`GcPacing`, while entered (``with pacing:``), does what real-time Python services do:
* everything alive at the start is collected once and then frozen (``gc.freeze``: never scanned
  again);
* automatic collection is off;
* the young generations (0 and 1: what was allocated since the last collection, a few hundred
  objects) are collected in the clock's idle time, :meth:`idle`, where it would sleep anyway and
  has at least :data:`MIN_SLACK_S` to spare: once :data:`YOUNG_BATCH` containers are waiting by
  the collector's count, and at least every :data:`YOUNG_INTERVAL_S` whatever the count says.
  The count is allocations less deallocations: where old objects die as fast as young ones are
  made (the rig's duty-plan cache, a new plan in and the oldest out each cycle) it stays near 0
  while young objects pile up; 40 000 of them took 2-9 ms to collect, past the slack, where a
  collection every 5 ms takes some 20-50 us.

Garbage cycles that outlive a young collection wait in generation 2 until the run ends (on
leaving, everything is unfrozen and the collector is as it was); most of a run's cycles die young
(frames, futures) and are collected there.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from types import TracebackType

#: collect in idle time only with at least this much slack before the next deadline [s of wall
#: time]; a young collection of a few hundred objects takes 20-100 us here
MIN_SLACK_S: float = 0.0004
#: ... once this many container objects are waiting (gc.get_count()[0]) ...
YOUNG_BATCH: int = 200
#: ... or this long after the last young collection [s of wall time]
YOUNG_INTERVAL_S: float = 0.005


class GcPacing:
    """Automatic garbage collection off, young collections in idle time (see the module)."""

    def __init__(self, min_slack_s: float = MIN_SLACK_S, batch: int = YOUNG_BATCH,
                 interval_s: float = YOUNG_INTERVAL_S,
                 clock_s: Callable[[], float] = time.monotonic) -> None:
        self.min_slack_s = min_slack_s
        self.batch = batch
        self.interval_s = interval_s
        self._clock = clock_s  #: the wall clock [s]
        self._last_s = -math.inf  #: when the last young collection ran [s]
        self.active = False
        self.collections = 0  #: young collections run in idle time
        self.max_pause_s = 0.0  #: the longest of them [s of wall time]
        self._was_enabled = True

    def __enter__(self) -> GcPacing:
        if not self.active:
            gc.collect()
            gc.freeze()
            self._was_enabled = gc.isenabled()
            gc.disable()
            self.active = True
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.active:
            self.active = False
            gc.unfreeze()
            if self._was_enabled:
                gc.enable()

    def idle(self, slack_s: float) -> None:
        """The caller is about to wait ``slack_s`` [s of wall time]: collect the young
        generations now if that is long enough and there is something to collect."""
        if not self.active or slack_s < self.min_slack_s:
            return
        now = self._clock()
        if gc.get_count()[0] < self.batch and now - self._last_s < self.interval_s:
            return
        self._last_s = now
        t = time.perf_counter()
        gc.collect(1)
        pause = time.perf_counter() - t
        self.collections += 1
        if pause > self.max_pause_s:
            self.max_pause_s = pause
