"""The master's notion of time. The master's code is identical in lockstep and real time; only the
clock object it is given differs (the lockstep one lives in ``hil``)."""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    """What the master needs of a clock (seconds since the clock's start)."""

    def now(self) -> float: ...

    async def sleep_until(self, t_s: float) -> None: ...


class WallClock:
    """Real time, for real axis boards or a rig paced to the wall clock."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    async def sleep_until(self, t_s: float) -> None:
        delay = t_s - self.now()
        await asyncio.sleep(delay if delay > 0 else 0)
