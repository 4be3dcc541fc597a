"""The rig: N emulated axis firmwares + the plant + one python-can Bus per node.

Time is the virtual clock :attr:`Rig.now` in MSRC ticks. :meth:`Rig.advance_to` runs every axis
tick by tick, integrates the plant over each PWM hold interval (two ticks), drains each axis's bus
once per 16-slice cycle, and delivers received frames to the firmware ``latency_ticks`` after their
receipt (the modelled transmission + mailbox latency). Every frame on the bus is written to the CAN
log stamped with virtual time, so the same inputs and seed give byte-identical logs. With a
``bus_model`` (:class:`hil.embedded_bus.EmbeddedBus`, the embedded bus) the model delivers and logs
the frames instead, at their end-of-frame instants, and ``latency_ticks`` is not used.
"""

from __future__ import annotations

import heapq
import queue
import sys
from collections import OrderedDict, deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import can

from axis_fw import batch
from axis_fw.board import Board
from axis_fw.firmware import AxisFirmware
from axis_fw.generic import DEFAULT_BOOT_MS, DEFAULT_TRANSITION_MS, GenericAxisFirmware
from axis_fw.schedule import slices_running
from hil.physical import RigParams
from hil.plant import Plant
from hil.plant.equations import contact_begins, stop_engaged
from hil.quiet_run import run_quiet
from protocol.dictionary import PROFILES
from protocol.timegrant import TIME_GRANT_IDS
from protocol.timing import SLICES_PER_CYCLE, TICK_S

#: Receipt-to-mailbox latency [ticks] (~125 us: one 8-byte frame at 1 Mbit/s plus controller).
DEFAULT_LATENCY_TICKS: int = 3
#: The plant is integrated over each PWM hold interval [ticks] (Actuation every two interrupts).
PLANT_STEP_TICKS: int = 2

#: Function codes an axis transmits on: EMCY, TPDO1 (FEEDBACK), TPDO2 (STATUS), SDO response, heartbeat.
_AXIS_TX_CODES = (0x080, 0x180, 0x280, 0x580, 0x700)
#: ... and in the generic profile TPDO3 and TPDO4 too.
_GENERIC_TX_CODES = (0x380, 0x480)
#: How many of an axis's last frames a bus may still hand back to it [frames].
_ECHO_WINDOW = 64
#: How many duty plans (:meth:`Rig._plan`, one per set of SMPV buffers) the rig keeps [plans];
#: beyond it the oldest goes, one per new plan. (Dropping them all at once freed some 135 000
#: objects in one go, 5-9 ms of a real-time run's 0.67 ms rig deadline: its only work misses.)
PLAN_CACHE_SIZE: int = 4096
#: A phase's duty [0..1] by its MSRC count [counts], as ``Board.duties`` computes it (count / 256):
#: the plans share these floats, and a new plan allocates none (4096 plans of 24 floats each were
#: 3.4 MB that a real-time run's memory grew by, its page faults, in the paced part)
_DUTY_OF_COUNT: dict[int, float] = {c: c / 256.0 for c in range(256 + 1)}


def axis_factory(profile: str, boot_ms: int | None = None, transition_ms: int | None = None
                 ) -> Callable[[int, Board], AxisFirmware]:
    """The firmware class of ``profile`` (with the generic profile's timings [ms]); a bad value
    raises ValueError with a one-line message."""
    if profile not in PROFILES:
        raise ValueError(f"profile: got {profile!r}; accepted: {', '.join(PROFILES)}")
    if profile == "icddr":
        for name, value in (("boot_ms", boot_ms), ("transition_ms", transition_ms)):
            if value is not None:
                raise ValueError(f"{name}: only the generic profile has it (got profile 'icddr')")
        return AxisFirmware
    boot = DEFAULT_BOOT_MS if boot_ms is None else boot_ms
    latency = DEFAULT_TRANSITION_MS if transition_ms is None else transition_ms
    GenericAxisFirmware(1, None, boot, latency)  # checks the values before any rig is built
    return lambda nid, board: GenericAxisFirmware(nid, board, boot, latency)


_ALL_INTERVALS = tuple(range(SLICES_PER_CYCLE // PLANT_STEP_TICKS))
#: Where a batched cycle that starts at slice s ends when the quiet runs may take over: after the
#: first slice from s whose task answers the bus (SendData, which sends the FEEDBACK a SYNC asks
#: for; GetMode), so that the rest of the cycle, quiet again, runs compiled (``hil.quiet_run``)
#: rather than in Python to the cycle's end [slice]. Cut short or not, a batch's result is the
#: tick loop's.
_BUSY_END: tuple[int, ...] = tuple(
    min([t + 1 for t in slices_running("send_data") + slices_running("get_mode") if t >= s]
        or [SLICES_PER_CYCLE]) for s in range(SLICES_PER_CYCLE))


def _may_hold_frames(bus: can.BusABC) -> bool:
    """False only for a python-can virtual bus whose receive queue is empty (then a drain would
    find nothing; checking is far cheaper than a ``recv`` that times out)."""
    q = getattr(bus, "queue", None)
    return not isinstance(q, queue.Queue) or q.qsize() > 0


class BusModelHook(Protocol):
    """A bus model that runs in the rig's virtual time (:class:`hil.embedded_bus.EmbeddedBus`)."""

    def attach(self, rig: Rig) -> None: ...

    def on_wake(self, now: int) -> None: ...

    def reaches_axes(self) -> bool:
        """Something pending may reach an axis (else the wake-ups to come are the axes' own)."""
        ...

    def wake_delivers_only(self, tick: int) -> bool:
        """The wake-up at ``tick`` only completes frames (no action due)."""
        ...

    def sender(self, bus: can.BusABC) -> Callable[[int, bytes], None] | None:
        """A direct ``(can_id, data)`` send for one of the model's endpoints (None: use ``send``)."""
        ...

    def batch_safe(self) -> bool:
        """True while nothing but the frames' own timing depends on when :meth:`on_wake` runs
        for the axes' frames (no observers or filters that read the bus's present tick)."""
        ...


def _no_wake(now: int) -> None:
    return None


class Rig:
    """Axis firmwares on a plant, each with its own bus."""

    def __init__(self, buses: Sequence[can.BusABC], params: RigParams | None = None, seed: int = 0,
                 node_ids: Sequence[int] = (1, 2), latency_ticks: int = DEFAULT_LATENCY_TICKS,
                 log: Callable[[can.Message], None] | None = None, channel: str = "can0",
                 bus_model: BusModelHook | None = None, batched: bool = True,
                 profile: str = "icddr", boot_ms: int | None = None,
                 transition_ms: int | None = None) -> None:
        firmware = axis_factory(profile, boot_ms, transition_ms)
        if len(buses) != len(node_ids):
            raise ValueError("one bus per axis node is needed")
        if len(node_ids) != 2:
            raise ValueError("the IC DDR plant has two positioning axes; node_ids must have 2 ids")
        self.params = params if params is not None else RigParams()
        self.plant = Plant(self.params, seed=seed)
        self.buses = list(buses)
        self.node_ids = tuple(node_ids)
        self.latency_ticks = latency_ticks
        self.channel = channel
        self._log = log
        self.now: int = 0  #: virtual time [ticks]
        #: run whole 16-slice cycles at once where nothing the batch does not model happens
        #: (:meth:`_cycle_batched`); False: tick by tick throughout. Both give the same log.
        #: With a bus model a batch ends before the model's next wake-up (a delivery to an axis,
        #: an action), and runs only while the model says that is safe (``batch_safe``)
        self.batched = batched
        self._bus_model = bus_model
        #: inside a batched cycle: (the cycle's first tick, (A1, A2) [rad] at the batch's start and
        #: after each interval, the cycle's first interval in the batch)
        self._batch: tuple[int, list[tuple[float, float]], int] | None = None
        self.slices_batched = 0  #: slices run in batches (:meth:`_cycle_batched`), per axis
        self.quiet_slices = 0  #: slices run compiled (:mod:`hil.quiet_run`; in slices_batched too)
        #: duty plans by SMPV sets (:meth:`_plan`), at most :data:`PLAN_CACHE_SIZE`, oldest out first
        self._plans: OrderedDict[tuple[tuple[int, ...], ...], list[tuple[float, float, float]]] = (
            OrderedDict())
        self._last_plan: dict[int, tuple[Any, ...]] = {}
        self.firmwares: list[AxisFirmware] = []
        #: the boards' resolver readers as the rig made them (``hil.quiet_run`` reads the plant
        #: itself only while a board still has its own)
        self._readers = [self._rdc_reader(axis) for axis in range(len(node_ids))]
        for axis, nid in enumerate(node_ids):
            board = Board()
            board.rdc = self._readers[axis]
            self.firmwares.append(firmware(nid, board))
        self.profile = profile  #: the emulated axes' profile (``protocol.dictionary.PROFILES``)
        codes = _AXIS_TX_CODES + (_GENERIC_TX_CODES if profile == "generic" else ())
        self._own_ids = {code + nid for nid in node_ids for code in codes}
        #: per axis, its last frames sent on its bus: a bus that hands them back (udp_multicast)
        #: is told from another sender on the axis's own ids (:meth:`receive`)
        self._sent: list[deque[tuple[int, bytes]]] = [deque(maxlen=_ECHO_WINDOW) for _ in node_ids]
        self._pending: list[tuple[int, int, int, int, bytes]] = []  # (due, seq, axis, id, data)
        self._seq = 0
        self.frames_in = 0  #: frames received from the bus (not from our own axes)
        self.frames_ignored = 0  #: error, remote and extended-id frames dropped by the filters
        self.frames_out = 0  #: frames our axes sent
        #: times an arm entered a hard stop (A1 or q2 = A2 - A1 beyond its stop), checked once per
        #: 16-slice cycle (1.5 kHz; a contact with the stiff stops lasts tens of ms); the rig's
        #: truth, never seen by the master
        self.hard_stop_contacts = 0
        self._in_stop = False
        p = self.params
        self._stops = (p.stop_A1_rad[0], p.stop_A1_rad[1], p.stop_q2_rad[0], p.stop_q2_rad[1])
        #: with a bus model, it delivers the frames (at its delivery ticks) and logs them; the rig
        #: calls its ``on_wake`` at the start of tick ``wake_tick`` [ticks], which it keeps up to date
        self.wake_tick: int = sys.maxsize
        self._on_wake: Callable[[int], None] = _no_wake
        #: per axis, the bus model's direct send of a frame, where nothing logs the rig's frames
        #: (the model logs them at delivery): no ``can.Message`` per frame
        self._senders: list[Callable[[int, bytes], None] | None] = [None] * len(self.buses)
        if bus_model is not None:
            self._on_wake = bus_model.on_wake
            bus_model.attach(self)
            if log is None:
                self._senders = [bus_model.sender(b) for b in self.buses]
        #: drain the buses at the start of :meth:`advance_to` and every cycle (off when a real-time
        #: loop reads them itself, as frames arrive: :mod:`hil.rig_server`)
        self.drain_while_advancing = True
        #: run quiet slices compiled (:mod:`hil.quiet_run`): with a bus model (which delivers every
        #: frame at a wake-up) and the plant's compiled kernel
        self._quiet = batched and bus_model is not None and self.plant.jit
        self._quiet_consts: tuple[Any, ...] | None = None  # hil.quiet_run's, made at its first run
        self._runs_table: bool | None = None  # both firmwares run axis_fw.tasks' own tasks
        self._flush_tx()

    def _rdc_reader(self, axis: int) -> Callable[[], int]:
        plant = self.plant
        fws = self.firmwares
        resolver = plant.resolvers[axis]

        def read() -> int:
            b = self._batch
            if b is not None:  # inside a batched cycle: the position after the intervals so far
                # (Plant.read_resolver_at, called directly)
                return resolver.read(b[1][((fws[axis].now - b[0]) >> 1) - b[2]][axis])
            return plant.read_resolver(axis)

        return read

    # -------------------------------------------------------------- time
    def advance_to(self, tick: int) -> None:
        """Run the world up to virtual time ``tick`` [ticks]."""
        drain = self.drain_while_advancing
        if drain:
            self._drain_buses()
        fws = self.firmwares
        plant = self.plant
        pending = self._pending
        b0, b1 = fws[0].board, fws[1].board
        h = PLANT_STEP_TICKS * TICK_S
        model = self._bus_model
        while self.now < tick:
            if self.batched:
                if self.wake_tick == self.now + 1 and model is not None and model.batch_safe():
                    # the start of the next tick: its wake-up first, as the tick loop does (the
                    # firmwares' clocks still read the tick before), then the tick can be batched
                    self.now += 1
                    self._on_wake(self.now)
                    self.now -= 1
                s0 = self.now % SLICES_PER_CYCLE
                if fws[0].tx or fws[1].tx:  # a frame received made an EMCY: the tick sends it
                    s1 = s0
                else:  # ticks now+1 .. now+(s1-s0); a wake-up tick itself runs in the loop below
                    s1 = min(SLICES_PER_CYCLE, s0 + tick - self.now,
                             s0 + self.wake_tick - 1 - self.now)
                if model is not None and not model.batch_safe():
                    s1 = s0
                elif self._quiet:
                    if run_quiet(self, tick):
                        continue
                    # the slices with work in Python, then back to the quiet runs
                    s1 = min(s1, _BUSY_END[s0])
                if (s1 - s0 > 1 and batch.can_batch(fws[0], s0) and batch.can_batch(fws[1], s0)):
                    self._cycle_batched(s0, s1)
                    if self.now % SLICES_PER_CYCLE == 0:
                        self._check_stops()
                    continue
            self.now += 1
            now = self.now
            if now >= self.wake_tick:
                self._on_wake(now)
            while pending and pending[0][0] <= now:
                _, _, axis, can_id, data = heapq.heappop(pending)
                fws[axis].on_frame(can_id, data)
            for fw in fws:
                if fw.now >= now:  # ran ahead in a batched cycle cut short
                    continue
                fw.tick()
                if fw.tx:
                    self._send_tx(fw)
            if now & 1:  # Actuation just wrote the SMPVs for the next two ticks
                plant.step(h, b0.duties(), b1.duties())
            if drain and now % SLICES_PER_CYCLE == 0:
                self._drain_buses()
                self._check_stops()
        if self.wake_tick <= self.now:  # a batch ran past the completion of its axes' frames
            self._on_wake(self.now)

    def _check_stops(self) -> None:
        """Count a new hard-stop contact at a cycle's end (``equations.stop_engaged``,
        ``equations.contact_begins``)."""
        x = self.plant.state.x
        a1 = x[0]
        inside = stop_engaged(a1, x[1] - a1, *self._stops)
        if contact_begins(inside, self._in_stop):
            self.hard_stop_contacts += 1
        self._in_stop = inside

    def _cycle_batched(self, s0: int, s1: int) -> None:
        """Slices ``s0 .. s1 - 1`` of the present 16-slice cycle at once (the whole cycle, or the
        part of it before the time asked for), with the same result as ticking through them.

        The plant integrates the PWM intervals in one ``step_many`` on the duties planned from each
        axis's SMPV buffer; the resolver is read from the recorded positions. The firmwares run
        segment by segment (``axis_fw.batch``), both axes per segment, and before any slice reads
        the plant the rig checks that the duties the boards showed are the plan. If not (a fault,
        the stage switched, an NMT reset), the plant goes back to where the batch began, replays
        the intervals as they really were, and the cycle goes on tick by tick.
        """
        fws = self.firmwares
        fw0, fw1 = fws
        plant = self.plant
        pending = self._pending
        base = self.now - s0
        h = PLANT_STEP_TICKS * TICK_S
        plan0, plan1 = self._plan(fw0, s0), self._plan(fw1, s0)
        mark0, mark1 = fw0.board.changes, fw1.board.changes
        j0, j1 = (s0 + 1) // 2, (s1 + 1) // 2  # the intervals that end in the batch
        st = plant.state
        saved = (st.x.copy(), st.t_s)
        pos = [(float(saved[0][0]), float(saved[0][1]))]
        if j1 > j0:
            pos += plant.step_many(h, plan0[j0:j1], plan1[j0:j1], record=_ALL_INTERVALS[:j1 - j0])
            t = saved[1]
            for _ in range(j1 - j0):
                t += h
            st.t_s = t
        self._batch = (base, pos, j0)
        run = batch.run_slices
        dirty0: list[tuple[int, batch.Duties]] = []
        dirty1: list[tuple[int, batch.Duties]] = []
        tx0: list[tuple[int, int]] = []
        tx1: list[tuple[int, int]] = []
        for a, z in batch.SEGMENTS:
            a, z = max(a, s0), min(z, s1)
            if a >= z:
                continue
            d0: Sequence[batch.Delivery] = ()
            d1: Sequence[batch.Delivery] = ()
            held = None
            if pending and pending[0][0] <= base + z:
                d0, d1, held = [], [], []
                while pending and pending[0][0] <= base + z:
                    item = heapq.heappop(pending)
                    held.append(item)
                    (d1 if item[2] else d0).append((item[0] - base - 1, item[3], item[4]))
            stop = run(fw0, a, z, base, mark0, d0, dirty0, tx0)
            stop = run(fw1, a, stop, base, mark1, d1, dirty1, tx1)
            if held:  # frames for slices that a reset cut off go tick by tick, as they were
                for item in held:
                    if item[0] - base - 1 >= stop:
                        heapq.heappush(pending, item)
            if tx0 or tx1:
                self._emit_batched(base, (tx0, tx1))
                tx0.clear()
                tx1.clear()
            if stop < z or dirty0 or dirty1:
                self._batch = None
                for d in (dirty0, dirty1):
                    if d and 2 * d[0][0] < min(batch.last_read(a, z), stop - 1):
                        raise RuntimeError(
                            f"batched cycle: the outputs changed in slice {2 * d[0][0]}, before a "
                            "resolver read of the same segment (axis_fw.batch.CHANGES_OUTPUTS)")
                st.x, st.t_s = saved
                real0, real1 = dict(dirty0), dict(dirty1)
                for j in range(j0, (stop + 1) // 2):
                    plant.step(h, real0.get(j, plan0[j]), real1.get(j, plan1[j]))
                self.now = base + stop
                return
        self._batch = None
        self.now = base + s1
        self.slices_batched += s1 - s0
        if s1 == SLICES_PER_CYCLE and any(map(_may_hold_frames, self.buses)):
            self._drain_buses()

    def _plan(self, fw: AxisFirmware, s0: int) -> list[tuple[float, float, float]] | list[None]:
        """The duties of the eight intervals of the present cycle, if nothing changes: the SMPV
        buffer that slice 0 swaps in (before slice 0), or swapped in (after it)."""
        if not fw.board.outputs_enabled:
            return [None] * 8
        smb = fw._smb_front if s0 else fw._smb_back
        a, b, c = smb[0], smb[1], smb[2]
        last = self._last_plan.get(fw.node_id)
        if last is not None and last[0] is a and last[1] is b and last[2] is c:
            return last[3]  # the same SMPV sets as this axis's last plan
        key = (a, b, c)
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) >= PLAN_CACHE_SIZE:
                self._plans.popitem(last=False)
            duty = _DUTY_OF_COUNT
            try:
                plan = [(duty[x], duty[y], duty[z]) for x, y, z in zip(*key)]
            except KeyError:  # a count outside 0..256: computed alike
                plan = [(x / 256.0, y / 256.0, z / 256.0) for x, y, z in zip(*key)]
            self._plans[key] = plan
        self._last_plan[fw.node_id] = (a, b, c, plan)
        return plan

    def _emit_batched(self, base: int, txm: tuple[list[tuple[int, int]], ...]) -> None:
        """Log and send the frames of a batched segment as the tick loop would have: by slice,
        axis 0 first."""
        if not (txm[0] or txm[1]):
            return
        items = []
        for i, marks in enumerate(txm):
            lo = 0
            for s, hi in marks:
                items.append((s, i, lo, hi))
                lo = hi
        items.sort()
        for s, i, lo, hi in items:
            self.now = base + s + 1
            self._emit(i, self.firmwares[i].tx[lo:hi])
        for i, marks in enumerate(txm):
            if marks:
                self.firmwares[i].tx.clear()

    def _emit(self, axis: int, frames: Sequence[tuple[int, bytes]]) -> None:
        """Log and send frames of an axis, stamped now: the one way frames leave the rig."""
        send = self._senders[axis]
        if send is not None:
            for can_id, data in frames:
                send(can_id, data)
            self.frames_out += len(frames)
            return
        sent = self._sent[axis]
        for can_id, data in frames:
            msg = self._stamp(can_id, data)
            if self._log is not None:
                self._log(msg)
            self.buses[axis].send(msg)
            sent.append((can_id, bytes(data)))
            self.frames_out += 1

    def run_for(self, seconds: float) -> None:
        self.advance_to(self.now + int(round(seconds / TICK_S)))

    @property
    def time_s(self) -> float:
        return self.now * TICK_S

    # -------------------------------------------------------------- frames
    def _stamp(self, can_id: int, data: bytes) -> can.Message:
        return can.Message(timestamp=self.now * TICK_S, arbitration_id=can_id, data=data,
                           is_extended_id=False, channel=self.channel)

    def _send_tx(self, fw: AxisFirmware) -> None:
        self._emit(self.firmwares.index(fw), fw.tx)
        fw.tx.clear()

    def _flush_tx(self) -> None:
        for fw in self.firmwares:
            if fw.tx:
                self._send_tx(fw)

    def drain(self) -> int:
        """Read every bus now; returns how many frames were queued for the firmware."""
        before = self._seq
        self._drain_buses()
        return self._seq - before

    def _drain_buses(self) -> None:
        for axis, bus in enumerate(self.buses):
            while True:
                msg = bus.recv(timeout=0.0)
                if msg is None:
                    break
                self.receive(axis, msg)

    def receive(self, axis: int, msg: can.Message) -> None:
        """Take one frame read from axis ``axis``'s bus: filtered, logged (once, from axis 0's
        bus) and queued for the firmware ``latency_ticks`` from now."""
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            self.frames_ignored += 1  # outside the 11-bit data-frame contract: filtered
            return
        can_id = msg.arbitration_id
        if can_id in TIME_GRANT_IDS:
            return  # the rig's time-grant exchange
        if can_id in self._own_ids:
            if can_id & 0x7F != self.node_ids[axis]:
                return  # the other axis's own frame (logged when sent)
            sent = self._sent[axis]
            key = (can_id, bytes(msg.data))
            if key in sent:  # this axis's own frame handed back (udp_multicast loops them back)
                sent.remove(key)
                return
            # else someone else sends on this axis's own transmit id: the firmware counts and
            # reports it
        data = bytes(msg.data)
        if self._log is not None and (axis == 0 or can_id in self._own_ids):  # logged once
            self.frames_in += 1
            msg = self._stamp(can_id, data)
            msg.is_rx = False  # the log's seat is the master's: its frames are Tx, the axes' Rx
            self._log(msg)
        self._seq += 1
        heapq.heappush(self._pending, (self.now + self.latency_ticks, self._seq, axis, can_id, data))
