"""Lockstep across processes, the master's side: a clock that grants the rig virtual time.

With the rig in another process (``python -m hil rig --lockstep``), the master's clock cannot
run the rig itself as the one-process :class:`hil.clock.LockstepClock` does. Instead, to sleep
until ``t`` it sends a GRANT up to ``t`` on the bus (after every frame it sent before, on the same
socket, so they reach the rig first) and waits for the rig's REACHED reports, one per rig bus;
the frames the axes sent meanwhile arrive before each report on the same socket and are kept, in
arrival order, for :meth:`Master.drain` to read through :attr:`GrantingClock.bus`. So virtual time
is the same in both processes and nothing depends on the wall clock: the results equal the
one-process lockstep run's. The exchange is :mod:`protocol.timegrant` (Renode's quantum
synchronisation, on a reserved identifier that real boards ignore).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from typing import Any

import can

from protocol import timegrant as tg
from protocol.errors import BusError, LinkLostError
from protocol.timing import TICK_HZ, TICK_S

#: Wall time the master waits for the rig to reach a granted instant [s]; generous, because a
#: slow machine (a VM runs Python ~20x slower) may need seconds for one long grant.
GRANT_TIMEOUT_S: float = 120.0
#: Wall time the master waits for the rig to answer its first GRANT [s] (the rig may start later).
CONNECT_TIMEOUT_S: float = 60.0
#: The first GRANT is repeated this often until the rig answers [s].
CONNECT_RETRY_S: float = 0.25
#: A GRANT not answered by every rig bus within this long is sent again, with the same sequence
#: number [s]: a frame lost on the way (a full socket queue) must not stall both processes until
#: their timeouts. The rig answers a repeat without advancing (it has reached the target already).
GRANT_RETRY_S: float = 10.0

log = logging.getLogger(__name__)


class _StashBus(can.BusABC):
    """The master's bus in cross-process lockstep: sends go to the real bus; receives come from
    the frames the clock kept while it waited for the rig (never straight from the socket)."""

    def __init__(self, real: can.BusABC) -> None:
        self.real = real
        self.stash: deque[can.Message] = deque()
        super().__init__(channel=getattr(real, "channel_info", "lockstep"))
        self.channel_info = f"lockstep over {real.channel_info}"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.real.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self.stash.popleft() if self.stash else None), False

    def shutdown(self) -> None:
        super().shutdown()


class GrantingClock:
    """The master's clock in cross-process lockstep (``run --external-rig --lockstep``).

    Give :attr:`bus` to the :class:`~master.master.Master`; call :meth:`connect` before the master
    starts and :meth:`close` when it is done (the rig then stops).
    """

    def __init__(self, bus: can.BusABC, grant_timeout_s: float = GRANT_TIMEOUT_S,
                 grant_retry_s: float = GRANT_RETRY_S) -> None:
        self.real = bus
        self.bus: can.BusABC = _StashBus(bus)
        self.grant_timeout_s = grant_timeout_s
        self.grant_retry_s = grant_retry_s
        self.resent: int = 0  #: GRANTs sent again after ``grant_retry_s`` without every answer
        self.tick: int = 0  #: virtual time both processes have reached [ticks]
        self.grants: int = 0  #: grants sent
        self._seq = 0
        self.rig_buses: int = 0  #: how many buses the rig reports on (from its first REACHED)

    def now(self) -> float:
        return self.tick * TICK_S

    async def sleep_until(self, t_s: float) -> None:
        target = int(round(t_s * TICK_HZ))
        if target > self.tick:
            self._seq = (self._seq + 1) & 0xFFFF
            grant = tg.Grant(target, self._seq)
            self._send(grant)
            self._await_reached(self._seq, time.monotonic() + self.grant_timeout_s, None,
                                f"reach tick {target} within {self.grant_timeout_s:g} s", grant)
            self.tick = target
            self.grants += 1
        await asyncio.sleep(0)

    async def connect(self, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        """Wait for the rig: the GRANT to its present time (sequence 0) is repeated until every
        rig bus has answered; frames from before are dropped (the rig's boot-up messages)."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._send(tg.Grant(0, 0))
            retry = min(deadline, time.monotonic() + CONNECT_RETRY_S)
            reached = self._await_reached(0, retry, deadline,
                                          f"answer the first time grant within {timeout_s:g} s")
            if reached is not None:
                break
        self.bus.stash.clear()  # type: ignore[attr-defined]
        self.tick = reached.tick
        await asyncio.sleep(0)

    def close(self) -> None:
        """End the session: the rig stops (best effort: the bus may already be gone)."""
        try:
            self._send(tg.Grant(self.tick, (self._seq + 1) & 0xFFFF, tg.FLAG_END))
        except BusError:
            pass
        self.bus.shutdown()

    # ------------------------------------------------------------------ internals
    def _send(self, frame: tg.Grant) -> None:
        can_id, data = frame.encode()
        try:
            self.real.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except can.CanError as exc:
            raise BusError(f"send of the time grant failed: {exc}") from exc

    def _await_reached(self, seq: int, until: float, hard_deadline: float | None,
                       what: str, resend: tg.Grant | None = None) -> tg.Reached | None:
        """Read the bus until every rig bus has reported ``seq``; keep the other frames. Past
        ``until``: None if a ``hard_deadline`` is still ahead (retry), else LinkLostError.
        ``resend`` is sent again every ``grant_retry_s`` meanwhile."""
        seen: set[int] = set()
        stash: Any = self.bus.stash  # type: ignore[attr-defined]
        last: tg.Reached | None = None
        retry_at = time.monotonic() + self.grant_retry_s
        while True:
            now = time.monotonic()
            if resend is not None and now >= retry_at:
                log.warning("lockstep: GRANT %d (tick %d) not answered by every rig bus within "
                            "%g s; sent again", seq, resend.target, self.grant_retry_s)
                self._send(resend)
                self.resent += 1
                retry_at = now + self.grant_retry_s
            left = until - now
            if left <= 0:
                if hard_deadline is not None and now < hard_deadline:
                    return None
                raise LinkLostError(f"lockstep: the rig did not {what} (is `python -m hil rig "
                                    "--lockstep` running on this bus?)")
            msg = self.real.recv(timeout=min(left, 0.5))
            if msg is None:
                continue
            frame = tg.decode(msg.arbitration_id, bytes(msg.data)) if not msg.is_extended_id else None
            if isinstance(frame, tg.Reached):
                if frame.seq != seq:
                    continue  # the answer to a repeated grant
                seen.add(frame.index)
                self.rig_buses = frame.count
                last = frame
                if len(seen) >= frame.count:
                    return last
            elif frame is None:
                stash.append(msg)
