"""The master's safe stop: quick stop, a bounded wait for standstill on every axis, then disable.

A direct-drive arm coasts when its power stage goes off, so the master never switches an axis off
while it moves. It sends the quick stop (each axis brakes to standstill: ``axis_fw.stopping``;
with 0x605A = 6, the default, it stays braked in QUICK STOP ACTIVE and shows standstill in
statusword bit 10), reads the statusword of every axis until all of them are at rest at the same
time (bit 10 in QUICK STOP ACTIVE; in another state, braking in FAULT or floating, a position
0x6064 that stays put between two polls: the joints are coupled, so a braking shoulder can still
push a stopped elbow) or :data:`SAFE_STOP_WAIT_S` has passed (a quick stop lost on the bus is sent
again), and only then sends disable voltage and NMT PRE-OPERATIONAL. An axis that does not answer
is waited for up to the bound and then disabled with the others: the stop never raises (it runs in
``finally`` blocks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from protocol.cia402 import CW_DISABLE_VOLTAGE, CW_QUICK_STOP, DriveState, Status, state_of
from protocol.dictionary import Ix
from protocol.errors import IcddrError
from protocol.states import NmtCommand

if TYPE_CHECKING:
    from master.master import Master

#: The longest the safe stop waits for every axis to reach standstill [s]: from the arm's top speed
#: dynamic braking needs about 0.2 s (SPEC.md, stop table); 2 s is ample and still bounded.
SAFE_STOP_WAIT_S: float = 2.0
#: How often the statusword of an axis still braking is read [s].
POLL_S: float = 0.01
#: An axis without a standstill bit (in FAULT, braking; or floating) is at rest when its position
#: (0x6064) moved at most this much between two polls [counts] (3 counts in 10 ms: 1.6 deg/s,
#: the axes' own standstill threshold, ``axis_fw.stopping``).
STILL_COUNTS: int = 3


async def safe_stop(mst: Master, wait_s: float = SAFE_STOP_WAIT_S) -> dict[int, DriveState | None]:
    """Quick stop, wait (bounded) until no axis is still braking, disable voltage, NMT
    PRE-OPERATIONAL. Returns the drive state each axis was last seen in before the disable."""
    mst.keeper.cyclic.clear()  # the drives stop: no cycle to keep alive
    for nid in mst.axes:
        mst.control(nid, CW_QUICK_STOP)
    deadline = mst.clock.now() + wait_s
    last: dict[int, DriveState | None] = {nid: None for nid in mst.axes}
    prev: dict[int, int | None] = {nid: None for nid in mst.axes}
    while mst.clock.now() < deadline:
        await mst.sleep(POLL_S)
        at_rest = True
        for nid in mst.axes:
            try:
                sw = int(await mst.read(nid, Ix.STATUSWORD))
                state = last[nid] = state_of(sw)
                if state is DriveState.OPERATION_ENABLED:
                    mst.control(nid, CW_QUICK_STOP)  # the quick stop was lost
                    at_rest = False
                elif state is DriveState.QUICK_STOP_ACTIVE:
                    at_rest &= bool(sw & Status.TARGET_REACHED)
                else:  # braking in FAULT, or floating: at rest when the position stays put
                    pos = int(await mst.read(nid, Ix.POSITION))
                    p0, prev[nid] = prev[nid], pos
                    at_rest &= p0 is not None and abs(pos - p0) <= STILL_COUNTS
            except IcddrError:
                at_rest = False  # no answer (lost, stopped, reset): ask again until the bound
        if at_rest:
            break
    for nid in mst.axes:
        mst.control(nid, CW_DISABLE_VOLTAGE)
    await mst.sleep(0.005)
    mst.nmt(NmtCommand.ENTER_PREOP)
    await mst.sleep(0.005)
    return last
