"""Where the suite runs: against our emulated node in this process (a rig driven in lockstep, so
every time measured is virtual and exact to the tick), or against a node on a real bus (wall clock,
wider limits)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import can

from hil.buses import fresh_virtual_channel, node_buses
from hil.clock import LockstepClock
from hil.conformance.context import Tolerance
from hil.conformance.link import NodeLink
from hil.conformance.port import RigPort
from hil.conformance.profile import for_profile
from hil.conformance.result import Report
from hil.conformance.suite import run_checks
from hil.physical import RigParams
from hil.rig import Rig
from master.clock import WallClock
from master.lockstep import GrantingClock
from protocol.timing import TICK_S

#: Poll step of the suite in lockstep [s]: the stamps are exact anyway; this only sets how soon a
#: check sees a frame (6 ticks, a third of a task cycle).
LOCKSTEP_STEP_S: float = 6 * TICK_S
#: Poll step on a real bus [s]: a stamp is the drain's time, late by up to this (plus the host).
WALL_STEP_S: float = 0.0002

#: Builds the rig under test from its two axis buses (tests pass one with a broken firmware).
RigFactory = Callable[[Sequence[can.BusABC]], Rig]


def default_rig(buses: Sequence[can.BusABC], profile: str = "icddr") -> Rig:
    """Our own node: two emulated axes (1, 2) on the plant, in ``profile``."""
    return Rig(buses, RigParams(), seed=0, profile=profile)


def run_embedded(node: int = 1, only: Sequence[str] | None = None,
                 rig_factory: RigFactory | None = None, test_port: bool = True,
                 rot_offset: int | None = None, profile: str = "icddr") -> Report:
    """Run the suite against axis ``node`` of an in-process rig, in lockstep virtual time.

    ``rot_offset``, if given, is written as the axis's RotOffset instead of commissioning it first
    (tests that know it save the few seconds of virtual time commissioning takes)."""
    prof = for_profile(profile, node)
    with _stamped_buses() as buses:
        rig = (rig_factory(buses[:2]) if rig_factory is not None
               else default_rig(buses[:2], profile))
        if node not in rig.node_ids:
            raise ValueError(f"--node: the embedded rig has axes {', '.join(map(str, rig.node_ids))}, "
                             f"got {node}")
        link = NodeLink(buses[2], LockstepClock(rig), node, resolution_s=LOCKSTEP_STEP_S,
                        message_stamps=True)
        port = RigPort(rig, node) if test_port else None
        return asyncio.run(run_checks(link, port, Tolerance.for_lockstep(), only, rot_offset,
                                      prof))


@contextmanager
def _stamped_buses() -> Iterator[list[can.BusABC]]:
    """Two rig buses that keep the rig's virtual-time stamps, and the suite's bus, on a fresh
    in-process channel."""
    channel = fresh_virtual_channel()
    buses: list[can.BusABC] = []
    try:
        for preserve in (True, True, False):
            buses.append(can.Bus(interface="virtual", channel=channel, receive_own_messages=False,
                                 preserve_timestamps=preserve))
        yield buses
    finally:
        for b in buses:
            b.shutdown()


def run_on_bus(interface: str, channel: str | None, node: int, only: Sequence[str] | None = None,
               rot_offset: int | None = None, lockstep: bool = False, profile: str = "icddr",
               bus_options: dict[str, Any] | None = None) -> Report:
    """Run the suite against node ``node`` on a real bus (no test port): on the wall clock, or,
    with ``lockstep``, in virtual time granted to a rig in another process (``python -m hil rig
    --lockstep``, :mod:`master.lockstep`). ``bus_options`` go to ``can.Bus`` (``bitrate``, ...)."""
    prof = for_profile(profile, node)
    with node_buses(interface, channel, 1, **(bus_options or {})) as buses:
        if not lockstep:
            link = NodeLink(buses[0], WallClock(), node, resolution_s=WALL_STEP_S)
            return asyncio.run(run_checks(link, None, Tolerance.for_wall_clock(), only, rot_offset,
                                          prof))
        granting = GrantingClock(buses[0])

        async def main() -> Report:
            await granting.connect()
            try:
                link = NodeLink(granting.bus, granting, node, resolution_s=LOCKSTEP_STEP_S)
                tol = Tolerance.for_granted_lockstep(LOCKSTEP_STEP_S)
                return await run_checks(link, None, tol, only, rot_offset, prof)
            finally:
                granting.close()

        return asyncio.run(main())
