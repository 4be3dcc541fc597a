"""The suite's only way to the node: CAN frames through a python-can bus, time from a clock.

:class:`NodeLink` is a small master for one node under test. Every frame received is recorded as
an :class:`Rx` with a time stamp, in one of two ways:

* ``message_stamps=False`` (a real bus, ``master.clock.WallClock``): the clock's ``now()`` at the
  drain that found the frame. The link drains after every sleep and waits in steps of
  ``resolution_s``, so a stamp is late by at most one step plus the host's scheduling jitter; the
  suite's limits are widened to match.
* ``message_stamps=True`` (the embedded rig in lockstep): the frame's own timestamp. The rig stamps
  every frame with the virtual time of the tick its firmware sent it in, and its buses preserve
  those stamps (python-can's ``preserve_timestamps``), so the stamp is exact whatever the poll step.

Frames the link sends leave at the clock's ``now()``: in lockstep the rig takes them from the bus at
that very tick.

While ``heartbeat`` is on, the link produces the master's heartbeat (node 127, OPERATIONAL) every
``heartbeat_s``, as the master does; a check of the consumer switches it off.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

import can

from master.clock import Clock
from master.sdo_client import SdoClient
from protocol import messages as m
from protocol import sdo
from protocol.dictionary import DICTIONARY
from protocol.errors import BusError
from protocol.ids import MASTER_NODE_ID, FunctionCode
from protocol.od import Value
from protocol.sdo import SdoAbortedError
from protocol.states import NmtCommand, NmtState
from protocol.timing import DEFAULT_HEARTBEAT_MS, SDO_TIMEOUT_S


@dataclass(frozen=True)
class Rx:
    """A frame received from the bus."""

    t: float  #: clock time of the drain that found it [s]
    can_id: int
    data: bytes


class NodeLink:
    """Frames to and from one node, on one bus, in the time of one clock."""

    def __init__(self, bus: can.BusABC, clock: Clock, node: int, resolution_s: float,
                 heartbeat_ms: int = DEFAULT_HEARTBEAT_MS, message_stamps: bool = False) -> None:
        if not 1 <= node <= 127:
            raise ValueError(f"node must be 1..127, got {node}")
        if not resolution_s > 0:
            raise ValueError(f"resolution_s must be > 0, got {resolution_s}")
        self.bus = bus
        self.clock = clock
        self.node = node
        self.resolution_s = resolution_s  #: poll step of every wait [s]
        self.message_stamps = message_stamps  #: stamp frames with their own timestamp
        self.heartbeat = True  #: produce the master's heartbeat
        self.heartbeat_s = heartbeat_ms / 1000.0  #: its period [s]
        self.last_heartbeat_s = -1.0  #: when the master heartbeat was last sent [s]
        self._next_hb = 0.0
        self.rx: list[Rx] = []  #: every frame received, oldest first
        #: COB-ID base of the RPDO that carries the controlword (``NodeProfile.control_cob``)
        self.control_cob = int(FunctionCode.CONTROL)
        self.sdo = SdoClient(node, self._send_sdo, self.sleep, clock.now, poll_s=resolution_s)

    # -------------------------------------------------------------- ids of the node under test
    def id_of(self, code: FunctionCode) -> int:
        return int(code) + self.node

    # -------------------------------------------------------------- sending
    def send_raw(self, can_id: int, data: bytes) -> float:
        """Send one frame; returns the clock time it was sent at [s]."""
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=bytes(data), is_extended_id=False))
        except can.CanError as exc:
            raise BusError(f"send of id 0x{can_id:03X} failed: {exc}") from exc
        return self.clock.now()

    def _send_sdo(self, can_id: int, data: bytes) -> None:
        self.send_raw(can_id, data)

    def send(self, frame: m.Frame) -> float:
        return self.send_raw(*m.encode(frame))

    def nmt(self, command: NmtCommand) -> float:
        return self.send(m.Nmt(int(command), self.node))

    def sync(self, counter: int | None) -> float:
        return self.send(m.Sync(counter))

    def control(self, controlword: int) -> float:
        return self.send_raw(self.control_cob + self.node, struct.pack("<H", controlword))

    def demand(self, voltage: int, counter: int) -> float:
        return self.send(m.Demand(self.node, voltage, counter))

    # -------------------------------------------------------------- time
    def now(self) -> float:
        return self.clock.now()

    async def sleep_until(self, t_s: float) -> None:
        """Wait until ``t_s``, producing the master heartbeat on time and draining the bus."""
        while True:
            now = self.clock.now()
            if self.heartbeat and self._next_hb <= now + 1e-12:
                self.last_heartbeat_s = self.send(m.Heartbeat(MASTER_NODE_ID, int(NmtState.OPERATIONAL)))
                self._next_hb = now + self.heartbeat_s
            wake = min(t_s, self._next_hb) if self.heartbeat else t_s
            if wake > now:
                await self.clock.sleep_until(wake)
            self.drain()
            if self.clock.now() >= t_s - 1e-12:
                return

    async def sleep(self, dt_s: float) -> None:
        """Wait ``dt_s``; frames received meanwhile are stamped when it ends (or at a heartbeat)."""
        await self.sleep_until(self.clock.now() + dt_s)

    async def listen(self, dt_s: float) -> None:
        """Wait ``dt_s`` in steps of ``resolution_s``, so every frame received is stamped to
        within one step."""
        end = self.clock.now() + dt_s
        while self.clock.now() < end - 1e-12:
            await self.sleep_until(min(end, self.clock.now() + self.resolution_s))

    def restart_heartbeat(self) -> None:
        """Produce the master heartbeat again, the next one at once."""
        self.heartbeat = True
        self._next_hb = self.clock.now()

    # -------------------------------------------------------------- receiving
    def drain(self) -> None:
        t = self.clock.now()
        sdo_tx = self.id_of(FunctionCode.SDO_TX)
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                continue
            rx = Rx(msg.timestamp if self.message_stamps else t, msg.arbitration_id, bytes(msg.data))
            self.rx.append(rx)
            if rx.can_id == sdo_tx:
                self.sdo.on_response(rx.data)

    def mark(self) -> int:
        """A position in the record: :meth:`since` returns what came after it."""
        self.drain()
        return len(self.rx)

    def since(self, mark: int, code: FunctionCode | None = None) -> list[Rx]:
        """Frames received after ``mark``; only the node's ``code`` frames if given."""
        frames = self.rx[mark:]
        if code is None:
            return frames
        can_id = self.id_of(code)
        return [f for f in frames if f.can_id == can_id]

    async def wait_for(self, mark: int, accept: Callable[[Rx], bool], timeout_s: float,
                       step_s: float | None = None) -> Rx | None:
        """The first frame after ``mark`` that ``accept`` takes, waiting up to ``timeout_s``."""
        deadline = self.clock.now() + timeout_s
        step = step_s if step_s is not None else self.resolution_s
        seen = mark
        while True:
            for rx in self.rx[seen:]:
                if accept(rx):
                    return rx
            seen = len(self.rx)
            now = self.clock.now()
            if now >= deadline - 1e-12:
                return None
            await self.sleep_until(min(deadline, now + step))

    async def wait_code(self, mark: int, code: FunctionCode, timeout_s: float,
                        accept: Callable[[bytes], bool] = lambda _d: True,
                        step_s: float | None = None) -> Rx | None:
        """The first ``code`` frame of the node after ``mark`` whose data ``accept`` takes."""
        can_id = self.id_of(code)
        return await self.wait_for(mark, lambda r: r.can_id == can_id and accept(r.data), timeout_s,
                                   step_s)

    # -------------------------------------------------------------- SDO
    async def sdo_raw(self, request: bytes, timeout_s: float = SDO_TIMEOUT_S) -> bytes | None:
        """Send 8 literal request bytes; the node's response, or None if none came in time."""
        mark = self.mark()
        self.send_raw(self.id_of(FunctionCode.SDO_RX), request)
        rx = await self.wait_code(mark, FunctionCode.SDO_TX, timeout_s)
        return rx.data if rx is not None else None

    async def read(self, index: int, subindex: int = 0) -> Value:
        """Read an object (expedited or segmented), decoded with the dictionary's type."""
        return await self.sdo.read(index, subindex, SDO_TIMEOUT_S)

    async def write(self, index: int, subindex: int, value: Value) -> None:
        await self.sdo.write(index, subindex, value, SDO_TIMEOUT_S)

    async def write_code(self, index: int, subindex: int, value: Value) -> int:
        """Write; 0 if the node accepted, else its abort code."""
        try:
            await self.write(index, subindex, value)
        except SdoAbortedError as exc:
            return exc.code
        return 0

    async def read_int(self, index: int, subindex: int = 0) -> int:
        return int(await self.read(index, subindex))


def abort_code(response: bytes | None) -> int | None:
    """The abort code of an SDO response (None if it is not an abort)."""
    if response is None or len(response) != 8 or sdo.specifier(response[0]) != sdo.SCS_ABORT:
        return None
    return int(struct.unpack_from("<I", response, 4)[0])


def entry_size(index: int, subindex: int) -> int:
    return DICTIONARY.entry(index, subindex).size_bytes
