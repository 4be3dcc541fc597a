"""The embedded bus: the virtual-time CAN bus model (:mod:`hil.canbus`) between the master and the
rig's axes, in place of python-can's in-process ``virtual`` interface.

python-can's ``virtual`` bus delivers a frame the instant it is sent, so frames share timestamps and
overlap on the wire. Here every frame goes through :class:`~hil.canbus.model.CanBusModel`: its
stuffed duration at the bit rate, arbitration between contending nodes, queueing, bus load, error
frames and fault confinement decide when (and whether) it arrives. python-can stays the transport
wherever it is one (socketcan, hardware): that path is the plain :class:`~hil.rig.Rig`.

How it plugs in
---------------
* Each node gets a :class:`ModelBus`, a :class:`can.BusABC`: the master's is its ordinary bus, the
  axes' are the rig's ``buses``. ``send`` submits the frame to the model at the rig's virtual time
  :attr:`Rig.now <hil.rig.Rig.now>` [ticks]: for an axis, the tick whose task sent it; for the
  master, the tick at which the rig is paused while the master runs (the master only runs inside
  ``LockstepClock.sleep_until``, between two ``advance_to`` calls).
* The rig calls :meth:`EmbeddedBus.on_wake` at the start of tick ``rig.wake_tick``: the next
  instant the model completes a frame (its delivery tick, the first tick boundary at or after the
  end of its EOF) or a scheduled action (a fault of a scenario) is due. Each completed frame is
  handed to every other node at that tick (an axis's ``on_frame``, before the axis's tick runs; the
  master's inbox, read by its ``recv``), and written once to the CAN log stamped with its
  end-of-frame instant ``end_bits / bitrate`` [s]. So the log is the wire: in time order, and no
  two frames overlap.
* Transmit queues: the master's is FIFO, as one SocketCAN socket's is (frames leave in the order
  sent: a MOVE sent just before a SYNC goes first); an axis's is priority-ordered, like a CAN
  controller's mailboxes (the model's own queue). A FIFO's next frame enters the model at the end
  of the frame before it, so it still takes part in the next arbitration.
* Fault hooks: :attr:`EmbeddedBus.sender_filter` sees every frame a node sends before it reaches
  the bus (drop, delay, duplicate, reorder, truncate); :meth:`EmbeddedBus.at` schedules an action
  at a tick (error frames, bus-off, a babbling node, a stall...); :attr:`EmbeddedBus.observers`
  see every bus event (frames and error frames).
"""

from __future__ import annotations

import functools
import heapq
import sys
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any

import can

from hil.canbus import CanBusModel, ErrorState, StateChange, TimeBase, Transmission
from hil.canbus.records import BusEvent, NodeName

if TYPE_CHECKING:
    from hil.rig import Rig

#: The master's node name on the model.
MASTER: str = "master"

#: ``sender_filter(node, tick, can_id, data) -> [(delay_ticks, can_id, data), ...]``: what really
#: enters the bus for one frame sent (``[]`` drops it, two entries duplicate it).
SenderFilter = Callable[[NodeName, int, int, bytes], Sequence[tuple[int, int, bytes]]]


class ModelBus(can.BusABC):
    """One node's python-can face of the embedded bus (``recv`` never blocks: virtual time)."""

    def __init__(self, hub: EmbeddedBus, node: NodeName, channel: str) -> None:
        super().__init__(channel=channel)
        self.channel_info = f"CAN bus model node {node!r}"
        self._hub = hub
        self.node = node
        self.inbox: deque[can.Message] = deque()  #: frames delivered, not yet read

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.is_error_frame:
            return  # not a frame a controller sends
        if msg.is_extended_id or msg.is_remote_frame:  # outside the contract: on the wire, unfiltered
            self._hub.enqueue(self.node, self._hub.now, msg.arbitration_id, bytes(msg.data),
                              extended=msg.is_extended_id, remote=msg.is_remote_frame,
                              dlc=msg.dlc if msg.is_remote_frame else None)
            return
        self._hub.submit(self.node, msg.arbitration_id, bytes(msg.data))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame delivered that passes the bus's filters (``set_filters``: python-can's
        ``BusABC._matches_filters``, as its ``VirtualBus`` applies them), or None: never blocks.
        Frames that do not pass are dropped, as a controller's acceptance filter drops them."""
        inbox = self.inbox
        while inbox:
            msg = inbox.popleft()
            if self._matches_filters(msg):
                return msg
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(), True

    def shutdown(self) -> None:
        self.inbox.clear()
        super().shutdown()


class EmbeddedBus:
    """The bus model, its nodes (master + axes + ``extra_nodes``) and the rig's wake-ups."""

    def __init__(self, node_ids: Sequence[int] = (1, 2), *, log: Callable[[can.Message], None] | None = None,
                 channel: str = "can0", extra_nodes: Iterable[NodeName] = (),
                 timebase: TimeBase | None = None, fifo_nodes: Iterable[NodeName] = (MASTER,)) -> None:
        self.node_ids = tuple(node_ids)
        self.channel = channel
        self.model = CanBusModel(nodes=[MASTER, *self.node_ids, *extra_nodes], timebase=timebase)
        self._bitrate = self.model.timebase.bitrate
        self._tick_to_bits_ceil = self.model.timebase.tick_to_bits_ceil
        self._log = log
        self._rig: Rig | None = None
        self._axis_index: dict[NodeName, int] = {}
        self._changes_seen = 0  #: the model's state changes handled (``_tell_bus_off``)
        #: by sender: the indexes in ``rig.firmwares`` of the axes that receive its frames
        self._receiving_axes: dict[NodeName, tuple[int, ...]] = {}
        self.endpoints: dict[NodeName, ModelBus] = {n: ModelBus(self, n, channel)
                                                    for n in (MASTER, *self.node_ids)}
        self._actions: list[tuple[int, int, Callable[[int], None]]] = []
        self._seq = 0
        #: sees each frame a node sends before the bus does (fault injection); None: unchanged
        self.sender_filter: SenderFilter | None = None
        #: called with every bus event (good frames and error frames), in time order
        self.observers: list[Callable[[BusEvent], None]] = []
        #: nodes whose transmit queue is FIFO (one socket on SocketCAN: frames leave in the order
        #: sent); the others' are priority-ordered mailboxes, as in the model
        self._fifo: dict[NodeName, deque[tuple[int, int, bytes, dict[str, Any]]]] = {
            n: deque() for n in fifo_nodes}
        self._enqueued: dict[int, int] = {}  # frame seq -> bit time it entered its FIFO
        #: submission-to-SOF of the frame just delivered, FIFO wait included [bit times]
        self.last_queueing_bits: int = 0
        self.frames: int = 0  #: good frames delivered
        self.error_frames: int = 0  #: error frames on the bus

    # ---------------------------------------------------------------- wiring
    def attach(self, rig: Rig) -> None:
        """Called by the rig's constructor (before its first frame is sent)."""
        self._rig = rig
        self._axis_index = {nid: i for i, nid in enumerate(rig.node_ids)}
        self._receiving_axes = {}
        self._rewake()

    def axis_buses(self) -> list[can.BusABC]:
        """The axes' endpoints, in node-id order (the rig's ``buses``)."""
        return [self.endpoints[n] for n in self.node_ids]

    @property
    def master_bus(self) -> ModelBus:
        return self.endpoints[MASTER]

    @property
    def now(self) -> int:
        """The rig's virtual time [ticks] (0 before a rig is attached)."""
        return self._rig.now if self._rig is not None else 0

    def shutdown(self) -> None:
        for ep in self.endpoints.values():
            ep.shutdown()

    # ---------------------------------------------------------------- frames and actions
    def submit(self, node: NodeName, can_id: int, data: bytes, tick: int | None = None) -> None:
        """``node`` sends a frame at ``tick`` [ticks] (default: now), through the sender filter
        (``enqueue`` and ``at`` keep the rig's wake-up up to date)."""
        t = self.now if tick is None else tick
        if self.sender_filter is None:
            self.enqueue(node, t, can_id, data)
        else:
            for delay, cid, d in self.sender_filter(node, t, can_id, data):
                if delay <= 0:
                    self.enqueue(node, t, cid, d)
                else:
                    self.at(t + delay, _Submit(self, node, cid, d))

    def enqueue(self, node: NodeName, tick: int, can_id: int, data: bytes, **flags: Any) -> None:
        """Into ``node``'s transmit queue at ``tick`` [ticks], past the sender filter."""
        t_bits = self._tick_to_bits_ceil(tick)
        q = self._fifo.get(node)
        if q is None:
            if flags:
                self.model.submit(node, t_bits, can_id, data, **flags)
            else:  # the usual frame: no keyword arguments to build
                self.model.submit(node, t_bits, can_id, data)
        else:
            q.append((t_bits, can_id, data, flags))
            if len(q) == 1:
                self._start_head(node, t_bits)
        self._rewake()

    def _start_head(self, node: NodeName, t_bits: int) -> None:
        t0, can_id, data, flags = self._fifo[node][0]
        seq = self.model.submit(node, max(t_bits, self.model.now), can_id, data, **flags)
        self._enqueued[seq] = t0

    def at(self, tick: int, action: Callable[[int], None]) -> None:
        """Run ``action(tick)`` at the start of tick ``tick`` [ticks] (before the bus delivers)."""
        self._seq += 1
        heapq.heappush(self._actions, (max(tick, self.now), self._seq, action))
        self._rewake()

    def batch_safe(self) -> bool:
        """The rig may run a batch of slices up to the next wake-up (``hil.rig``): without
        observers or a sender filter, the axes' frames submitted in a batch are handled at the
        next wake-up with the same bit times, the axes ignore each other's frames, and the master
        reads only after the batch, so the log and every delivery are those of the tick loop."""
        return not self.observers and self.sender_filter is None

    def sender(self, bus: can.BusABC) -> Callable[[int, bytes], None] | None:
        """For one of this model's endpoints, what its ``send`` of a standard data frame does,
        without the ``can.Message``: ``(can_id, data)`` submitted now by its node (the rig's
        frames out). None for any other bus."""
        if isinstance(bus, ModelBus) and bus._hub is self:
            return functools.partial(self.submit, bus.node)
        return None

    def wake_delivers_only(self, tick: int) -> bool:
        """The wake-up at ``tick`` [ticks] only completes frames (no action is due by then): what
        it does to an axis is put a frame in a mailbox (``AxisFirmware.on_frame``)."""
        return not self._actions or self._actions[0][0] > tick

    def reaches_axes(self) -> bool:
        """Something pending may reach an axis: a due action, a disturbance, or a frame queued by
        a node other than the axes (the master's, an extra node's). When not, every wake-up to
        come (until someone sends) only completes the axes' own frames, which the other axis
        ignores (``Mailboxes.route``) and the master reads after the rig's advance: the rig may
        run past those wake-ups and handle them afterwards, in time order (``hil.quiet_run``)."""
        if self._actions or self.model.disturbed:
            return True
        axes = self._axis_index
        if any(q for n, q in self._fifo.items() if n not in axes):
            return True
        return any(self.model.has_pending(n) for n in self.model.nodes if n not in axes)

    def on_wake(self, now: int) -> None:
        """The rig reached ``rig.wake_tick``: due actions, then the frames completed by ``now``."""
        actions = self._actions
        while actions and actions[0][0] <= now:
            _, _, action = heapq.heappop(actions)
            action(now)
        model = self.model
        # event by event: a FIFO's next frame enters at the end of the one before
        model.run_each_event(max(model.now, model.timebase.tick_to_bits_floor(now)), self._handle)
        self._rewake()

    def _handle(self, ev: BusEvent) -> None:
        """One bus event, the model at its instant: deliver a good frame, start the next frame of the
        sender's FIFO when this one is done with, tell the observers."""
        if isinstance(ev, Transmission):
            self._deliver(ev)
            done = True
        else:
            self.error_frames += 1
            done = ev.frame_seq is not None and not ev.retransmit  # one-shot: dropped
        changes = self.model.state_changes
        if len(changes) > self._changes_seen:
            self._tell_bus_off(changes)
        q = self._fifo.get(ev.sender) if done else None
        if q:
            q.popleft()
            if q:
                self._start_head(ev.sender, self.model.now)
        for obs in self.observers:
            obs(ev)

    def _deliver(self, tx: Transmission) -> None:
        """A good frame: to the log, the other axes, and the master's inbox (as a ``can.Message``
        stamped with its end-of-frame instant [s], made only if the log or the master takes it;
        the log is written from the master's seat: the master's frames Tx, the axes' Rx)."""
        self.frames += 1
        self.last_queueing_bits = tx.start_bits - self._enqueued.pop(tx.frame_seq, tx.submit_bits)
        sender = tx.sender
        to_master = sender != MASTER
        msg = None
        if to_master or self._log is not None:
            msg = can.Message(timestamp=tx.end_bits / self._bitrate, arbitration_id=tx.can_id,
                              data=tx.data, is_extended_id=tx.extended, is_remote_frame=tx.remote,
                              channel=self.channel, dlc=tx.dlc, is_rx=to_master)
            if self._log is not None:  # the master's seat: its own frames Tx, the axes' Rx
                self._log(msg)
        rig = self._rig
        if rig is not None and not (tx.extended or tx.remote):
            fws = rig.firmwares
            model = self.model
            for i in self._axes_receiving(sender):
                if not model.is_bus_off(rig.node_ids[i]):  # a bus-off node receives nothing
                    fws[i].on_frame(tx.can_id, tx.data)
            if not to_master:
                rig.frames_in += 1
        elif rig is not None:
            rig.frames_ignored += 1  # remote or 29-bit: filtered before the firmware
        if msg is not None and to_master:
            self.endpoints[MASTER].inbox.append(msg)

    def _tell_bus_off(self, changes: list[StateChange]) -> None:
        """An axis's controller went bus-off or recovered: its firmware learns it (as a real
        controller's status interrupt tells it), ``axis_fw.bus_off``."""
        rig = self._rig
        for sc in changes[self._changes_seen:]:
            i = self._axis_index.get(sc.node)
            if rig is None or i is None:
                continue
            if sc.new is ErrorState.BUS_OFF:
                rig.firmwares[i].on_bus_off()
            elif sc.old is ErrorState.BUS_OFF:
                rig.firmwares[i].on_bus_recovered()
        self._changes_seen = len(changes)

    def _axes_receiving(self, sender: NodeName) -> tuple[int, ...]:
        """The indexes in ``rig.firmwares`` of the axes that receive ``sender``'s frames (all but
        the sender), in node-id order; one entry per node that sends."""
        axes = self._receiving_axes.get(sender)
        if axes is None:
            axes = self._receiving_axes[sender] = tuple(
                i for nid, i in self._axis_index.items() if nid != sender)
        return axes

    def _rewake(self) -> None:
        rig = self._rig
        if rig is None:
            return
        t = self.model.next_event_tick()
        wake = sys.maxsize if t is None else t
        if self._actions and self._actions[0][0] < wake:
            wake = self._actions[0][0]
        rig.wake_tick = wake

    # ---------------------------------------------------------------- reading
    def load(self, t0_tick: int, t1_tick: int) -> float:
        """Bus load over ``[t0_tick, t1_tick)`` [ticks] (0..1), from the model's occupancies."""
        tb = self.model.timebase
        return self.model.load(tb.tick_to_bits_floor(t0_tick), tb.tick_to_bits_floor(t1_tick))


class _Submit:
    """A delayed submission (an action)."""

    def __init__(self, hub: EmbeddedBus, node: NodeName, can_id: int, data: bytes) -> None:
        self.hub, self.node, self.can_id, self.data = hub, node, can_id, data

    def __call__(self, tick: int) -> None:
        self.hub.enqueue(self.node, tick, self.can_id, self.data)
