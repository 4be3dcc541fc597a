"""Wire a rig and a master together (in one process) and run a master job on them."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TypeVar

from hil.buses import can_log, node_buses
from hil.clock import LockstepClock, RealTimeClock
from hil.physical import RigParams
from hil.rig import Rig
from master.master import Master

T = TypeVar("T")


@dataclass(frozen=True)
class SessionConfig:
    interface: str = "virtual"
    channel: str | None = None
    seed: int = 0
    realtime: bool = False
    period_s: float = 0.01
    log_path: str | None = None
    params: RigParams = RigParams()


def run_session(cfg: SessionConfig, job: Callable[[Master, Rig], Awaitable[T]]) -> T:
    """Build buses, rig, clock and master; discover and start the axes; run ``job``; always leave
    the axes safe."""
    with can_log(cfg.log_path) as log, node_buses(cfg.interface, cfg.channel, 3) as buses:
        rig = Rig(buses[:2], cfg.params, seed=cfg.seed, log=log.on_message_received if log else None)
        clock = RealTimeClock(rig) if cfg.realtime else LockstepClock(rig)

        async def main() -> T:
            mst = Master(buses[2], clock, node_ids=rig.node_ids, period_s=cfg.period_s)
            try:
                await mst.sleep(0.01)
                await mst.discover()
                await mst.start()
                return await job(mst, rig)
            finally:
                await mst.safe_stop()

        return asyncio.run(main())
