"""The asyncio master controller: CANopen on the wire (CiA 301 and CiA 402), through ``protocol``.

It discovers the axes (boot-up after NMT RESET_COMM, device type and protocol version over SDO),
produces its heartbeat, configures the cycle period, drives each axis's CiA 402 state machine,
runs the SYNC -> FEEDBACK -> DEMAND cycle, and always leaves the axes safe (quick stop to
standstill, then drive function off and NMT PRE-OPERATIONAL) on exit, error or Ctrl-C.

All waiting goes through :meth:`Master.sleep_until`, which also sends the heartbeat when it is due
and drains the bus; so one coroutine does everything, deterministically, whatever the clock. That
is why NMT, SYNC, heartbeat, PDO and SDO are written here by hand: python-canopen's services wait
on the wall clock in threads, which would break lockstep virtual time. Where no waiting is
involved python-canopen is used: the object dictionary comes from the EDS through
``canopen.objectdictionary.import_od``, whose entries encode and decode every SDO value, so the
master can face another drive by being given that drive's EDS.
"""

from __future__ import annotations

import asyncio
import functools
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from typing import Any, TypeVar

import can
import canopen

from master import startup
from master.clock import Clock
from master.drives import Bus, Drive
from master.keepalive import CycleKeeper
from master.rtstats import RtStats, WorkMeter
from master.safe_stop import safe_stop
from master.sdo_client import SdoClient
from master.startup import PdoLink, StartupError
from protocol import messages as m
from protocol.cia402 import (
    CW_ENABLE_OPERATION,
    CW_NEW_SETPOINT,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    DriveState,
    Mode,
    Status,
    state_of,
)
from protocol.dictionary import DEVICE_TYPE, PROTOCOL_VERSION, AxisFlag, Ix
from protocol.errors import AxisFaultError, BusError, DecodeError, ProtocolError, SdoTimeoutError
from protocol.sdo import SdoAbortedError
from protocol.states import NmtCommand, NmtState
from protocol.timing import (
    AXIS_TIMEOUT_S,
    DEFAULT_HEARTBEAT_MS,
    DISCOVERY_TIMEOUT_S,
    FEEDBACK_WINDOW_US,
    SDO_TIMEOUT_S,
)

MASTER_NODE_ID = 0x7F
_T = TypeVar("_T")
#: SYNC counters run 1..SYNC_OVERFLOW (0x1019).
SYNC_OVERFLOW = 240
_HELD_BITS = AxisFlag.DEMAND_HELD | AxisFlag.DEMAND_HELD_BEFORE
#: The drive state a statusword shows (``protocol.cia402.state_of``, kept per statusword: the
#: master reads two every period and they take few values).
drive_state_of: Callable[[int], DriveState | None] = functools.cache(state_of)
_FAULTY = frozenset({DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE})


def default_eds() -> str:
    return str(resources.files("protocol").joinpath("icddr_axis.eds"))


@dataclass
class RemoteAxis:
    """The master's view of one axis (like canopen's RemoteNode)."""

    node_id: int
    sdo: SdoClient
    nmt_state: int = -1  #: last heartbeat byte
    booted: bool = False  #: a boot-up message was seen since the last reset command
    last_feedback: m.Feedback | None = None
    last_status: m.Status | None = None
    emcys: list[m.Emcy] = field(default_factory=list)
    last_heartbeat_s: float = -1.0  #: clock time of the last heartbeat [s]
    missed_feedback: int = 0  #: consecutive SYNCs without FEEDBACK
    prev_position: int | None = None  #: position of the FEEDBACK before the last [counts]
    sync_position: int | None = None  #: position of the last fresh FEEDBACK [counts]
    frozen_syncs: int = 0  #: consecutive fresh FEEDBACKs with that same position under a large demand
    drive: Drive | None = None  #: its description (None: the IC DDR axis of SPEC.md)
    od: Any = None  #: its object dictionary (from its EDS)
    #: the PDOs read back from a drive that is not an IC DDR axis (None: the DBC's frames)
    link: PdoLink | None = None
    #: the demand last sent to a drive without 0x2012 (demand applied) [controller counts]
    demand: int = 0
    sdo_timeout_s: float = SDO_TIMEOUT_S  #: one SDO exchange [s]

    @property
    def position(self) -> int | None:
        """Unwrapped position of the last FEEDBACK [counts]."""
        return self.last_feedback.position if self.last_feedback is not None else None

    @property
    def drive_state(self) -> DriveState | None:
        fb = self.last_feedback
        return drive_state_of(fb.statusword) if fb is not None else None

    def flag(self, bit: int) -> bool:
        return bool(self.last_feedback is not None and self.last_feedback.flags & bit)


class Master:
    """One master on one bus."""

    def __init__(self, bus: can.BusABC, clock: Clock, node_ids: Sequence[int] = (1, 2),
                 period_s: float = 0.01, heartbeat_ms: int = DEFAULT_HEARTBEAT_MS,
                 eds_path: str | None = None, feedback_window_s: float = FEEDBACK_WINDOW_US * 1e-6,
                 on_frame: Callable[[m.Frame], None] | None = None,
                 drives: Bus | None = None) -> None:
        self.bus = bus
        self.clock = clock
        self.od = canopen.objectdictionary.import_od(eds_path or default_eds())
        #: the bus description (None: IC DDR axes as SPEC.md describes them, ``node_ids``)
        self.drives = drives
        if drives is not None:
            node_ids = drives.node_ids
        self.axes = {nid: RemoteAxis(nid, SdoClient(nid, self.send_raw, self.sleep, clock.now),
                                     od=self.od)
                     for nid in node_ids}
        ods: dict[str, Any] = {}
        for d in drives.drives if drives is not None else ():
            ax = self.axes[d.node_id]
            ax.drive, ax.sdo_timeout_s = d, d.timing.sdo_timeout_s
            if d.eds not in ods:
                ods[d.eds] = canopen.objectdictionary.import_od(d.eds)
            ax.od = ods[d.eds]
        #: per CAN id from a drive with read-back PDOs: its TPDO (None: a PDO id the master ignores)
        self._pdo_rx: dict[int, tuple[RemoteAxis, Any]] = {}
        self.period_s = period_s
        self.feedback_window_s = feedback_window_s
        self.heartbeat_s = heartbeat_ms / 1000.0
        self._next_hb = 0.0
        self._sync_counter = 0  #: the last SYNC counter sent (1..240)
        self._answered = 0  #: the last SYNC counter some axis answered (0: none yet)
        self._feedback: dict[int, dict[int, m.Feedback]] = {}
        self.rx_malformed = 0  #: frames the master could not decode
        self._on_frame = on_frame
        self.sync_time_s = 0.0  #: time of the last SYNC [s]
        #: a FEEDBACK late for one SYNC is replaced by the last one, once; the second miss in a row
        #: ends the run
        self.max_missed_feedback = 1
        self.stale_feedback = 0  #: how often a FEEDBACK was reused
        #: SDO transfers that time out are tried again this many times (lost frames); aborts are final
        self.sdo_retries = 1
        self.sdo_retried = 0  #: transfers tried again after a timeout
        #: offset of the SYNC grid from multiples of the period [s]
        self.sync_phase_s = 0.0
        self.axis_timeout_s = AXIS_TIMEOUT_S  #: an axis silent (no heartbeat) this long is lost [s]
        #: the axes are enabled (``enable`` done): a boot-up from one now means it was reset
        self.operating = False
        #: a position that does not change for this many SYNCs while the demand applied (STATUS) is
        #: at least ``frozen_demand`` [counts] ends the run: a stuck resolver or a blocked joint
        self.frozen_syncs_max = 10
        self.frozen_demand = 3000
        #: a cycle starting this little after a SYNC grid instant still sends that SYNC (late);
        #: 0 in lockstep, where the clock lands on the grid exactly [s]
        self.sync_tolerance_s = 0.0
        self._sync_grid_s = 0.0  #: grid instant of the last SYNC [s]
        #: real-time measurements (:meth:`measure_realtime`); None in lockstep
        self.rt: RtStats | None = None
        self._rx: can.AsyncBufferedReader | None = None
        self._notifier: can.Notifier | None = None
        self._sync_epoch = 0.0  #: time.time() when the last SYNC was sent [s]
        self._ts: float | None = None  #: timestamp of the frame being dispatched [s, time.time()]
        self._last_sync_wall: tuple[int, float, float] | None = None  #: (counter, grid, wall) [s]
        #: (id, data) of the frames the master sends over and over, encoded once: its heartbeat,
        #: and the SYNC of each counter (filled as they are first sent)
        self._heartbeat_raw = m.encode(m.Heartbeat(MASTER_NODE_ID, int(NmtState.OPERATIONAL)))
        self._sync_raw: dict[int, tuple[int, bytes]] = {}
        #: per CAN id, the last payload received and its frame (:meth:`_decoded`)
        self._last_rx: dict[int, tuple[bytes, m.Frame]] = {}
        #: what :meth:`_dispatch` does with each kind of frame from an axis
        #: SYNC and DEMAND kept flowing while an SDO transfer waits (``master.keepalive``)
        self.keeper = CycleKeeper(self)
        self._handlers: dict[type, Callable[[RemoteAxis, Any], None]] = {
            m.SdoFrame: self._on_sdo, m.Heartbeat: self._on_heartbeat, m.Feedback: self._on_feedback,
            m.Status: self._on_status, m.Emcy: self._on_emcy}

    # ------------------------------------------------------------------ real time
    def measure_realtime(self) -> None:
        """Keep :attr:`rt`: SYNC lateness and period jitter on the clock's wall time, SYNC-to-
        FEEDBACK latency from the frames' timestamps, missed deadlines. A SYNC woken up to one
        feedback window late is then sent at once (late) rather than a period later."""
        self.rt = RtStats()
        self.sync_tolerance_s = self.feedback_window_s

    def start_async_rx(self) -> None:
        """Receive through python-can's asyncio support: a :class:`can.Notifier` on the running
        loop, which watches the bus's file descriptor (``loop.add_reader``, no thread), feeding an
        :class:`can.AsyncBufferedReader`; frames are dispatched as they arrive while the master
        waits. For the wall clock; lockstep keeps the deterministic drain. A bus without a file
        descriptor (python-can's in-process ``virtual``) keeps the drain too: a Notifier would
        read it from a thread, which the drain could not order against."""
        try:
            fd = self.bus.fileno()
        except (NotImplementedError, AttributeError, OSError):
            fd = -1
        if not isinstance(fd, int) or fd < 0:
            return
        self._rx = can.AsyncBufferedReader()
        self._notifier = can.Notifier(self.bus, [self._rx], timeout=0.1, loop=asyncio.get_running_loop())

    def stop_async_rx(self) -> None:
        if self._notifier is not None:
            self._notifier.stop()
            self._notifier = None

    @property
    def _scale(self) -> float:
        return float(getattr(self.clock, "time_scale", 1.0))

    # ------------------------------------------------------------------ plumbing
    def send_raw(self, can_id: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except can.CanError as exc:
            raise BusError(f"send of id 0x{can_id:03X} failed: {exc}") from exc

    def send(self, frame: m.Frame) -> None:
        if self._pdo_rx and isinstance(frame, (m.Demand, m.Control)):
            ax = self.axes.get(frame.node)
            if ax is not None and ax.link is not None:
                if isinstance(frame, m.Demand):
                    self._send_demand(ax, frame.voltage)
                else:
                    self.control(frame.node, frame.controlword)
                return
        self.send_raw(*m.encode(frame))

    def _send_rpdo(self, ax: RemoteAxis) -> None:
        """The drive's RPDO as read back, with the values the master holds."""
        assert ax.link is not None
        self.send_raw(*ax.link.frame())

    def _send_demand(self, ax: RemoteAxis, voltage: int) -> None:
        """A controller demand [counts] to a drive in cyclic synchronous torque: 0x6071 in the
        drive's unit (``demand_scale`` controller counts per unit), clipped to I16."""
        assert ax.link is not None and ax.drive is not None
        unit = int(round(voltage / ax.drive.demand_scale))
        unit = max(-32768, min(32767, unit))
        ax.demand = int(round(unit * ax.drive.demand_scale))
        ax.link.set(startup.TARGET_TORQUE, unit)
        self._send_rpdo(ax)

    def _send_sync(self, counter: int) -> None:
        """SYNC with ``counter`` (1..240), encoded once per counter."""
        raw = self._sync_raw.get(counter)
        if raw is None:
            raw = self._sync_raw[counter] = m.encode(m.Sync(counter))
        self.send_raw(*raw)

    def drain(self) -> None:
        """Read everything waiting on the bus and dispatch it: what the asyncio reader has
        already taken (if it runs), then what is still in the socket (the reader takes one frame
        per loop iteration; both run in this thread, so the order is kept)."""
        rx = self._rx
        while rx is not None and not rx.buffer.empty():
            self.on_message(rx.buffer.get_nowait())
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            self.on_message(msg)

    async def _receive_until(self, t_s: float) -> None:
        """Dispatch frames as they arrive until the clock reaches ``t_s`` (asyncio receive)."""
        assert self._rx is not None
        while True:
            self.drain()
            left = (t_s - self.clock.now()) / self._scale
            if left <= 0:
                return
            if left < 0.002:  # the last stretch on the clock itself (its sleep is precise)
                await self.clock.sleep_until(t_s)
                continue
            try:
                msg = await asyncio.wait_for(self._rx.get_message(), left - 0.001)
            except TimeoutError:
                continue
            self.on_message(msg)

    def on_message(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        if self._pdo_rx and msg.arbitration_id in self._pdo_rx:
            self._on_pdo(*self._pdo_rx[msg.arbitration_id], bytes(msg.data))
            return
        frame = self._decoded(msg.arbitration_id, bytes(msg.data))
        if frame is None:
            return
        self._ts = msg.timestamp or None
        self._dispatch(frame)

    def _decoded(self, can_id: int, data: bytes) -> m.Frame | None:
        """The frame ``protocol.messages.decode`` makes of ``(can_id, data)``; None if malformed
        (counted in :attr:`rx_malformed`). A payload equal to the last one on its id (a heartbeat,
        a STATUS at rest) is that same frame: decoding is a function of id and bytes."""
        last = self._last_rx.get(can_id)
        if last is not None and last[0] == data:
            return last[1]
        try:
            frame = m.decode(can_id, data)
        except DecodeError:
            self.rx_malformed += 1
            return None
        self._last_rx[can_id] = (data, frame)
        return frame

    def _dispatch(self, frame: m.Frame) -> None:
        if self._on_frame is not None:
            self._on_frame(frame)
        handler = self._handlers.get(type(frame))
        if handler is None:
            return
        axis = self.axes.get(frame.node)  # type: ignore[union-attr]
        if axis is not None:
            handler(axis, frame)

    def _on_pdo(self, ax: RemoteAxis, pdo: Any, data: bytes) -> None:
        """A TPDO of a drive with read-back PDOs, unpacked from its mapping. Without the SYNC
        echo it belongs to the SYNC it follows (CiA 301): the FEEDBACK of SYNC ``_sync_counter``."""
        if pdo is None:
            return  # a PDO id of that node the master does not use (an RPDO, an unused TPDO)
        values = pdo.unpack(data)
        if values is None:
            self.rx_malformed += 1
            return
        link = ax.link
        assert link is not None and ax.drive is not None
        sw = values.get((startup.STATUSWORD, 0))
        if sw is not None:
            link.statusword = sw
        pos = values.get((startup.POSITION_ACTUAL, 0))
        if pos is None or pdo is not link.feedback:
            return
        scaled = pos if ax.drive.counts_per_rev == 65536 else int(round(
            pos * 65536 / ax.drive.counts_per_rev))
        frame = m.Feedback(ax.node_id, link.statusword, scaled, self._sync_counter, 0)
        if self._on_frame is not None:
            self._on_frame(frame)
        self._on_feedback(ax, frame)

    def _on_sdo(self, axis: RemoteAxis, frame: m.SdoFrame) -> None:
        if not frame.to_node:
            axis.sdo.on_response(frame.data)

    def _on_heartbeat(self, axis: RemoteAxis, frame: m.Heartbeat) -> None:
        axis.nmt_state = frame.state
        axis.last_heartbeat_s = self.clock.now()
        if frame.state == NmtState.INITIALISING:
            axis.booted = True

    def _on_feedback(self, axis: RemoteAxis, frame: m.Feedback) -> None:
        if frame.counter == self._sync_counter or axis.last_feedback is None:
            axis.last_feedback = frame  # an older one (late, reordered) is no news: counter echo
        if self.rt is not None and frame.counter == self._sync_counter and self._ts is not None:
            self.rt.latency_s.append((self._ts - self._sync_epoch) * self._scale)
        self._feedback.setdefault(frame.counter, {})[frame.node] = frame

    def _on_status(self, axis: RemoteAxis, frame: m.Status) -> None:
        axis.last_status = frame

    def _on_emcy(self, axis: RemoteAxis, frame: m.Emcy) -> None:
        axis.emcys.append(frame)

    async def sleep_until(self, t_s: float) -> None:
        """Wait until ``t_s``, producing the heartbeat on time and draining the bus."""
        clock = self.clock
        while True:
            now = clock.now()
            if self._next_hb <= now + 1e-12:
                self.send_raw(*self._heartbeat_raw)
                self._next_hb = now + self.heartbeat_s
            wake = t_s if t_s <= self._next_hb else self._next_hb
            keep = self.keeper.due()
            if keep is not None and keep < wake:
                wake = max(keep, now)
            if self._rx is not None:
                await self._receive_until(wake)
            elif wake > now:
                await clock.sleep_until(wake)
            self.drain()
            if keep is not None:
                self.keeper.act(clock.now())
            if clock.now() >= t_s - 1e-12:
                return

    async def sleep(self, dt_s: float) -> None:
        await self.sleep_until(self.clock.now() + dt_s)

    # ------------------------------------------------------------------ SDO with the EDS's types
    def _var(self, index: int, subindex: int, node: int | None = None) -> Any:
        od = self.axes[node].od if node is not None else self.od
        obj = od[index]
        return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[subindex]

    async def read(self, node: int, index: int, subindex: int = 0) -> Any:
        """Upload one entry, typed by the node's EDS (retried on a timeout: :meth:`_retrying`)."""
        ax = self.axes[node]
        data = await self._retrying(lambda: ax.sdo.upload(index, subindex, ax.sdo_timeout_s))
        return self._var(index, subindex, node).decode_raw(data)

    async def write(self, node: int, index: int, value: Any, subindex: int = 0) -> None:
        """Download one entry, typed by the EDS (retried on a timeout: every entry the master
        writes is a value, so writing it twice is writing it once)."""
        raw = self._var(index, subindex, node).encode_raw(value)
        ax = self.axes[node]
        await self._retrying(lambda: ax.sdo.download(index, subindex, raw, ax.sdo_timeout_s))

    async def _retrying(self, transfer: Callable[[], Awaitable[_T]]) -> _T:
        """Run an SDO transfer; one that times out (a request or response lost on the bus) is
        tried again up to :attr:`sdo_retries` times, a server abort never."""
        attempt = 0
        self.keeper.sdo_since = self.clock.now()
        try:
            while True:
                try:
                    return await transfer()
                except SdoTimeoutError:
                    if attempt >= self.sdo_retries:
                        raise
                    attempt += 1
                    self.sdo_retried += 1
        finally:
            self.keeper.sdo_since = None

    # ------------------------------------------------------------------ NMT and discovery
    def nmt(self, command: NmtCommand, node: int = 0) -> None:
        self.send(m.Nmt(int(command), node))

    async def discover(self, timeout_s: float = DISCOVERY_TIMEOUT_S) -> None:
        """NMT RESET_COMM to all; every axis must boot up, be a CiA 402 drive and speak our
        protocol major (0x1018:03); then the cycle period (0x1006) is written. With a bus
        description, :meth:`_start_up` instead (CiA 302 style: identity, PDOs read back)."""
        if self.drives is not None:
            return await self._start_up(timeout_s if timeout_s != DISCOVERY_TIMEOUT_S
                                        else self.drives.bootup_s)
        for ax in await self._reset_communication(timeout_s):
            raise ProtocolError(f"axis {ax.node_id} did not boot up within {timeout_s} s of "
                                "NMT reset communication")
        for ax in self.axes.values():
            dtype = await self.read(ax.node_id, Ix.DEVICE_TYPE)
            if dtype & 0xFFFF != DEVICE_TYPE & 0xFFFF:
                raise ProtocolError(f"axis {ax.node_id}: device type 0x{dtype:08X} is not a CiA 402 drive")
            rev = await self.read(ax.node_id, Ix.IDENTITY, 3)
            if rev >> 16 != PROTOCOL_VERSION[0]:
                raise ProtocolError(f"axis {ax.node_id} speaks protocol {rev >> 16}.{rev & 0xFFFF}, the "
                                    f"master {PROTOCOL_VERSION[0]}.{PROTOCOL_VERSION[1]}")
            await self.write(ax.node_id, Ix.CYCLE_PERIOD, int(round(self.period_s * 1e6)))

    async def _reset_communication(self, timeout_s: float) -> list[RemoteAxis]:
        """NMT RESET_COMM to all, then wait up to ``timeout_s`` for every axis's boot-up; the
        axes that did not boot up (discovery and the description's start-up both begin so)."""
        self.operating = False
        self.keeper.cyclic.clear()
        for ax in self.axes.values():
            ax.booted = False
        self.nmt(NmtCommand.RESET_COMM)
        deadline = self.clock.now() + timeout_s
        while not all(ax.booted for ax in self.axes.values()) and self.clock.now() < deadline:
            await self.sleep(0.001)
        return [ax for ax in self.axes.values() if not ax.booted]

    async def _start_up(self, timeout_s: float) -> None:
        """Start-up from the bus description (``master.startup``): NMT RESET_COMM, boot-up of every
        drive within its boot-up time, then per drive its identity, the cycle period, its start-up
        SDO writes, its supported modes and its PDOs (read back; set up where writable)."""
        for ax in await self._reset_communication(timeout_s):
            raise StartupError(f"node {ax.node_id}: no boot-up within {timeout_s:g} s of NMT "
                               "reset communication (the description's bootup_s)")
        self._pdo_rx.clear()
        for ax in self.axes.values():
            assert ax.drive is not None
            await self._start_up_drive(ax, ax.drive)

    async def _start_up_drive(self, ax: RemoteAxis, drive: Drive) -> None:
        nid = ax.node_id

        async def read(index: int, sub: int) -> Any:
            return await self.read(nid, index, sub)

        async def write(index: int, sub: int, value: Any) -> None:
            await self.write(nid, index, value, sub)

        await startup.check_identity(nid, drive, read)
        if Ix.CYCLE_PERIOD in ax.od:
            await self.write(nid, Ix.CYCLE_PERIOD, int(round(self.period_s * 1e6)))
        for w in drive.sdo:
            await self.write(nid, w.index, w.value, w.subindex)
        await startup.check_modes(nid, drive, read)
        pdos = await startup.read_all_pdos(nid, ax.od, read)
        if drive.icddr:
            startup.check_icddr(nid, pdos)
            return
        link = await startup.set_up(nid, drive, ax.od, pdos, read, write)
        for key in link.rpdo.objects:  # what the RPDO will carry until the master changes it
            link.values[key] = int(await self.read(nid, *key)) if key[0] != startup.CONTROLWORD else 0
        if drive.max_torque is not None:
            await self.write(nid, startup.MAX_TORQUE, drive.max_torque)
        ax.link = link
        for base in range(0x180, 0x580, 0x80):  # every PDO id of the node: TPDO or ignored
            self._pdo_rx[base + nid] = (ax, link.tpdos.get(base + nid))

    # ------------------------------------------------------------------ CiA 402
    def control(self, node: int, controlword: int) -> None:
        ax = self.axes.get(node)
        if ax is not None and ax.link is not None:
            ax.link.set(startup.CONTROLWORD, controlword)
            self._send_rpdo(ax)
            return
        self.send(m.Control(node, controlword))

    async def drive_state(self, node: int) -> DriveState | None:
        return drive_state_of(await self.read(node, Ix.STATUSWORD))

    async def enable(self) -> None:
        """NMT START, then every drive to OPERATION ENABLED (shutdown, switch on, enable). Each
        transition is read back over SDO after 2 ms and then every ms until the drive's
        transition time (``enable_s`` for the last: a drive may find its commutation then); a
        drive that does not get there is reported with the controlword and the statusword."""
        self.nmt(NmtCommand.START)
        await self.sleep(0.002)
        for cw, want in ((CW_SHUTDOWN, DriveState.READY_TO_SWITCH_ON),
                         (CW_SWITCH_ON, DriveState.SWITCHED_ON),
                         (CW_ENABLE_OPERATION, DriveState.OPERATION_ENABLED)):
            for nid in self.axes:
                self.control(nid, cw)
            t0 = self.clock.now()
            await self.sleep(0.002)
            for nid, ax in self.axes.items():
                limit = 0.002
                if ax.drive is not None:
                    t = ax.drive.timing
                    limit = t.enable_s if want is DriveState.OPERATION_ENABLED else t.transition_s
                while True:
                    sw = int(await self.read(nid, Ix.STATUSWORD))
                    got = drive_state_of(sw)
                    if got is want or self.clock.now() - t0 >= limit - 1e-9:
                        break
                    await self.sleep(0.001)
                if got is not want:
                    raise ProtocolError(f"axis {nid}: controlword 0x{cw:04X} left the drive in "
                                        f"{got.name if got else 'an unknown state'} (statusword "
                                        f"0x{sw:04X}), not {want.name}")
        for ax in self.axes.values():
            ax.booted = False
        self.operating = True

    def demand_delay(self, node: int) -> int:
        """Periods between the SYNC after which a demand is sent and the SYNC from which it acts:
        0 on an IC DDR axis (mode -1 applies a DEMAND within its period), 1 in CiA 402's cyclic
        synchronous modes (the drive takes its target at the next SYNC)."""
        drive = self.axes[node].drive
        return 1 if self.axes[node].link is not None and drive is not None and \
            drive.fdc_mode in (8, 10) else 0

    def mode_for(self, node: int, mode: Mode) -> int | None:
        """The drive's mode for one the chapter-5 code asks for: mode -1 is the description's FDC
        mode, profile position its IJ mode; None where the drive has no such mode."""
        drive = self.axes[node].drive
        if drive is None or drive.icddr:
            return int(mode)
        if mode is Mode.CYCLIC_VOLTAGE:
            return drive.fdc_mode
        if mode is Mode.PROFILE_POSITION:
            return drive.ij_mode
        if mode is Mode.COMMISSIONING:
            return -2 if drive.has("mode-2") else None
        return None  # no mode 0 in CiA 402: the drive keeps its mode, at zero demand

    async def set_mode(self, node: int, mode: Mode) -> None:
        """Write 0x6060: the drive's own mode for the one asked (``mode_for``). Into mode -1 an IC
        DDR axis counts for the keep-alive from the request on (it may be in the mode while its
        response is lost); out of it, once the write is done."""
        ax = self.axes[node]
        if ax.link is not None:
            value = self.mode_for(node, mode)
            if mode is Mode.COMMISSIONING and value is None:
                raise ProtocolError(f"axis {node}: the description gives it no mode -2 "
                                    "(it finds its commutation itself)")
            self._send_demand(ax, 0)
            if value is not None:
                assert ax.drive is not None
                # the position in force as the drive's target [its counts]: no jump at the switch
                here = int(round((ax.position or 0) * ax.drive.counts_per_rev / 65536))
                if ax.link.set(startup.TARGET_POSITION, here):
                    self._send_rpdo(ax)
                await self.write(node, Ix.MODES, value)
            return
        if mode is Mode.CYCLIC_VOLTAGE:
            self.keeper.cyclic.add(node)
        try:
            await self.write(node, Ix.MODES, int(mode))
        except SdoAbortedError:
            if mode is Mode.CYCLIC_VOLTAGE:
                self.keeper.cyclic.discard(node)
            raise
        if mode is not Mode.CYCLIC_VOLTAGE:
            self.keeper.cyclic.discard(node)

    def keepalive_sync(self) -> int:
        """A SYNC now, outside :meth:`sync` (``master.keepalive``); returns its counter."""
        counter = self.next_counter
        self._sync_counter = counter
        self.sync_time_s = self.clock.now()
        self._send_sync(counter)
        return counter

    async def move(self, node: int, target: int, duration_ms: int, start_counter: int = 0) -> None:
        """A move to ``target`` [counts] in ``duration_ms``: the MOVE frame to an IC DDR axis;
        profile position to another drive (0x6081, 0x6083, 0x6084 over SDO for a cycloid's peak
        velocity 2 D / T and acceleration 2 pi D / T^2 (Eq 5-3), then 0x607A with controlword bit
        4 (new set-point) and bit 5 (change at once) until statusword bit 12 acknowledges it)."""
        ax = self.axes[node]
        if ax.link is None:
            self.send(m.Move(node, target, duration_ms, start_counter))
            return
        drive = ax.drive
        assert drive is not None
        scale = drive.counts_per_rev / 65536
        here = int(await self.read(node, startup.POSITION_ACTUAL))  # [drive counts]
        dist = abs(target * scale - here)
        t_s = duration_ms / 1000
        vel = max(1, int(round(2 * dist / t_s)))
        acc = max(1, int(round(2 * math.pi * dist / t_s ** 2)))
        await self.write(node, startup.PROFILE_VELOCITY, vel)
        await self.write(node, startup.PROFILE_ACC, acc)
        await self.write(node, startup.PROFILE_DEC, acc)
        ax.link.set(startup.TARGET_POSITION, int(round(target * scale)))
        await self._handshake(ax, CW_ENABLE_OPERATION | CW_NEW_SETPOINT | 0x20,
                              Status.MODE_BIT12, "set-point acknowledge")

    def streams_position(self, node: int) -> bool:
        """True where the IJ runs in cyclic synchronous position (the description's ``ij_mode =
        8``): the master sends the position set-point once per SYNC (:meth:`set_point`) instead
        of a move (:meth:`move`)."""
        ax = self.axes[node]
        return ax.link is not None and self.mode_for(node, Mode.PROFILE_POSITION) == \
            Mode.CYCLIC_SYNC_POSITION

    def set_point(self, node: int, target: int) -> None:
        """A cyclic synchronous position set-point ``target`` [counts, 65536 per revolution]:
        0x607A in the drive's counts, sent in the RPDO the master set up and read back."""
        ax = self.axes[node]
        assert ax.link is not None and ax.drive is not None
        scale = ax.drive.counts_per_rev / 65536
        if not ax.link.set(startup.TARGET_POSITION, int(round(target * scale))):
            raise ProtocolError(f"axis {node}: its RPDO does not map 0x607A (target position)")
        self._send_rpdo(ax)

    async def _handshake(self, ax: RemoteAxis, cw: int, bit: int, what: str) -> None:
        """Controlword ``cw`` until the statusword (over SDO) shows ``bit``, then bit 4 back to 0."""
        assert ax.drive is not None
        self.control(ax.node_id, cw)
        t_end = self.clock.now() + max(ax.drive.timing.transition_s, 0.01)
        while not int(await self.read(ax.node_id, Ix.STATUSWORD)) & bit:
            if self.clock.now() > t_end:
                raise ProtocolError(f"axis {ax.node_id}: controlword 0x{cw:04X} got no {what} "
                                    "(statusword bit 12)")
            await self.sleep(0.001)
        self.control(ax.node_id, cw & ~CW_NEW_SETPOINT)

    async def home(self, node: int) -> None:
        """Homing (CiA 402 mode 6) with the description's method and speeds: controlword bit 4,
        then statusword bits 12 (attained) and 10 (target reached), or 13 (error)."""
        ax = self.axes[node]
        drive = ax.drive
        assert drive is not None and drive.homing is not None and ax.link is not None
        h = drive.homing
        self._send_demand(ax, 0)
        await self.write(node, Ix.MODES, 6)
        await self.write(node, startup.HOMING_METHOD, h.method)
        await self.write(node, startup.HOMING_SPEEDS, h.speed_switch, 1)
        await self.write(node, startup.HOMING_SPEEDS, h.speed_zero, 2)
        await self.write(node, startup.HOMING_ACC, h.acceleration)
        if startup.HOME_OFFSET in ax.od:
            await self.write(node, startup.HOME_OFFSET, h.offset)
        self.control(node, CW_ENABLE_OPERATION | CW_NEW_SETPOINT)
        t_end = self.clock.now() + h.timeout_s
        while True:
            sw = int(await self.read(node, Ix.STATUSWORD))
            if sw & Status.MODE_BIT13:
                raise ProtocolError(f"axis {node}: homing error (statusword 0x{sw:04X}, bit 13)")
            if sw & Status.MODE_BIT12 and sw & Status.TARGET_REACHED:
                break
            if self.clock.now() > t_end:
                raise ProtocolError(f"axis {node}: homing method {h.method} not attained within "
                                    f"{h.timeout_s:g} s (statusword 0x{sw:04X})")
            await self.sleep(0.01)
        self.control(node, CW_ENABLE_OPERATION)

    async def safe_stop(self) -> None:
        """Leave the axes safe: quick stop, a bounded wait for standstill, then disable voltage
        and NMT PRE-OPERATIONAL (``master.safe_stop``)."""
        await safe_stop(self)

    # ------------------------------------------------------------------ the cycle
    @property
    def next_counter(self) -> int:
        """The counter the next SYNC will carry."""
        return self._sync_counter % SYNC_OVERFLOW + 1

    async def sync(self) -> tuple[int, dict[int, m.Feedback]]:
        """Send SYNC on the period grid, wait the feedback window, return (counter, feedback per axis).

        Like a CANopen SYNC producer's timer, SYNCs fall on multiples of the period of the master's
        clock: a cycle that starts between two grid instants waits for the next one.

        The counter returned is the one this period's DEMANDs must carry: this SYNC's, unless no
        axis answered it (the SYNC itself was lost: the axes still wait on the last one they
        answered, and would refuse a DEMAND for this one)."""
        now = self.clock.now()
        t_grid = self._sync_grid_s = self._grid_instant(now)
        if t_grid > now + 1e-12:
            await self.sleep_until(t_grid)
        counter = self.next_counter
        self._sync_counter = counter
        self.sync_time_s = self.clock.now()
        if self.rt is not None:
            self._measure_sync(counter, t_grid)
        self._send_sync(counter)
        await self.sleep_until(self.sync_time_s + self.feedback_window_s)
        fb = self._feedback.pop(counter, {})
        if self.rt is not None and len(fb) < len(self.axes):
            self._missed(self.sync_time_s + self.feedback_window_s)
        self._feedback.clear()
        for nid, f in fb.items():
            st = drive_state_of(f.statusword)
            if st is not DriveState.OPERATION_ENABLED and self.operating:
                if st in _FAULTY:
                    raise AxisFaultError(nid, self._last_fault(nid))
                raise ProtocolError(f"axis {nid}: statusword 0x{f.statusword:04X} left OPERATION "
                                    f"ENABLED ({st.name if st else 'no state'}) at SYNC {counter}")
            if st in _FAULTY:
                raise AxisFaultError(nid, self._last_fault(nid))
        answer = counter if fb or not self._answered else self._answered
        if fb:
            self._answered = counter
        self._account(counter, fb)
        return answer, fb

    def _grid_instant(self, now: float) -> float:
        """The SYNC grid instant a cycle starting at ``now`` [s] sends its SYNC at [s]: the next
        multiple of the period (plus :attr:`sync_phase_s`), or the last one if it is at most
        :attr:`sync_tolerance_s` ago."""
        phase, period = self.sync_phase_s, self.period_s
        t_grid = math.ceil((now - phase) / period - 1e-9) * period + phase
        if now - (t_grid - period) <= self.sync_tolerance_s:
            t_grid -= period  # woke a little late for that instant: SYNC now, late
        return t_grid

    def _account(self, counter: int, fb: dict[int, m.Feedback]) -> None:
        """Per axis, after the feedback window of SYNC ``counter``: a boot-up while enabled, a
        frozen position, or a second FEEDBACK missed in a row (or a silent axis) ends the run; a
        first one missed is stood in for in ``fb`` (:meth:`_predicted`)."""
        now = self.clock.now()
        for nid, ax in self.axes.items():
            if self.operating and ax.booted:
                raise ProtocolError(f"axis {nid} sent a boot-up while enabled: it was reset")
            if nid in fb:
                ax.missed_feedback = 0
                ax.prev_position = ax.sync_position
                self._check_frozen(ax, fb[nid].position)
                continue
            ax.missed_feedback += 1
            if ax.missed_feedback > self.max_missed_feedback or ax.last_feedback is None:
                raise ProtocolError(f"no FEEDBACK for SYNC {counter} from axis {nid} "
                                    f"({ax.missed_feedback} in a row)")
            fb[nid] = ax.last_feedback = self._predicted(ax)  # a late frame: stand in for it, once
            self.stale_feedback += 1
            if ax.last_heartbeat_s >= 0 and now - ax.last_heartbeat_s > self.axis_timeout_s:
                raise ProtocolError(f"axis {nid}: no heartbeat for {now - ax.last_heartbeat_s:.2f} s")

    def _predicted(self, ax: RemoteAxis) -> m.Feedback:
        """The stand-in for a missing FEEDBACK: the last one, its position extrapolated by the
        last period's motion (a lost frame during a fast move must not read as a standstill), and
        without the DEMAND_HELD bits: what they told was of the periods before the last one."""
        last = ax.last_feedback
        assert last is not None
        p1, p0 = ax.sync_position, ax.prev_position
        step = p1 - p0 if p1 is not None and p0 is not None else 0
        return replace(last, position=last.position + step, flags=last.flags & ~_HELD_BITS)

    def _check_frozen(self, ax: RemoteAxis, position: int) -> None:
        if ax.link is not None:
            demand = ax.demand  # no 0x2012: the demand the master sent
        else:
            demand = ax.last_status.demand if ax.last_status is not None else 0
        if position == ax.sync_position and abs(demand) >= self.frozen_demand:
            ax.frozen_syncs += 1
        else:
            ax.frozen_syncs = 0
        ax.sync_position = position
        if ax.frozen_syncs >= self.frozen_syncs_max:
            raise ProtocolError(f"axis {ax.node_id}: position frozen at {position} counts for "
                                f"{ax.frozen_syncs} SYNCs under a demand of {demand} counts "
                                "(resolver stuck or joint blocked)")

    def _measure_sync(self, counter: int, t_grid: float) -> None:
        """SYNC lateness against its grid instant and the period since the previous SYNC, on the
        clock's wall time (protocol seconds)."""
        assert self.rt is not None
        self._sync_epoch = time.time()
        wall_s = getattr(self.clock, "wall_s", self.clock.now)
        wall = float(wall_s())
        late = wall - t_grid
        self.rt.lag(max(0.0, late))
        if late > self.feedback_window_s:
            self._missed(t_grid)
        last = self._last_sync_wall
        if (last is not None and counter == last[0] % SYNC_OVERFLOW + 1
                and abs(t_grid - last[1] - self.period_s) < 1e-9):
            self.rt.jitter_s.append(wall - last[2] - self.period_s)
        self._last_sync_wall = (counter, t_grid, wall)

    def _missed(self, deadline_s: float) -> None:
        """A deadline at ``deadline_s`` missed: the master's own work if its CPU time alone
        overran the feedback window (the clock's ``meter``, ``rtstats.WorkMeter``), else the
        host's (woken late, preempted, or the axes' answers late)."""
        assert self.rt is not None
        meter = getattr(self.clock, "meter", None)
        self.rt.miss(isinstance(meter, WorkMeter)
                     and meter.overrun_s(deadline_s) > self.feedback_window_s)

    def _last_fault(self, nid: int) -> int | None:
        """The fault of the axis's last fault EMCY; None if none came (lost on the bus)."""
        emcys = [e for e in self.axes[nid].emcys if e.fault]
        return emcys[-1].fault if emcys else None

    def calibrated(self, nid: int) -> bool:
        return self.axes[nid].flag(AxisFlag.CALIBRATED)

    async def end_of_period(self) -> None:
        """Wait until the next instant of the SYNC grid (one period after the last SYNC's)."""
        await self.sleep_until(self._sync_grid_s + self.period_s)
