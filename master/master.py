"""The asyncio master controller: speaks only CAN, through ``protocol``.

It discovers the axes and checks their protocol version, produces its heartbeat, drives each
axis's state machine, runs the SYNC -> FEEDBACK -> DEMAND cycle, and always leaves the axes in a
safe state (IDLE, then PRE-OPERATIONAL with the power stages off) on exit, error or Ctrl-C.

All waiting goes through :meth:`Master.sleep_until`, which also sends the heartbeat when it is due
and drains the bus; so one coroutine does everything, deterministically, whatever the clock.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can

from master.clock import Clock
from protocol import messages as m
from protocol.errors import (
    AxisFaultError,
    BusError,
    DecodeError,
    ParameterAbortError,
    ProtocolError,
)
from protocol.ids import MASTER_NODE_ID
from protocol.messages import PROTOCOL_VERSION
from protocol.objects import from_raw, to_raw
from protocol.states import AxisMode, NmtCommand, NodeState
from protocol.timing import DEFAULT_HEARTBEAT_MS, FEEDBACK_WINDOW_US


@dataclass
class RemoteAxis:
    """The master's view of one axis controller (like canopen's RemoteNode)."""

    node_id: int
    identity: m.Identity | None = None
    state: int = -1  #: last NodeState from heartbeat or feedback
    mode: int = 0
    last_feedback: m.Feedback | None = None
    position_unwrapped: int | None = None  #: [counts], unwrapped by the master across samples
    emcys: list[m.Emcy] = field(default_factory=list)
    last_heartbeat_s: float = -1.0  #: clock time of the last heartbeat [s]
    missed_feedback: int = 0  #: consecutive SYNCs without FEEDBACK

    def update_position(self, raw16: int) -> int:
        if self.position_unwrapped is None:
            self.position_unwrapped = raw16 - 65536 if raw16 >= 32768 else raw16
        else:
            d = (raw16 - self.position_unwrapped) & 0xFFFF
            self.position_unwrapped += d - 65536 if d >= 32768 else d
        return self.position_unwrapped


class Master:
    """One master on one bus."""

    def __init__(self, bus: can.BusABC, clock: Clock, node_ids: Sequence[int] = (1, 2),
                 period_s: float = 0.01, heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
                 on_frame: Callable[[m.Frame], None] | None = None) -> None:
        self.bus = bus
        self.clock = clock
        self.axes = {nid: RemoteAxis(nid) for nid in node_ids}
        self.period_s = period_s
        self.heartbeat_s = heartbeat_ms / 1000.0
        self._next_hb = 0.0
        self._sync_counter = 0
        self._req_id = 0
        self._sdo_replies: dict[tuple[int, int], m.SdoResponse] = {}
        self._feedback: dict[int, dict[int, m.Feedback]] = {}
        self.rx_malformed = 0  #: frames the master could not decode
        self._on_frame = on_frame
        self.sync_time_s = 0.0  #: time of the last SYNC [s]
        #: SYNCs in a row an axis may miss (its last FEEDBACK is reused) before the master gives up
        self.max_missed_feedback = 2
        self.stale_feedback = 0  #: how often a FEEDBACK was reused
        #: an axis silent (no heartbeat) this long while FEEDBACK is missing is lost [s]
        self.axis_timeout_s = 0.5

    # ------------------------------------------------------------------ plumbing
    def send(self, frame: m.Frame) -> None:
        can_id, data = m.encode(frame)
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except can.CanError as exc:
            raise BusError(f"send of {type(frame).__name__} failed: {exc}") from exc

    def drain(self) -> None:
        """Read everything waiting on the bus and dispatch it."""
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                continue
            try:
                frame = m.decode(msg.arbitration_id, bytes(msg.data))
            except DecodeError:
                self.rx_malformed += 1
                continue
            self._dispatch(frame)

    def _dispatch(self, frame: m.Frame) -> None:
        if self._on_frame is not None:
            self._on_frame(frame)
        node = getattr(frame, "node", 0)
        axis = self.axes.get(node)
        if axis is None:
            return
        if isinstance(frame, m.Identity):
            axis.identity = frame
        elif isinstance(frame, m.Heartbeat):
            axis.state = frame.node_state
            axis.last_heartbeat_s = self.clock.now()
        elif isinstance(frame, m.Feedback):
            axis.last_feedback = frame
            axis.state, axis.mode = frame.state, frame.mode
            self._feedback.setdefault(frame.counter, {})[node] = frame
        elif isinstance(frame, m.Emcy):
            axis.emcys.append(frame)
        elif isinstance(frame, m.SdoResponse):
            self._sdo_replies[(node, frame.req_id)] = frame

    async def sleep_until(self, t_s: float) -> None:
        """Wait until ``t_s``, producing the heartbeat on time and draining the bus."""
        while True:
            now = self.clock.now()
            if self._next_hb <= now + 1e-12:
                self.send(m.Heartbeat(MASTER_NODE_ID, 0x05, int(NodeState.OPERATIONAL)))
                self._next_hb = now + self.heartbeat_s
            wake = min(t_s, self._next_hb)
            if wake > now:
                await self.clock.sleep_until(wake)
            self.drain()
            if self.clock.now() >= t_s - 1e-12:
                return

    async def sleep(self, dt_s: float) -> None:
        await self.sleep_until(self.clock.now() + dt_s)

    # ------------------------------------------------------------------ services
    async def discover(self, timeout_s: float = 0.5) -> None:
        """NMT RESET_COMM to all; every axis must announce an IDENTITY with our protocol major."""
        for ax in self.axes.values():
            ax.identity = None
        self.send(m.Nmt(int(NmtCommand.RESET_COMM), 0))
        await self.sleep(timeout_s)
        for ax in self.axes.values():
            if ax.identity is None:
                raise ProtocolError(f"axis {ax.node_id} did not answer discovery within {timeout_s} s")
            if ax.identity.protocol_major != PROTOCOL_VERSION[0]:
                raise ProtocolError(
                    f"axis {ax.node_id} speaks protocol {ax.identity.protocol_major}."
                    f"{ax.identity.protocol_minor}, the master {PROTOCOL_VERSION[0]}.{PROTOCOL_VERSION[1]}"
                )

    async def sdo(self, node: int, op: int, index: int, value: float | int = 0,
                  timeout_s: float = 0.1) -> float | int:
        """Read or write one parameter; matched to its reply by the request id."""
        self._req_id = (self._req_id + 1) & 0xFF
        rid = self._req_id
        raw = to_raw(index, value) if op == m.SDO_WRITE else 0
        self.send(m.SdoRequest(node, rid, op, index, raw))
        deadline = self.clock.now() + timeout_s
        while self.clock.now() < deadline:
            await self.sleep(0.001)
            reply = self._sdo_replies.pop((node, rid), None)
            if reply is not None:
                if reply.index != index:
                    raise ProtocolError(f"axis {node}: reply to request {rid} names 0x{reply.index:04X}")
                if reply.status != 0:
                    raise ParameterAbortError(node, index, reply.value)
                return from_raw(index, reply.value)
        raise ProtocolError(f"axis {node}: no reply to parameter 0x{index:04X} in {timeout_s} s")

    async def read(self, node: int, index: int) -> float | int:
        return await self.sdo(node, m.SDO_READ, index)

    async def write(self, node: int, index: int, value: float | int) -> None:
        await self.sdo(node, m.SDO_WRITE, index, value)

    def nmt(self, command: NmtCommand, node: int = 0) -> None:
        self.send(m.Nmt(int(command), node))

    def set_mode(self, node: int, mode: AxisMode, fault_reset: bool = False) -> None:
        self.send(m.Mode(node, int(mode), fault_reset))

    async def start(self) -> None:
        """Axes to OPERATIONAL (IDLE mode)."""
        self.nmt(NmtCommand.START)
        await self.sleep(0.01)
        for nid in self.axes:
            self.set_mode(nid, AxisMode.IDLE)
        await self.sleep(0.01)

    async def safe_stop(self) -> None:
        """Leave the axes safe: IDLE (0 V), then PRE-OPERATIONAL (power stages off)."""
        for nid in self.axes:
            self.set_mode(nid, AxisMode.IDLE)
        await self.sleep(0.005)
        self.nmt(NmtCommand.ENTER_PREOP)
        await self.sleep(0.005)

    # ------------------------------------------------------------------ the cycle
    async def sync(self) -> tuple[int, dict[int, m.Feedback]]:
        """Send SYNC, wait the feedback window, return (counter, feedback per axis)."""
        counter = self._sync_counter
        self._sync_counter = (counter + 1) & 0xFF
        self.sync_time_s = self.clock.now()
        self.send(m.Sync(counter, int(round(self.period_s * 1e6))))
        await self.sleep_until(self.sync_time_s + FEEDBACK_WINDOW_US * 1e-6)
        fb = self._feedback.pop(counter, {})
        self._feedback.clear()
        for nid, f in fb.items():
            self.axes[nid].update_position(f.position)
            if f.state == NodeState.FAULT:
                raise AxisFaultError(nid, self._last_fault(nid))
        now = self.clock.now()
        for nid, ax in self.axes.items():
            if nid in fb:
                ax.missed_feedback = 0
                continue
            ax.missed_feedback += 1
            if ax.missed_feedback > self.max_missed_feedback or ax.last_feedback is None:
                raise ProtocolError(f"no FEEDBACK for SYNC {counter} from axis {nid} "
                                    f"({ax.missed_feedback} in a row)")
            fb[nid] = ax.last_feedback  # a late frame on a real bus: reuse the last one, once
            self.stale_feedback += 1
            if ax.last_heartbeat_s >= 0 and now - ax.last_heartbeat_s > self.axis_timeout_s:
                raise ProtocolError(f"axis {nid}: no heartbeat for {now - ax.last_heartbeat_s:.2f} s")
        return counter, fb

    def _last_fault(self, nid: int) -> int:
        emcys = [e for e in self.axes[nid].emcys if e.fault]
        return emcys[-1].fault if emcys else 0

    @property
    def next_counter(self) -> int:
        return self._sync_counter

    async def end_of_period(self) -> None:
        await self.sleep_until(self.sync_time_s + self.period_s)
