"""Keeping the cycle alive while the master waits on an SDO transfer.

An axis in mode -1 with its drive enabled faults when it has accepted no DEMAND for three cycle
periods (DEMAND_TIMEOUT, SPEC.md); the master's SDO timeout is 0.1 s. So a lost SDO frame to one
axis (a mode write, say) would trip the watchdog of another axis already in mode -1 while the
master waits out the timeout. While an SDO transfer has been waiting :data:`KEEPALIVE_AFTER_S`
and some axis the master put in mode -1 is enabled, the keeper sends the SYNC on the period grid
and, a feedback window later, a DEMAND of 0 counts for that SYNC to each such axis (the arm rests
when modes change: 0 V keeps it there), until the transfer ends. A transfer answered in time (the
fault-free case) never starts it, so the traffic of a run without lost frames is unchanged.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from protocol import messages as m

if TYPE_CHECKING:
    from master.master import Master

#: An SDO transfer waiting this long starts the keep-alive [s] (an answer takes about 0.5 ms).
KEEPALIVE_AFTER_S: float = 0.005


class CycleKeeper:
    """The keep-alive of one master."""

    def __init__(self, mst: Master) -> None:
        self.mst = mst
        self.cyclic: set[int] = set()  #: nodes the master put in mode -1 (drive enabled)
        self.sdo_since: float | None = None  #: start of the SDO transfer waiting [s]
        self._demand_at: float | None = None  #: when the DEMANDs of the last SYNC are due [s]
        self._counter = 0  #: the counter of the keep-alive SYNC they answer
        self.syncs = 0  #: keep-alive SYNCs sent

    def due(self) -> float | None:
        """When the keeper acts next [s]; None while it has nothing to do."""
        mst = self.mst
        if self.sdo_since is None or not self.cyclic or not mst.operating:
            return None
        if self._demand_at is not None:
            return self._demand_at
        return max(self.sdo_since + KEEPALIVE_AFTER_S, mst.sync_time_s + mst.period_s)

    def act(self, now: float) -> None:
        """Do what is due at ``now``: the DEMANDs of the last keep-alive SYNC, or the next SYNC."""
        t = self.due()
        if t is None or now < t - 1e-12:
            return
        mst = self.mst
        if self._demand_at is not None:
            self._demand_at = None
            for nid in sorted(self.cyclic):
                mst.send(m.Demand(nid, 0, self._counter))
            return
        self._counter = mst.keepalive_sync()
        self.syncs += 1
        self._demand_at = mst.sync_time_s + mst.feedback_window_s
