"""The master's safe stop: quick stop, a bounded wait for standstill on every axis, then disable.

A direct-drive arm coasts when its power stage goes off, so the master never switches an axis off
while it moves. It sends the quick stop (each axis brakes to standstill: ``axis_fw.stopping``;
with 0x605A = 6, the default, it stays braked in QUICK STOP ACTIVE and shows standstill in
statusword bit 10), reads the statusword of every axis until all of them are at rest at the same
time (bit 10 in QUICK STOP ACTIVE, or a state without drive function: the joints are coupled, so a
braking shoulder can still push a stopped elbow) or :data:`SAFE_STOP_WAIT_S` has passed (a quick
stop lost on the bus is sent again), and only then sends disable voltage and NMT PRE-OPERATIONAL. An axis that does not answer is waited for up to the bound and then disabled
with the others: the stop never raises (it runs in ``finally`` blocks).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from protocol.cia402 import CW_DISABLE_VOLTAGE, CW_QUICK_STOP, DriveState, Status
from protocol.cia402 import state_of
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
#: States in which an axis may still move under its own drive function.
_MOVING = frozenset({DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE})


async def safe_stop(mst: Master, wait_s: float = SAFE_STOP_WAIT_S) -> dict[int, DriveState | None]:
    """Quick stop, wait (bounded) until no axis is still braking, disable voltage, NMT
    PRE-OPERATIONAL. Returns the drive state each axis was last seen in before the disable."""
    for nid in mst.axes:
        mst.control(nid, CW_QUICK_STOP)
    deadline = mst.clock.now() + wait_s
    last: dict[int, DriveState | None] = {nid: None for nid in mst.axes}
    while mst.clock.now() < deadline:
        await mst.sleep(POLL_S)
        at_rest = True
        for nid in mst.axes:
            try:
                sw = int(await mst.read(nid, Ix.STATUSWORD))
            except IcddrError:
                at_rest = False  # no answer (lost, stopped, reset): ask again until the bound
                continue
            state = last[nid] = state_of(sw)
            if state is DriveState.OPERATION_ENABLED:
                mst.control(nid, CW_QUICK_STOP)  # the quick stop was lost
            if state in _MOVING and not (state is DriveState.QUICK_STOP_ACTIVE
                                         and sw & Status.TARGET_REACHED):
                at_rest = False
        if at_rest:
            break
    for nid in mst.axes:
        mst.control(nid, CW_DISABLE_VOLTAGE)
    await mst.sleep(0.005)
    mst.nmt(NmtCommand.ENTER_PREOP)
    await mst.sleep(0.005)
    return last
