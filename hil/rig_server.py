"""The rig alone, serving a master in another process (``python -m hil rig``): real time or lockstep.

**Real time** (:class:`RealTimeServer`). The rig's virtual clock follows the wall clock times the
time scale S. The loop waits on the buses' file descriptors (``select``; a plain sleep for buses
without one, such as python-can's in-process ``virtual``) until a frame arrives or the next due
instant: the next tick while a received frame is still being answered (mailbox latency, then at
most 10 slices to the TPDO), else the next 16-slice cycle. Woken, it runs the axes and plant up to
the wall clock and only then reads the buses, so a frame is stamped with (about) its arrival
time. A FEEDBACK that leaves later than the master's feedback window after its SYNC arrived is a
missed deadline. Every wake-up measures the lag behind the wall clock: beyond ``max_lag_s`` the
rig is too slow for real time and stops with
:class:`ClockOverrunError` (simpy's ``RealtimeEnvironment`` does the same) rather than produce
quietly wrong timing.

**Lockstep** (:func:`serve_lockstep`). Virtual time moves only by the master's time grants
(:mod:`protocol.timegrant`, :mod:`master.lockstep`): the rig reads each bus up to the GRANT,
queueing the master's frames exactly as the one-process rig does at the start of
:meth:`Rig.advance_to` (stamped with the virtual time the grant starts from), runs to the granted
tick and answers REACHED on every bus, after the frames that bus sent. The CAN log and the results
equal the one-process lockstep run's.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable
from typing import Protocol

import can

from hil.rig import Rig
from master.gc_pacing import GcPacing
from master.rtstats import RtStats, loop_cpu_s
from protocol import timegrant as tg
from protocol.errors import ClockOverrunError, LinkLostError
from protocol.timing import FEEDBACK_WINDOW_US, SLICES_PER_CYCLE, TICK_HZ, TICK_S

#: A rig further behind the wall clock than this stops [s of protocol time].
DEFAULT_MAX_LAG_S: float = 0.02
#: A FEEDBACK later than this after its SYNC arrived is a missed deadline [s of protocol time]:
#: the master's default feedback window (the firmware's own timing is 0.125 + 0.42 ms).
ANSWER_DEADLINE_S: float = FEEDBACK_WINDOW_US * 1e-6
#: Lockstep: the rig gives up when no time grant arrives for this long [s of wall time].
DEFAULT_IDLE_TIMEOUT_S: float = 120.0
#: The control interface of ``hil rig --control`` (``hil.live_faults``): loopback only by default.
DEFAULT_CONTROL_HOST: str = "127.0.0.1"
#: Its default TCP port.
DEFAULT_CONTROL_PORT: int = 29190

_SYNC_ID = 0x080
_FEEDBACK_BASE = 0x180


class LiveHook(Protocol):
    """Work the rig's loop does at tick boundaries (``hil.live_faults.LiveFaults``)."""

    def service(self) -> None: ...

    def next_due(self) -> int | None: ...


def advance_with(rig: Rig, live: LiveHook | None, target: int) -> None:
    """``rig.advance_to(target)``, stopping at each tick a live hook has work for (and at the
    start and end) to let it act there: faults applied only at tick boundaries."""
    if live is None:
        rig.advance_to(target)
        return
    while True:
        live.service()
        due = live.next_due()
        step = target if due is None or due <= rig.now or due > target else due
        rig.advance_to(step)
        if step >= target:
            break
    live.service()


class LatencyTap:
    """The rig's frame log hook: forwards to the CAN log and times SYNC (received) to FEEDBACK
    (sent) on the wall clock, in protocol seconds."""

    def __init__(self, forward: Callable[[can.Message], None] | None, stats: RtStats,
                 node_ids: tuple[int, ...], time_scale: float = 1.0,
                 deadline_s: float = ANSWER_DEADLINE_S) -> None:
        self.forward = forward
        self.deadline_s = deadline_s
        self.stats = stats
        self.time_scale = time_scale
        self._feedback_ids = {_FEEDBACK_BASE + n for n in node_ids}
        self._sync_wall: float | None = None
        self._sync_cpu = 0.0  # the rig loop's CPU time when the SYNC arrived [s]
        self._answered: set[int] = set()

    def __call__(self, msg: can.Message) -> None:
        if self.forward is not None:
            self.forward(msg)
        cid = msg.arbitration_id
        if cid == _SYNC_ID:
            self._sync_wall = time.monotonic()
            self._sync_cpu = loop_cpu_s()
            self._answered.clear()
        elif cid in self._feedback_ids and self._sync_wall is not None and cid not in self._answered:
            self._answered.add(cid)
            latency = (time.monotonic() - self._sync_wall) * self.time_scale
            self.stats.latency_s.append(latency)
            if latency > self.deadline_s:
                # the rig's own work if its CPU time from the SYNC to this FEEDBACK alone overran
                work_s = (loop_cpu_s() - self._sync_cpu) * self.time_scale
                self.stats.miss(work_s > self.deadline_s)


def _filenos(buses: list[can.BusABC]) -> list[int] | None:
    try:
        fds = [b.fileno() for b in buses]
    except (NotImplementedError, AttributeError, OSError):
        return None
    return fds if all(isinstance(f, int) and f >= 0 for f in fds) else None


class RealTimeServer:
    """Runs a rig paced to ``time_scale`` x the wall clock, reacting to frames as they arrive."""

    def __init__(self, rig: Rig, stats: RtStats | None = None, time_scale: float = 1.0,
                 max_lag_s: float = DEFAULT_MAX_LAG_S, live: LiveHook | None = None) -> None:
        if not time_scale > 0:
            raise ValueError(f"time_scale must be > 0, got {time_scale}")
        self.rig = rig
        self.stats = stats if stats is not None else RtStats()
        self.time_scale = time_scale
        self.max_lag_ticks = int(round(max_lag_s * TICK_HZ))
        self.wakeups = 0  #: loop iterations
        self.live = live  #: faults injected from outside, applied between advances

    def run(self, duration_s: float | None = None, stop: Callable[[], bool] | None = None) -> RtStats:
        """Serve until ``duration_s`` of protocol time have passed (None: until ``stop()`` or
        Ctrl-C). Raises :class:`ClockOverrunError` when the rig falls too far behind."""
        rig = self.rig
        rig.drain_while_advancing = False
        # Warm up (first calls are slow: caches, lazy imports) before the wall clock starts; the
        # garbage collector then runs only where the loop would wait (master.gc_pacing).
        rig.advance_to(rig.now + SLICES_PER_CYCLE)
        rig.drain()
        with GcPacing() as pacing:
            return self._serve(duration_s, stop, pacing)

    def _serve(self, duration_s: float | None, stop: Callable[[], bool] | None,
               pacing: GcPacing) -> RtStats:
        rig = self.rig
        rate = TICK_HZ * self.time_scale  # ticks per wall second
        fds = _filenos(rig.buses)
        end = None if duration_s is None else rig.now + int(round(duration_s * TICK_HZ))
        t0 = time.monotonic() - rig.now / rate
        hot_until = 0
        stats = self.stats
        cost = 0.0  # wall time one wake-up costs, smoothed [s]
        while stop is None or not stop():
            woke = time.monotonic()
            wall = int((woke - t0) * rate)
            if end is not None:
                wall = min(wall, end)
            lag = wall - rig.now
            stats.lag(max(0, lag) * TICK_S)
            if lag > self.max_lag_ticks:
                raise ClockOverrunError(
                    f"rig too slow for real time: {lag * TICK_S * 1000:.1f} ms (protocol time) "
                    f"behind the wall clock at time scale {self.time_scale:g}, more than "
                    f"{self.max_lag_ticks * TICK_S * 1000:.1f} ms; use a smaller --time-scale")
            if wall > rig.now:
                advance_with(rig, self.live, wall)
            elif self.live is not None:
                self.live.service()
            if rig.drain() or rig._pending:
                hot_until = rig.now + rig.latency_ticks + SLICES_PER_CYCLE + 2
            self.wakeups += 1
            if end is not None and rig.now >= end:
                break
            cost += 0.1 * ((time.monotonic() - woke) - cost)
            if rig.now < hot_until:  # answering: every tick, or as often as the machine allows
                nxt = rig.now + max(1, int(2 * cost * rate))
            else:
                nxt = (rig.now // SLICES_PER_CYCLE + 1) * SLICES_PER_CYCLE
            wait = nxt / rate + t0 - time.monotonic()
            if wait > 0:
                pacing.idle(wait)
                wait = nxt / rate + t0 - time.monotonic()
            if wait > 0:
                if fds is not None:
                    select.select(fds, [], [], wait)
                else:
                    time.sleep(wait)
        return stats


def serve_lockstep(rig: Rig, idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
                   end_tick: int | None = None, live: LiveHook | None = None) -> int:
    """Serve time grants until the master ends the session (or ``end_tick`` is reached);
    returns the number of grants served. Raises :class:`~protocol.errors.LinkLostError` after
    ``idle_timeout_s`` of wall time without a grant."""
    buses = rig.buses
    n = len(buses)
    served = 0
    last_seq: int | None = None
    while end_tick is None or rig.now < end_tick:
        g = _next_grant(rig, 0, None, idle_timeout_s, served)
        # A repeat of the grant just served (the master sent it again: an answer was lost or late;
        # or the first GRANT, repeated until the rig answered, reached bus 0 before bus 1 was
        # open) changes nothing, as the target is reached already, so it is answered at once:
        # waiting for its copy on the other buses could wait for a frame they never got. Copies
        # they did get are skipped there, being of an older sequence.
        if g.seq != last_seq or g.end:
            for axis in range(1, n):
                _next_grant(rig, axis, g.seq, idle_timeout_s, served)
            if g.end:
                break
            served += 1
            last_seq = g.seq
            if g.target > rig.now and (g.target - rig.now) < tg.TICK_MODULO // 2:
                advance_with(rig, live, g.target)
        for i, bus in enumerate(buses):
            can_id, data = tg.Reached(rig.now, g.seq, i, n).encode()
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    return served


def _next_grant(rig: Rig, axis: int, seq: int | None, idle_timeout_s: float,
                served: int) -> tg.Grant:
    """Read bus ``axis`` up to the next GRANT (of sequence ``seq``, if given), handing every other
    frame to the rig; bounded by ``idle_timeout_s`` of wall time."""
    bus = rig.buses[axis]
    deadline = time.monotonic() + idle_timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            where = (f"after {served} grants, at {rig.now * TICK_S:.3f} s of virtual time" if served
                     else "since the rig started")
            raise LinkLostError(f"lockstep rig: no time grant for {idle_timeout_s:g} s {where} (is "
                                "the master running `python -m hil run --external-rig --lockstep`?)")
        msg = bus.recv(timeout=min(left, 0.5))
        if msg is None:
            continue
        if msg.arbitration_id == tg.GRANT_ID and not msg.is_extended_id:
            g = tg.decode(msg.arbitration_id, bytes(msg.data))
            if isinstance(g, tg.Grant) and (seq is None or g.seq == seq):
                return g
            continue
        rig.receive(axis, msg)
