"""Wire a rig and a master together and run a master job on them.

Three ways, chosen by :class:`SessionConfig`:

* the rig in this process, in lockstep (:class:`LockstepClock`, the default) or paced to the wall
  clock (:class:`RealTimeClock`, ``realtime``);
* the rig elsewhere (``external_rig``: ``python -m hil rig`` in another process, or real boards),
  the master on the wall clock (optionally slowed by ``time_scale``), receiving through python-can's
  asyncio support;
* the rig elsewhere in lockstep (``external_rig`` and ``lockstep``): the master's clock grants the
  rig virtual time over the bus (:class:`master.lockstep.GrantingClock`).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import can

from hil.buses import can_log, node_buses
from hil.clock import LockstepClock, RealTimeClock
from hil.embedded_bus import EmbeddedBus
from hil.physical import RigParams
from hil.rig import Rig
from master import drives as descriptions
from master.clock import Clock, WallClock
from master.lockstep import GrantingClock
from master.master import Master
from protocol.errors import ProtocolError
from protocol.timing import FEEDBACK_WINDOW_US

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
    #: the axes are elsewhere (``python -m hil rig`` in another process, or real boards): no rig
    #: here, and the master runs on the wall clock
    external_rig: bool = False
    #: with ``external_rig``: lockstep with ``python -m hil rig --lockstep`` through time grants
    lockstep: bool = False
    #: with ``external_rig`` in real time: protocol time runs at this many times the wall clock
    time_scale: float = 1.0
    #: the master waits this long after SYNC for the FEEDBACKs [s]
    feedback_window_s: float = FEEDBACK_WINDOW_US * 1e-6
    #: the emulated drive profile (``icddr`` or ``generic``, ``hil.rig.Rig(profile=...)``)
    profile: str = "icddr"
    #: the bus description the master starts the drives from (None: the profile's shipped one,
    #: ``protocol/buses/<profile>.toml``; profile "none": no description, SPEC.md's axes)
    drives: descriptions.Bus | None = None
    #: a second CAN log listener, embedded rig only (the live view's tap, ``hil.view``): it sees
    #: every frame the log does and changes nothing
    tap: Callable[[can.Message], None] | None = None
    #: further ``can.Bus`` settings (``bitrate``, python-can's configuration: ``hil.bus_config``)
    bus_options: tuple[tuple[str, Any], ...] = ()

    def bus(self) -> descriptions.Bus | None:
        if self.drives is not None or self.profile == "none":
            return self.drives
        return descriptions.load(descriptions.builtin(self.profile))


def _rig_kw(cfg: SessionConfig) -> dict[str, Any]:
    """The rig's profile option (the icddr rig is built as before)."""
    return {} if cfg.profile in ("icddr", "none") else {"profile": cfg.profile}


def chain(first: Callable[[can.Message], None] | None, then: Callable[[can.Message], None] | None
          ) -> Callable[[can.Message], None] | None:
    """One frame callback calling ``first``, then ``then`` (either may be None)."""
    if first is None:
        return then
    if then is None:
        return first

    def both(msg: can.Message) -> None:
        first(msg)
        then(msg)
    return both


def log_listeners(log: can.Listener | None, tap: Callable[[can.Message], None] | None
                  ) -> Callable[[can.Message], None] | None:
    """One callback for the CAN log writer and the tap (either may be None)."""
    return chain(None if log is None else log.on_message_received, tap)


def run_session(cfg: SessionConfig, job: Callable[[Master, Rig | None], Awaitable[T]],
                started: Callable[[Master], None] | None = None) -> T:
    """Build buses, rig, clock and master; discover and start the axes; run ``job``; always leave
    the axes safe. ``started(master)`` is called once the master exists (to keep its measurements
    even when the job fails)."""
    if cfg.external_rig:
        return _run_external(cfg, job, started)
    if cfg.interface == "virtual" and cfg.channel is None and not cfg.realtime:
        return _run_embedded(cfg, job, started)
    opts = dict(cfg.bus_options)
    with can_log(cfg.log_path) as log, node_buses(cfg.interface, cfg.channel, 3, **opts) as buses:
        rig = Rig(buses[:2], cfg.params, seed=cfg.seed, log=log_listeners(log, cfg.tap),
                  **_rig_kw(cfg))
        clock = RealTimeClock(rig) if cfg.realtime else LockstepClock(rig)
        mst = Master(buses[2], clock, period_s=cfg.period_s,
                     feedback_window_s=cfg.feedback_window_s, drives=cfg.bus())
        if cfg.realtime:
            mst.measure_realtime()
        if started is not None:
            started(mst)
        with clock.paced() if isinstance(clock, RealTimeClock) else contextlib.nullcontext():
            return asyncio.run(_master_main(mst, rig, job))


def _run_embedded(cfg: SessionConfig, job: Callable[[Master, Rig | None], Awaitable[T]],
                  started: Callable[[Master], None] | None) -> T:
    """The embedded bus in lockstep: the virtual-time CAN bus model, not python-can
    (``hil.embedded_bus``). Real time (``realtime``) stays on python-can's virtual bus."""
    with can_log(cfg.log_path) as log:
        bus = EmbeddedBus(log=log_listeners(log, cfg.tap))
        try:
            rig = Rig(bus.axis_buses(), cfg.params, seed=cfg.seed, bus_model=bus, **_rig_kw(cfg))
            mst = Master(bus.master_bus, LockstepClock(rig), period_s=cfg.period_s,
                         feedback_window_s=cfg.feedback_window_s, drives=cfg.bus())
            if started is not None:
                started(mst)
            return asyncio.run(_master_main(mst, rig, job))
        finally:
            bus.shutdown()


def _run_external(cfg: SessionConfig, job: Callable[[Master, Rig | None], Awaitable[T]],
                  started: Callable[[Master], None] | None) -> T:
    if cfg.tap is not None:
        raise ValueError("--view: only with the embedded rig (give `hil rig` the --view)")
    if cfg.log_path is not None:
        raise ValueError("--log: only available with the embedded rig (give `hil rig` the --log, "
                         "or use candump on the bus)")
    with node_buses(cfg.interface, cfg.channel, 1, **dict(cfg.bus_options)) as buses:
        clock: Clock
        if cfg.lockstep:
            granting = GrantingClock(buses[0])
            clock, bus = granting, granting.bus
        else:
            granting = None
            clock, bus = WallClock(cfg.time_scale), buses[0]
        mst = Master(bus, clock, period_s=cfg.period_s, feedback_window_s=cfg.feedback_window_s,
                     drives=cfg.bus())
        if not cfg.lockstep:
            mst.measure_realtime()
        if started is not None:
            started(mst)

        async def main() -> T:
            if granting is not None:
                await granting.connect()
            else:
                mst.start_async_rx()
                await _await_axes(mst, cfg.time_scale)
            try:
                return await _master_main(mst, None, job)
            finally:
                if granting is not None:
                    granting.close()
                mst.stop_async_rx()

        with clock.paced() if isinstance(clock, WallClock) else contextlib.nullcontext():
            return asyncio.run(main())


#: A master facing an external rig in real time waits this long for every axis's heartbeat
#: before it starts [s of wall time] (the rig may still be starting: Python is slow in a VM).
AXES_APPEAR_TIMEOUT_S: float = 60.0


async def _await_axes(mst: Master, time_scale: float) -> None:
    """Wait until every axis has sent a heartbeat (they do every 0x1017 ms in any NMT state)."""
    deadline = mst.clock.now() + AXES_APPEAR_TIMEOUT_S * time_scale
    while mst.clock.now() < deadline:
        if all(ax.last_heartbeat_s >= 0 for ax in mst.axes.values()):
            return
        await mst.sleep(0.01)
    missing = [nid for nid, ax in mst.axes.items() if ax.last_heartbeat_s < 0]
    raise ProtocolError(f"no heartbeat from axis {', '.join(map(str, missing))} within "
                        f"{AXES_APPEAR_TIMEOUT_S:g} s (is `python -m hil rig` running on this bus?)")


async def _master_main(mst: Master, rig: Rig | None,
                       job: Callable[[Master, Rig | None], Awaitable[T]]) -> T:
    """Discover and start the axes, run the job, and always leave the axes safe."""
    try:
        await mst.sleep(0.01)
        await mst.discover()
        await mst.enable()
        return await job(mst, rig)
    finally:
        await mst.safe_stop()
