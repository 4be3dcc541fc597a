"""A pure, deterministic, virtual-time model of one classic CAN bus (ISO 11898-1).

Time is an integer count of bit times (``_bits``) at the bus's bit rate;
:class:`~hil.canbus.timebase.TimeBase` converts to seconds and to MSRC ticks.
Nothing here reads a clock: the caller moves time forward.

Model
-----
* Each node has a transmit queue ordered like a controller's mailboxes: highest priority (lowest
  arbitration field) first, FIFO among equal identifiers.
* The bus is idle from the end of the intermission after each frame or error frame. The first instant a
  node may start is ``max(bus idle, node's first submission, node's suspend / recovery end)``; every node
  that may start at that same instant arbitrates and the lowest arbitration field wins (standard beats
  extended with the same base id through SRR/IDE; a data frame beats a remote frame with the same id).
  A node whose frame arrives later (even by one bit) receives instead and arbitrates after that frame.
  Equal arbitration fields go in submission-time order, then call order (FIFO); two nodes sending the
  very same arbitration field would collide on a real bus, here the earlier submission wins.
* Acknowledgement: a frame is acknowledged if at least one other attached node is not bus-off. A node
  alone on the bus gets ACK errors and retransmits (as on a real bus), so attach every node up front
  (``CanBusModel(nodes=[...])``); :meth:`CanBusModel.submit` attaches its sender only.
* A frame takes :func:`~hil.canbus.bits.frame_bits` (stuffed SOF .. EOF) plus the 3-bit intermission.
* Errors: an error flag (6 bits) + error delimiter (8 bits) + intermission (3 bits) follow the bit at
  which the error is detected, at the same bit for all nodes (flags superpose; the possible 6-bit echo
  of flags is not modelled). CRC errors (the default of :meth:`CanBusModel.corrupt_next`) are flagged
  from the bit after the ACK delimiter; an ACK error (no receiver on the bus) from the ACK delimiter.
  Counters follow ``hil.canbus.confinement``. A failed frame is retransmitted automatically (it keeps its
  place in its queue) unless one-shot. An error-passive node that has transmitted waits 8 more bit
  times (suspend transmission) after the intermission before it may start; another node may start meanwhile.
* Bus-off: the node neither transmits, acknowledges nor counts errors; it keeps its queue. It counts
  sequences of 11 recessive bits as ``floor(run / 11)`` per recessive run, a run being the recessive
  tail of each frame (ACK delimiter + EOF + intermission = 11 bits) or error frame (error delimiter +
  intermission = 11 bits) plus the idle time that follows, up to the next SOF. Recessive runs inside
  frames (at most 5 bits with stuffing) are ignored; a passive error flag is counted as not recessive.
  On the 128th sequence the node is error-active again with TEC = REC = 0 (automatic recovery); on a
  quiet bus that is 128 x 11 = 1408 bit times after the end of the error flag that put it bus-off.
* Disturbances (:meth:`CanBusModel.error_frame_at`) at bit time ``t`` destroy the frame on the bus if ``t``
  is before the last bit of its EOF (flag from ``t + 1``); on an idle bus they produce an error frame
  that every node counts as a receive error; during the last EOF bit, an intermission or an error frame
  they are ignored (overload frames are not modelled).

Laziness: a frame's outcome is committed only when :meth:`CanBusModel.run_until` passes its end (or the
start of its error flag), so a caller may submit at any time ``>= now`` and the result is the same as if
all submissions had been known in advance (submissions after an SOF do not take part in that arbitration).
Disturbances are absolute times and behave the same way; ``corrupt_next`` and the counter hooks act on
whatever is not yet committed.

Lockstep use (one call sequence per MSRC tick ``n``)::

    bus.run_until_tick(n)            # frames with delivery_tick <= n, in order
    bus.submit_at_tick(node, n, ...) # what the nodes sent during tick n
    bus.next_event_tick()            # when the next frame completes, if nothing else is submitted
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

from hil.canbus.bits import IFS_BITS, TAIL_BITS, stuffed_len_cached
from hil.canbus.confinement import (
    RECOVERY_SEQUENCE_BITS,
    RECOVERY_SEQUENCES,
    ErrorCounters,
    ErrorState,
)
from hil.canbus.records import (
    BusCounters,
    BusEvent,
    ErrorFrame,
    NodeName,
    NodeStatus,
    StateChange,
    Transmission,
)
from hil.canbus.timebase import TimeBase

#: Error flag (active or passive) [bit times].
ERROR_FLAG_BITS: int = 6
#: Error delimiter [bit times].
ERROR_DELIMITER_BITS: int = 8
#: Suspend transmission of an error-passive transmitter [bit times].
SUSPEND_BITS: int = 8
#: Recessive bits at the end of a good frame: ACK delimiter + EOF (the intermission follows) [bit times].
_FRAME_RECESSIVE_TAIL: int = 1 + 7


def arbitration_key(can_id: int, *, extended: bool = False, remote: bool = False) -> int:
    """The 32-bit arbitration field as sent (lower wins): id/base id, RTR or SRR, IDE, ext id, RTR.

    Standard: ``id(11) RTR IDE=0`` then zeros; extended: ``base(11) SRR=1 IDE=1 ext(18) RTR``.
    """
    if extended:
        return ((can_id >> 18) << 21) | (1 << 20) | (1 << 19) | ((can_id & 0x3FFFF) << 1) | int(remote)
    return (can_id << 21) | (int(remote) << 20)


@dataclass(slots=True)
class _Frame:
    seq: int
    submit_bits: int
    key: int
    can_id: int
    data: bytes
    extended: bool
    remote: bool
    dlc: int
    one_shot: bool
    stuffed_bits: int
    attempts: int = 0


@dataclass(slots=True)
class _Node:
    name: NodeName
    counters: ErrorCounters
    pending: list[_Frame] = field(default_factory=list)
    suspend_until: int = 0
    one_shot: bool = False
    boff_since: int = 0
    boff_seen: int = 0
    sent: int = 0
    received: int = 0
    corrupt: deque[int | None] = field(default_factory=deque)


class _Plan(NamedTuple):
    """What happens next on the bus, if nothing more is submitted: a pure function of the state."""

    start: int
    commit_at: int
    node: _Node | None
    frame: _Frame | None
    error_at: int | None
    kind: str
    receivers: tuple[_Node, ...]
    corrupt_from: _Node | None  # whose corruption spec is consumed (None: the bus-wide one), if kind crc/bit
    recoveries: tuple[_Node, ...]
    commit_tick: int  # the MSRC tick of commit_at (first tick boundary at or after it)


class CanBusModel:
    """One classic CAN bus: queues, arbitration, stuffed durations, errors and fault confinement.

    ``rec_after_passive``: REC after a good reception when REC > 127 (ISO: 119..127).
    ``history``: how many past bus occupancies :meth:`load` can see.
    """

    def __init__(self, nodes: Iterable[NodeName] = (), *, timebase: TimeBase | None = None,
                 rec_after_passive: int = 127, history: int = 1 << 16) -> None:
        self.timebase = timebase if timebase is not None else TimeBase()
        self._bits_to_tick_ceil = self.timebase.bits_to_tick_ceil
        self.rec_after_passive = rec_after_passive
        self._nodes: dict[NodeName, _Node] = {}
        self._bus_off: dict[NodeName, _Node] = {}
        self._now = 0
        self._idle_from = 0
        self._run_start = 0
        self._seq = 0
        self._frame_seq = 0
        self._disturbances: list[int] = []
        self._corrupt_any: deque[int | None] = deque()
        self._plan_cache: _Plan | None = None
        self._plan_valid = False
        self._others: dict[NodeName | None, tuple[_Node, ...]] = {}  # receivers by sender, none bus-off
        self._intervals: deque[tuple[int, int]] = deque(maxlen=history)
        self._frames = 0
        self._error_frames = 0
        self._frame_busy = 0
        self._error_busy = 0
        self._stuff_bits = 0
        self.state_changes: list[StateChange] = []
        self._new_changes: list[StateChange] = []
        for n in nodes:
            self.add_node(n)

    # ---------------------------------------------------------------- nodes and submissions
    def add_node(self, node: NodeName) -> None:
        """Attach a node (it acknowledges and receives from now on); no-op if attached."""
        if node not in self._nodes:
            self._nodes[node] = _Node(node, ErrorCounters(rec_after_passive=self.rec_after_passive))
            self._others.clear()
            self._invalidate()

    @property
    def nodes(self) -> tuple[NodeName, ...]:
        """Attached nodes, in attachment order."""
        return tuple(self._nodes)

    @property
    def now(self) -> int:
        """Time up to which the bus has been run [bit times]."""
        return self._now

    def has_pending(self, node: NodeName) -> bool:
        """``node`` has a frame queued or on the bus, not yet transmitted."""
        n = self._nodes.get(node)
        return n is not None and bool(n.pending)

    @property
    def disturbed(self) -> bool:
        """An error frame or a corruption is scheduled (fault injection)."""
        return bool(self._disturbances or self._corrupt_any
                    or any(n.corrupt for n in self._nodes.values()))

    def set_one_shot(self, node: NodeName, one_shot: bool = True) -> None:
        """One-shot mode for a node: a failed frame is dropped, not retransmitted."""
        self._node(node).one_shot = one_shot

    def submit(self, node: NodeName, t_bits: int, can_id: int, data: bytes = b"", *, extended: bool = False,
               remote: bool = False, dlc: int | None = None, one_shot: bool | None = None) -> int:
        """Queue a frame at ``node`` at bit time ``t_bits`` (``>= now``); returns its frame sequence number.

        The node is attached if it was not. ``one_shot`` overrides the node's mode for this frame.
        """
        if t_bits < self._now:
            raise ValueError(f"submit at {t_bits} bits is in the past (now = {self._now})")
        n = self._nodes.get(node)
        if n is None:
            self.add_node(node)
            n = self._nodes[node]
        data = bytes(data)
        length = stuffed_len_cached(can_id, data, extended, remote, dlc)
        code = (0 if dlc is None else dlc) if remote else len(data)
        self._frame_seq += 1
        key = arbitration_key(can_id, extended=extended, remote=remote)
        frame = _Frame(self._frame_seq, t_bits, key, can_id, data, extended, remote, code,
                       n.one_shot if one_shot is None else one_shot, length)
        n.pending.append(frame)
        self._replan_for_submission(n, frame)
        return self._frame_seq

    def submit_at_tick(self, node: NodeName, tick: int, can_id: int, data: bytes = b"", *,
                       extended: bool = False, remote: bool = False, dlc: int | None = None,
                       one_shot: bool | None = None) -> int:
        """:meth:`submit` at the first bit boundary at or after the start of MSRC tick ``tick``."""
        return self.submit(node, self.timebase.tick_to_bits_ceil(tick), can_id, data, extended=extended,
                           remote=remote, dlc=dlc, one_shot=one_shot)

    # ---------------------------------------------------------------- fault injection
    def corrupt_next(self, node: NodeName | None = None, count: int = 1, *,
                     at_bit: int | None = None) -> None:
        """Make the next ``count`` transmissions (of ``node``, or of any node) fail, detected by all nodes.

        ``at_bit=None``: a CRC error, flagged from the bit after the ACK delimiter. Otherwise a bit error
        at offset ``at_bit`` from SOF (flag from the next bit; clipped to the last-but-one EOF bit).
        "Next" means not yet committed: a frame already on the bus but not finished may be hit.
        """
        if count < 0 or (at_bit is not None and at_bit < 0):
            raise ValueError("count and at_bit must be non-negative")
        target = self._corrupt_any if node is None else self._node(node).corrupt
        target.extend([at_bit] * count)
        self._invalidate()

    def error_frame_at(self, t_bits: int) -> bool:
        """A disturbance at bit time ``t_bits`` (``>= now``); returns False if it falls in an error frame
        or an intermission already committed (it is ignored)."""
        if t_bits < self._now:
            raise ValueError(f"disturbance at {t_bits} bits is in the past (now = {self._now})")
        if t_bits < self._idle_from:
            return False
        if t_bits not in self._disturbances:
            bisect.insort(self._disturbances, t_bits)
        self._invalidate()
        return True

    def force_bus_off(self, node: NodeName) -> None:
        """Test hook: put ``node`` bus-off now (TEC = 256); it recovers like after a real bus-off."""
        self.set_counters(node, 256, self._node(node).counters.rec)

    def set_counters(self, node: NodeName, tec: int, rec: int) -> None:
        """Test hook: set a node's TEC and REC now (its state follows; TEC > 255 is bus-off).

        Takes effect at ``now``: a frame already on the bus but not yet committed is re-planned with the
        new state (so a node forced bus-off mid-frame loses that frame's slot rather than erroring).
        """
        n = self._node(node)
        change = n.counters.set(tec, rec)
        self._record(self._now, n, change, "forced")
        if change is not None and change[1] is ErrorState.BUS_OFF:
            n.boff_since, n.boff_seen = self._now, 0
        self._invalidate()

    # ---------------------------------------------------------------- reading
    def status(self, node: NodeName) -> NodeStatus:
        """State and counters of one node."""
        n = self._node(node)
        return NodeStatus(n.name, n.counters.state, n.counters.tec, n.counters.rec, len(n.pending),
                          n.boff_seen if n.counters.state is ErrorState.BUS_OFF else 0, n.sent, n.received)

    def is_bus_off(self, node: NodeName) -> bool:
        """``node`` is bus-off now: it takes part in no frame, it receives none."""
        return node in self._bus_off

    def counters(self) -> BusCounters:
        """Cumulative frame, error-frame and busy-bit counters."""
        return BusCounters(self._frames, self._error_frames, self._frame_busy, self._error_busy,
                           self._frame_busy + self._error_busy, self._stuff_bits)

    def take_state_changes(self) -> list[StateChange]:
        """State changes recorded since the last call (all of them stay in :attr:`state_changes`)."""
        out, self._new_changes = self._new_changes, []
        return out

    def load(self, t0_bits: int, t1_bits: int) -> float:
        """Bus utilisation over ``[t0_bits, t1_bits)``: busy bit times / window bit times.

        Busy = frames and error frames including their intermission, as committed so far (run the bus to
        ``t1_bits`` first). Only the last ``history`` occupancies are kept.
        """
        if t1_bits <= t0_bits:
            raise ValueError("empty window")
        busy = 0
        for s, e in reversed(self._intervals):
            if e <= t0_bits:
                break
            busy += max(0, min(e, t1_bits) - max(s, t0_bits))
        return busy / (t1_bits - t0_bits)

    # ---------------------------------------------------------------- time
    def next_event_time(self) -> int | None:
        """When :meth:`run_until` will next record something (end of EOF of the next good frame, first bit of
        the next error flag, or a bus-off recovery) if nothing more is submitted or injected [bit times];
        None if the bus will stay idle."""
        plan = self._plan_cache if self._plan_valid else self._plan()
        t = None if plan is None else plan.commit_at
        if not self._bus_off:
            return t
        for n in self._bus_off_nodes():
            r = self._recovery_time(n)
            if (plan is None or r <= plan.start) and (t is None or r < t):
                t = r
        return t

    def next_event_tick(self) -> int | None:
        """:meth:`next_event_time` as the MSRC tick of delivery (first tick boundary at or after it)."""
        if not self._bus_off:
            plan = self._plan_cache if self._plan_valid else self._plan()
            return None if plan is None else plan.commit_tick
        t = self.next_event_time()
        return None if t is None else self._bits_to_tick_ceil(t)

    def run_events_until(self, t_bits: int) -> list[BusEvent]:
        """Advance to ``t_bits``; return the frames and error frames committed on the way, in time order.

        A good frame is committed when ``end_bits <= t_bits``, an error frame when ``error_bits <= t_bits``.
        """
        if t_bits < self._now:
            raise ValueError(f"cannot run back to {t_bits} bits (now = {self._now})")
        out: list[BusEvent] = []
        while True:
            plan = self._plan_cache if self._plan_valid else self._plan()
            if plan is None or plan.commit_at > t_bits:
                if self._bus_off:
                    self._commit_recoveries(t_bits if plan is None else min(t_bits, plan.start))
                break
            out.append(self._commit(plan))
        self._now = t_bits
        return out

    def run_each_event(self, t_bits: int, each: Callable[[BusEvent], None]) -> None:
        """Advance to ``t_bits`` one event at a time: to the instant of the next one (:meth:`next_event_time`,
        a bus-off recovery included), then ``each(event)`` for what was committed, with :attr:`now` at that
        instant, so that ``each`` may submit a frame that takes part in the next arbitration (a FIFO's next
        frame); then to ``t_bits`` (:meth:`run_events_until`, ``each`` for anything committed on the way)."""
        last = -1
        while True:
            if self._bus_off:
                t = self.next_event_time()
            else:
                plan = self._plan_cache if self._plan_valid else self._plan()
                t = None if plan is None else plan.commit_at
            if t is None or t > t_bits or t <= last:
                break
            last = t
            for ev in self.run_events_until(max(t, self._now)):
                each(ev)
        for ev in self.run_events_until(t_bits):
            each(ev)

    def run_until(self, t_bits: int) -> list[Transmission]:
        """Advance to ``t_bits``; return the good frames completed (``end_bits <= t_bits``), in order."""
        return [e for e in self.run_events_until(t_bits) if isinstance(e, Transmission)]

    def run_until_tick(self, tick: int) -> list[Transmission]:
        """Advance to the start of MSRC tick ``tick``: the good frames with ``delivery_tick <= tick``."""
        return self.run_until(max(self._now, self.timebase.tick_to_bits_floor(tick)))

    # ---------------------------------------------------------------- internals
    def _node(self, node: NodeName) -> _Node:
        try:
            return self._nodes[node]
        except KeyError:
            raise KeyError(f"unknown node {node!r}") from None

    def _invalidate(self) -> None:
        self._plan_valid = False

    def _replan_for_submission(self, n: _Node, frame: _Frame) -> None:
        """``frame`` was queued at ``n``: keep the plan where the frame cannot change it.

        A frame queued after the planned SOF cannot take part in that arbitration; one queued at the
        SOF of a planned frame cannot move the SOF (its node's first possible start is not earlier),
        and takes part only if its node may start there, when it either loses (the plan stands) or
        wins (the same SOF, receivers and disturbance, with this frame). Otherwise: plan afresh.
        """
        plan = self._plan_cache
        t = frame.submit_bits
        if not self._plan_valid or plan is None or t < plan.start or (t == plan.start and plan.frame is None):
            self._plan_valid = False
        elif t == plan.start and self._ready_time(n) == t:
            best = plan.frame
            assert best is not None  # a frame's plan (checked above)
            if (frame.key, t, frame.seq) < (best.key, best.submit_bits, best.seq):
                d = self._disturbances[0] if self._disturbances else None
                self._plan_cache = self._frame_plan(t, n, frame, plan.recoveries, d)

    def _bus_off_nodes(self) -> list[_Node]:
        return list(self._bus_off.values()) if self._bus_off else []

    def _recovery_time(self, n: _Node) -> int:
        a = max(self._run_start, n.boff_since)
        return a + RECOVERY_SEQUENCE_BITS * (RECOVERY_SEQUENCES - n.boff_seen)

    def _record(self, t: int, n: _Node, change: tuple[ErrorState, ErrorState] | None, cause: str) -> None:
        if change is None:
            return
        if change[1] is ErrorState.BUS_OFF:
            self._bus_off[n.name] = n
        elif change[0] is ErrorState.BUS_OFF:
            del self._bus_off[n.name]
        self._seq += 1
        sc = StateChange(self._seq, t, n.name, change[0], change[1], n.counters.tec, n.counters.rec, cause)
        self.state_changes.append(sc)
        self._new_changes.append(sc)

    def _plan(self) -> _Plan | None:
        if self._plan_valid:
            return self._plan_cache
        self._plan_cache = self._make_plan()
        self._plan_valid = True
        return self._plan_cache

    def _make_plan(self) -> _Plan | None:
        """The next event from scratch: a disturbance of the idle bus, the winner of the next
        arbitration and its outcome, or None (nothing waits, nothing is injected)."""
        s, ready = self._ready()
        recoveries = self._recoveries() if self._bus_off else []
        d = self._disturbances[0] if self._disturbances else None
        if d is not None and (s is None or d < s):
            rec = tuple(n for r, n in recoveries if r <= d) if recoveries else ()
            return _Plan(d, d + 1, None, None, d + 1, "idle", self._receivers(None, rec), None, rec,
                         self._bits_to_tick_ceil(d + 1))
        if s is None:
            return None
        frame, sender = self._arbitrate(s, ready)
        rec = tuple(n for r, n in recoveries if r <= s) if recoveries else ()
        return self._frame_plan(s, sender, frame, rec, d)

    def _ready(self) -> tuple[int | None, list[tuple[int, _Node]]]:
        """Each node with a frame waiting and the first instant it may start: bus idle, its suspend or
        bus-off recovery end, its earliest submission [bit times]; and the earliest (None: no frame)."""
        ready: list[tuple[int, _Node]] = []
        s: int | None = None
        for n in self._nodes.values():
            if n.pending:
                t = self._ready_time(n)
                ready.append((t, n))
                if s is None or t < s:
                    s = t
        return s, ready

    def _ready_time(self, n: _Node) -> int:
        """The first instant node ``n``, with a frame waiting, may start: bus idle, its suspend or
        bus-off recovery end, its earliest submission [bit times]."""
        pending = n.pending
        floor = self._recovery_time(n) if n.counters.state is ErrorState.BUS_OFF else n.suspend_until
        first = pending[0].submit_bits if len(pending) == 1 else min(f.submit_bits for f in pending)
        return max(self._idle_from, floor, first)

    def _recoveries(self) -> list[tuple[int, _Node]]:
        """The bus-off nodes, in attachment order, with their recovery time on a quiet bus [bit times]."""
        return [(self._recovery_time(n), n) for n in self._nodes.values()
                if n.counters.state is ErrorState.BUS_OFF]

    def _receivers(self, sender: _Node | None, rec: tuple[_Node, ...]) -> tuple[_Node, ...]:
        """The nodes that receive (and acknowledge) a frame of ``sender`` (None: a disturbance of the
        idle bus): all others that are not bus-off or recover before it starts (``rec``). Without a
        bus-off node, one tuple per sender, kept until a node is attached."""
        if self._bus_off:
            return tuple(n for n in self._nodes.values() if n is not sender
                         and (n.counters.state is not ErrorState.BUS_OFF or n in rec))
        name = None if sender is None else sender.name
        others = self._others.get(name)
        if others is None:
            others = self._others[name] = tuple(n for n in self._nodes.values() if n is not sender)
        return others

    @staticmethod
    def _arbitrate(s: int, ready: list[tuple[int, _Node]]) -> tuple[_Frame, _Node]:
        """The frame that wins the arbitration at SOF ``s`` [bit times] and its sender: lowest arbitration
        field among the frames submitted by ``s`` of the nodes ready at ``s``, then submission, then call."""
        best: tuple[tuple[int, int, int], _Frame, _Node] | None = None
        for t, n in ready:
            if t != s:
                continue
            for f in n.pending:
                if f.submit_bits <= s:
                    order = (f.key, f.submit_bits, f.seq)
                    if best is None or order < best[0]:
                        best = (order, f, n)
        assert best is not None
        return best[1], best[2]

    def _frame_plan(self, s: int, sender: _Node, frame: _Frame, rec: tuple[_Node, ...],
                    d: int | None) -> _Plan:
        """The outcome of ``frame`` started at ``s``: good, or the first of a corruption, the
        disturbance ``d`` and an ACK error (no receiver) [bit times]."""
        receivers = self._receivers(sender, rec)
        length = frame.stuffed_bits
        end = s + length + TAIL_BITS
        error_at: int | None = None
        kind = "ok"
        corrupt_from: _Node | None = None
        spec_queue = sender.corrupt if sender.corrupt else self._corrupt_any if self._corrupt_any else None
        if spec_queue is not None:
            at = spec_queue[0]
            error_at = s + (length + 3 if at is None else min(at, length + TAIL_BITS - 2) + 1)
            kind = "crc" if at is None else "bit"
            corrupt_from = sender if sender.corrupt else None
        if d is not None and d < end - 1 and (error_at is None or d + 1 < error_at):
            error_at, kind, corrupt_from = d + 1, "disturbance", None
        if not receivers and (error_at is None or s + length + 2 < error_at):
            error_at, kind, corrupt_from = s + length + 2, "ack", None
        commit = end if error_at is None else error_at
        return _Plan(s, commit, sender, frame, error_at, kind, receivers, corrupt_from, rec,
                     self._bits_to_tick_ceil(commit))

    def _commit_recoveries(self, limit: int) -> None:
        for n in self._bus_off_nodes():
            r = self._recovery_time(n)
            if r <= limit:
                self._recover(n, r)

    def _recover(self, n: _Node, t: int) -> None:
        self._record(t, n, n.counters.recover(), "bus-off recovery")
        n.suspend_until = t
        n.boff_seen = 0
        self._invalidate()

    def _break_recessive_run(self, t: int, recovered: tuple[_Node, ...]) -> None:
        """SOF (or a disturbance) at ``t``: recoveries due before it, then count the run for the rest."""
        for n in recovered:
            self._recover(n, self._recovery_time(n))
        for n in self._bus_off_nodes():
            a = max(self._run_start, n.boff_since)
            if t > a:
                n.boff_seen += (t - a) // RECOVERY_SEQUENCE_BITS

    def _commit(self, plan: _Plan) -> BusEvent:
        """Make ``plan`` happen: the recessive run it ends, then the frame or the error frame."""
        if plan.recoveries or self._bus_off:
            self._break_recessive_run(plan.start, plan.recoveries)
        self._plan_valid = False
        return self._commit_frame(plan) if plan.error_at is None else self._commit_error(plan)

    def _commit_frame(self, plan: _Plan) -> Transmission:
        """The planned frame went through: counters, occupancy, the record."""
        s = plan.start
        sender, frame = plan.node, plan.frame
        assert sender is not None and frame is not None
        stuffed = frame.stuffed_bits
        end = s + stuffed + TAIL_BITS
        busy_until = end + IFS_BITS
        frame.attempts += 1
        sender.pending.remove(frame)
        counters = sender.counters
        change = counters.transmit_ok()
        if change is not None:
            self._record(end, sender, change, "transmitted")
        sender.sent += 1
        for r in plan.receivers:
            change = r.counters.receive_ok()
            if change is not None:
                self._record(end, r, change, "received")
            r.received += 1
        self._run_start = end - _FRAME_RECESSIVE_TAIL
        self._idle_from = busy_until
        if counters.state is ErrorState.PASSIVE:
            sender.suspend_until = busy_until + SUSPEND_BITS
        self._frames += 1
        self._frame_busy += busy_until - s
        self._stuff_bits += stuffed - (54 if frame.extended else 34) - 8 * len(frame.data)
        self._intervals.append((s, busy_until))
        if self._disturbances:
            self._drop_disturbances(busy_until)
        self._seq += 1
        return Transmission(self._seq, sender.name, frame.can_id, frame.data, frame.extended,
                            frame.remote, frame.dlc, frame.submit_bits, s, end, busy_until,
                            plan.commit_tick, frame.attempts, frame.seq)

    def _commit_error(self, plan: _Plan) -> ErrorFrame:
        """The planned error frame: counters (retransmission or drop), occupancy, the record."""
        s = plan.start
        sender, frame = plan.node, plan.frame
        err = plan.error_at
        assert err is not None
        flag_end = err + ERROR_FLAG_BITS
        end = flag_end + ERROR_DELIMITER_BITS
        busy_until = end + IFS_BITS
        active = any(r.counters.state is ErrorState.ACTIVE for r in plan.receivers)
        retransmit = False
        if plan.kind in ("crc", "bit"):
            (plan.corrupt_from.corrupt if plan.corrupt_from is not None else self._corrupt_any).popleft()
        if sender is not None and frame is not None:
            active = active or sender.counters.state is ErrorState.ACTIVE
            frame.attempts += 1
            lone = plan.kind == "ack"
            change = sender.counters.transmit_error(lone_ack_error=lone)
            self._record(err, sender, change, f"{plan.kind} error")
            if frame.one_shot:
                sender.pending.remove(frame)
            else:
                retransmit = True
            state = sender.counters.state
            if state is ErrorState.PASSIVE:
                sender.suspend_until = busy_until + SUSPEND_BITS
            elif state is ErrorState.BUS_OFF:
                sender.boff_since, sender.boff_seen = err, 0
        for r in plan.receivers:
            self._record(err, r, r.counters.receive_error(), f"{plan.kind} error")
        self._run_start = flag_end
        self._idle_from = busy_until
        self._error_frames += 1
        self._error_busy += busy_until - s
        self._intervals.append((s, busy_until))
        self._drop_disturbances(busy_until)
        self._seq += 1
        return ErrorFrame(self._seq, None if sender is None else sender.name,
                          None if frame is None else frame.can_id, b"" if frame is None else frame.data,
                          False if frame is None else frame.extended, plan.kind, s, err, end, busy_until,
                          active, retransmit, 0 if frame is None else frame.attempts,
                          None if frame is None else frame.seq)

    def _drop_disturbances(self, before: int) -> None:
        i = bisect.bisect_left(self._disturbances, before)
        del self._disturbances[:i]
