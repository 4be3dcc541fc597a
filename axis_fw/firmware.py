"""The TMS320C25 axis controller, emulated slice by slice (thesis 5.1.2, Tables 5.1 and 5.2).

Pure and clock-driven: :meth:`AxisFirmware.tick` is one MSRC interrupt (41.67 us); frames come in
through :meth:`AxisFirmware.on_frame` and go out through :attr:`AxisFirmware.tx`. Nothing here
knows about wall time, asyncio or python-can.

Each tick runs Sequencer and Safety, then the group of tasks that ``schedule.SLICE_TABLE`` assigns
to the slice (the thesis's tasks, in ``axis_fw.tasks``). The CANopen services the tasks use are
modules of their own, as python-canopen's LocalNode splits them: the NMT slave (``nmt_slave``), the
SDO server (``sdo_server``), the PDOs (``pdo``), heartbeat (``heartbeat``), EMCY (``emcy``) and the
CiA 402 drive (``drive``, with the reactions in ``reactions``), all over one object store
(``objects``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from axis_fw import batch, bus_off, pdo, reactions, stopping, tasks
from axis_fw.board import Board
from axis_fw.calibration import Calibrator
from axis_fw.drive import Drive
from axis_fw.emcy import EmcyProducer
from axis_fw.heartbeat import HeartbeatService
from axis_fw.local_control import IjCoefficients
from axis_fw.mailbox import Mailboxes
from axis_fw.motion import CyclicDemand, LocalMotion
from axis_fw.nmt_slave import NmtSlave
from axis_fw.objects import ObjectStore
from axis_fw.parameters import install_hooks, write_factory_values
from axis_fw.schedule import SLICE_TABLE
from axis_fw.sdo_server import SdoServer
from axis_fw.submodulation import D_ZERO, SMPV_TABLE
from protocol import messages as m
from protocol.cia402 import DriveState
from protocol.dictionary import Ix
from protocol.errors import EncodeError
from protocol.faults import FaultCode
from protocol.states import NmtState

#: ReadResolver readings per cycle (resolver read buffer size).
RRB_SIZE: int = 4

_ZERO_SET = SMPV_TABLE[D_ZERO]  #: 0 V on every SMPV (Table 5.2: 1024 >> 3, no residual)


class AxisFirmware:
    """One axis controller (the icddr profile). ``tick()`` advances one MSRC interrupt."""

    #: the module whose functions the slice table names (``axis_fw.generic`` has its own)
    TASKS: Any = tasks
    PROFILE = "icddr"

    def __init__(self, node_id: int, board: Board | None = None) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"node_id must be 1..127, got {node_id}")
        self.node_id = node_id
        self.board = board if board is not None else Board()
        self.now: int = 0  #: ticks since power-up
        self.tx: list[tuple[int, bytes]] = []  #: frames to send (can_id, data); the rig drains it
        self.tx_encode_errors: int = 0  #: frames the firmware failed to encode (a bug if non-zero)
        self._stall_ticks = 0
        self._table: tuple[tuple[Callable[[], None], ...], ...] = tuple(
            tuple(functools.partial(getattr(self.TASKS, name), self) for name in group)
            for group in SLICE_TABLE)
        self._btable = batch.bound_table(self)  # the same, without Actuation (axis_fw.batch)
        self.mail = self._mailboxes()
        self._bsteps = batch.bound_steps(self)
        self._power_up()

    # ------------------------------------------------------------------ set-up and reset
    def _power_up(self) -> None:
        """Power-on or NMT RESET_NODE: every object to its default, boot-up, PRE-OPERATIONAL."""
        self.board.reset()
        self.tc = 0  #: task counter (slice number)
        self.store = self._new_store()
        self._cfg_version = -1  # tasks.config: the cached configuration is of no store yet
        self._cfg_store: ObjectStore | None = None
        self._cfg: tasks.CycleConfig
        write_factory_values(self.store, self.node_id)
        self.drive = Drive()
        self.stop: stopping.BrakedStop | None = None  #: the braked stop running (axis_fw.stopping)
        #: how long the last braked stop took to standstill [ticks]; -1 none yet
        self.last_stop_ticks: int = -1
        self.bus_off = False  #: the CAN controller is bus-off (``axis_fw.bus_off``)
        self.bus_offs = 0  #: bus-offs since power-up
        self.rx_errors = 0  #: malformed or unknown frames received (0x2005)
        self.nmt = NmtSlave()
        self.fault = FaultCode.NONE  #: the latched fault (0x2006)
        self.calibrated = False  #: RotOffset is known
        self.rrb: list[int] = [self.board.rdc() & 0xFFFF] * RRB_SIZE  #: resolver read buffer [counts]
        self._rrb_i = 0
        first = self.rrb[0]
        self.position16: int = first  #: filtered position [counts, 16 bit]
        self.position: int = first - 65536 if first >= 32768 else first  #: unwrapped [counts]
        self.demand_request: int = 0  #: demand from the master or the local controller [counts]
        self.demand_applied: int = 0  #: demand after SetLimits [counts]
        self.limit_active = False
        self.demand_clipped = False
        self.dangerflag = False
        self.following_error: int = 0  #: profile position: target - position [counts]
        self._following_since = -1
        self._smb_front: list[tuple[int, ...]] = [_ZERO_SET] * 3
        self._smb_back: list[tuple[int, ...]] = [_ZERO_SET] * 3
        self._fixed_angle: int | None = None  # commissioning drives a fixed field angle
        self._sync_pending: tuple[int, int] | None = None  # (counter, position latched)
        self._sync_count = 0  # the node's own count for SYNCs without a counter
        self.motion = LocalMotion(self.ij_coeffs())
        self.cyclic = CyclicDemand()
        self.calibrator: Calibrator | None = None
        self.hb = HeartbeatService(self.store)
        self.emcy = EmcyProducer(self.node_id, self.store, self._send,
                                 lambda: self.nmt.state is not NmtState.STOPPED)
        self.sdo = SdoServer(self.node_id, self.store, self._send_raw)
        install_hooks(self)
        self._boot_up()
        self.drive_event_init()

    def _mailboxes(self) -> Mailboxes:
        return Mailboxes(self.node_id)

    def _new_store(self) -> ObjectStore:
        return ObjectStore(self.node_id)

    def _boot_up(self) -> None:
        """The boot-up message (heartbeat with state 0), then PRE-OPERATIONAL."""
        self._send(m.Heartbeat(self.node_id, int(NmtState.INITIALISING)))
        self.nmt.state = NmtState.PRE_OPERATIONAL
        self.hb.restart(self.now)

    def ij_coeffs(self) -> IjCoefficients:
        s = self.store
        return IjCoefficients(*(float(s.get(Ix.IJ, k)) for k in (1, 2, 3, 4)))

    # ------------------------------------------------------------------ public interface
    def on_frame(self, can_id: int, data: bytes) -> None:
        """A frame arrived from the bus (at ``self.now``). Never raises."""
        verdict = self.mail.route(can_id, data, self.now, self.hb.producer_id)
        if verdict == Mailboxes.UNKNOWN:
            self.rx_error(FaultCode.RX_MALFORMED, can_id)
        elif verdict == Mailboxes.OVERFLOW:
            self.emcy.warn(FaultCode.RX_OVERFLOW, self.mail.overflows, self.now)

    def tick(self) -> None:
        """One MSRC interrupt: hardware time passes; the task table runs unless stalled."""
        self.now += 1
        self.board.hardware_tick()
        if self._stall_ticks > 0:
            self._stall_ticks -= 1
            return
        tc = self.tc  # Sequencer: present slice, then advance TC modulo 16
        self.tc = (tc + 1) & 15
        tasks.safety(self)
        for task in self._table[tc]:
            task()

    def step(self, ticks: int) -> None:
        for _ in range(ticks):
            self.tick()

    def inject_stall(self, ticks: int) -> None:
        """Fault injection: the task table stops running for ``ticks`` (e.g. a hung task)."""
        self._stall_ticks = ticks

    @property
    def drive_state(self) -> DriveState:
        return self.drive.state

    # ------------------------------------------------------------------ drive events and faults
    def drive_event_init(self) -> None:
        reactions.initialise(self)

    def fault_now(self, code: FaultCode, info: int) -> None:
        """A latching fault: CiA 402 T13, the fault reaction, EMCY (``axis_fw.reactions``)."""
        reactions.fault(self, code, info)

    def on_bus_off(self) -> None:
        """The CAN controller went bus-off (``axis_fw.bus_off``)."""
        bus_off.on_bus_off(self)

    def on_bus_recovered(self) -> None:
        """The CAN controller is back (error active) after a bus-off."""
        bus_off.on_recovered(self)

    def rx_error(self, code: FaultCode, info: int) -> None:
        self.rx_errors += 1
        self.emcy.warn(code, info, self.now)

    def zero_outputs(self) -> None:
        """All phases to 0 V at once (the shutdown procedure's first step)."""
        self._smb_back[:] = [_ZERO_SET] * 3
        self._smb_front[:] = [_ZERO_SET] * 3
        self.board.msrc[:] = [D_ZERO >> 3] * 3
        self.board.changes += 1
        self.demand_request = 0
        self.demand_applied = 0

    # ------------------------------------------------------------------ sending
    def _send(self, frame: m.Frame) -> None:
        try:
            self.tx.append(m.encode(frame))
        except EncodeError:  # a firmware bug; counted, never taken down for it
            self.tx_encode_errors += 1

    def _send_raw(self, can_id: int, data: bytes) -> None:
        self.tx.append((can_id, bytes(data)))

    def send_tpdos(self, counter: int, position: int) -> None:
        for frame in pdo.tpdos(self, counter, position):
            self._send(frame)

    def period_ticks(self) -> int:
        """The configured cycle period (0x1006) [ticks]."""
        return tasks.config(self).period_ticks
