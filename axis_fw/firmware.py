"""The TMS320C25 axis controller, emulated slice by slice (thesis 5.1.2, Tables 5.1 and 5.2).

Pure and clock-driven: :meth:`AxisFirmware.tick` is one MSRC interrupt (41.67 us); frames come in
through :meth:`AxisFirmware.on_frame` and go out through :attr:`AxisFirmware.tx`. Nothing here
knows about wall time, asyncio or python-can.

Each tick runs Sequencer and Safety, then the group of tasks that ``schedule.SLICE_TABLE`` assigns
to the slice. Tasks talk only through the attributes of this object (the thesis's global
variables) and the :class:`~axis_fw.board.Board` hardware.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from axis_fw import defaults
from axis_fw.board import Board
from axis_fw.calibration import Calibrator
from axis_fw.commutation import field_angle, phase_demands
from axis_fw.local_control import Cycloid, IjCoefficients, IjController
from axis_fw.parameters import ABORT_NO_OBJECT, FIRMWARE_VERSION, check_write, factory_parameters
from axis_fw.schedule import SLICE_TABLE
from axis_fw.submodulation import D_ZERO, smpvs
from protocol import messages as m
from protocol.errors import DecodeError, EncodeError
from protocol.faults import FaultCode, emcy_code
from protocol.ids import MASTER_NODE_ID, FunctionCode
from protocol.objects import OBJECTS, Obj, to_raw
from protocol.states import HEARTBEAT_STATE, AxisMode, NmtCommand, NodeState
from protocol.timing import TICK_HZ

#: Receive mailbox depth [frames].
MAILBOX_DEPTH: int = 32
#: Minimum spacing of RX_MALFORMED warnings [ticks] (100 ms).
WARN_SPACING_TICKS: int = 2400
#: ReadResolver readings per cycle (resolver read buffer size).
RRB_SIZE: int = 4

_ZERO_SET = (D_ZERO >> 3,) * 8
_MASTER_HB_ID = int(FunctionCode.HEARTBEAT) + MASTER_NODE_ID
_DATA_CODES = (int(FunctionCode.DEMAND), int(FunctionCode.MOVE))
_MODE_CODES = (int(FunctionCode.MODE), int(FunctionCode.SDO_REQ))


class AxisFirmware:
    """One axis controller. ``tick()`` advances one MSRC interrupt."""

    def __init__(self, node_id: int, board: Board | None = None) -> None:
        if not 1 <= node_id <= 126:
            raise ValueError(f"node_id must be 1..126, got {node_id}")
        self.node_id = node_id
        self.board = board if board is not None else Board()
        self.now: int = 0  #: ticks since power-up
        self.tx: list[tuple[int, bytes]] = []  #: frames to send (can_id, data); the rig drains it
        self._stall_ticks = 0
        self._table: tuple[tuple[Callable[[], None], ...], ...] = tuple(
            tuple(getattr(self, "_task_" + name) for name in group) for group in SLICE_TABLE
        )
        self._data_box: deque[tuple[int, int, bytes]] = deque()
        self._mode_box: deque[tuple[int, int, bytes]] = deque()
        self.rx_errors: int = 0  #: malformed or unknown frames received
        self.rx_overflows: int = 0  #: frames lost to a full mailbox
        self.tx_encode_errors: int = 0  #: frames the firmware failed to encode (a bug if non-zero)
        self._power_up()

    # ------------------------------------------------------------------ set-up and reset
    def _power_up(self) -> None:
        self.board.reset()
        self.tc = 0  #: task counter (slice number)
        self.state = NodeState.BOOT
        self.mode = AxisMode.IDLE
        self.fault = FaultCode.NONE
        self.params: dict[int, int | float] = factory_parameters(self.node_id)
        self.calibrated = False
        # position pipeline
        self.rrb: list[int] = [0] * RRB_SIZE  #: resolver read buffer [counts]
        self._rrb_i = 0
        first = self.board.rdc() & 0xFFFF
        self.rrb[:] = [first] * RRB_SIZE
        self.position16: int = first  #: filtered position [counts, 16 bit]
        self.position: int = first - 65536 if first >= 32768 else first  #: unwrapped [counts]
        # demand pipeline
        self.demand_request: int = 0  #: demand from the master or the local controller [counts]
        self.demand_applied: int = 0  #: demand after SetLimits [counts]
        self.limit_active = False
        self.demand_clipped = False
        self.dangerflag = False
        self._smb_front: list[tuple[int, ...]] = [_ZERO_SET, _ZERO_SET, _ZERO_SET]
        self._smb_back: list[tuple[int, ...]] = [_ZERO_SET, _ZERO_SET, _ZERO_SET]
        self._fixed_angle: int | None = None  # CALIBRATE drives a fixed field angle
        # SYNC / feedback
        self._sync_pending: tuple[int, int] | None = None  # (counter, position16 latched)
        self._sync_period_ticks = 0
        self._last_sync_tick = -1
        self._last_demand_tick = -1
        # local control
        self.ij = IjController(self._ij_coeffs())
        self.target: float = float(self.position)  #: hold / move target [counts]
        self.cycloid: Cycloid | None = None
        self._move_start_tick = 0
        self._move_armed: tuple[int, m.Move] | None = None
        self.move_done = True
        self.calibrator: Calibrator | None = None
        # heartbeats
        self._next_hb_tick = 0
        self._last_master_hb = -1
        self._stop_until = 0
        self._last_warn_tick = -WARN_SPACING_TICKS
        self._announce()
        self._set_state(NodeState.PRE_OPERATIONAL)

    def _ij_coeffs(self) -> IjCoefficients:
        p = self.params
        return IjCoefficients(float(p[Obj.IJ_B1]), float(p[Obj.IJ_A1]), float(p[Obj.IJ_A2]),
                              float(p[Obj.IJ_A3]))

    def _announce(self) -> None:
        """Boot-up heartbeat and IDENTITY (CiA 301 boot-up message)."""
        self._send(m.Heartbeat(self.node_id, 0x00, int(NodeState.BOOT)))
        self._send(m.Identity(self.node_id, m.PROTOCOL_VERSION[0], m.PROTOCOL_VERSION[1],
                              *FIRMWARE_VERSION, node_id=self.node_id, device_type=1))
        self._next_hb_tick = self.now + self._hb_period_ticks()

    # ------------------------------------------------------------------ public interface
    def on_frame(self, can_id: int, data: bytes) -> None:
        """A frame arrived from the bus (at ``self.now``). Never raises."""
        code, node = can_id & 0x780, can_id & 0x7F
        if can_id in (int(FunctionCode.NMT), int(FunctionCode.SYNC)) or can_id == _MASTER_HB_ID:
            box = self._mode_box if can_id != int(FunctionCode.SYNC) else self._data_box
        elif node == self.node_id:
            if code in _DATA_CODES:
                box = self._data_box
            elif code in _MODE_CODES:
                box = self._mode_box
            else:
                self._rx_error(FaultCode.RX_MALFORMED, can_id)  # unknown frame for this node
                return
        else:
            return  # traffic for other nodes
        if len(box) >= MAILBOX_DEPTH:
            self.rx_overflows += 1
            self._warn(FaultCode.RX_OVERFLOW, self.rx_overflows)
            return
        box.append((self.now, can_id, bytes(data)))

    def tick(self) -> None:
        """One MSRC interrupt: hardware time passes; the task table runs unless stalled."""
        self.now += 1
        self.board.hardware_tick()
        if self._stall_ticks > 0:
            self._stall_ticks -= 1
            return
        tc = self.tc  # Sequencer: present slice, then advance TC modulo 16
        self.tc = (tc + 1) & 15
        self._task_safety()
        for task in self._table[tc]:
            task()

    def step(self, ticks: int) -> None:
        for _ in range(ticks):
            self.tick()

    def inject_stall(self, ticks: int) -> None:
        """Fault injection: the task table stops running for ``ticks`` (e.g. a hung task)."""
        self._stall_ticks = ticks

    # ------------------------------------------------------------------ tasks
    def _task_safety(self) -> None:
        """Check Dangerflag / external shutdown / watchdog, then trigger the watchdog."""
        b = self.board
        if b.watchdog_tripped and self.fault != FaultCode.WATCHDOG:
            self._shutdown(FaultCode.WATCHDOG, 0)
        elif self.dangerflag and self.state != NodeState.FAULT:
            self._shutdown(FaultCode.DANGERFLAG, self.position & 0xFFFFFFFF)
        elif b.external_shutdown and self.state != NodeState.FAULT:
            self._shutdown(FaultCode.EXTERNAL_SHUTDOWN, 1)
        if not b.watchdog_tripped:
            b.kick_watchdog()

    def _task_actuation(self) -> None:
        """Write one set of three SMPVs (index = slice / 2) to the MSRCs."""
        i = self.tc - 1 if self.tc else 15  # tc already advanced by the sequencer
        k = i >> 1
        if k == 0:
            self._smb_front, self._smb_back = self._smb_back, self._smb_front
        if self.board.watchdog_tripped:
            return
        f = self._smb_front
        msrc = self.board.msrc
        msrc[0] = f[0][k]
        msrc[1] = f[1][k]
        msrc[2] = f[2][k]

    def _task_read_resolver(self) -> None:
        self.rrb[self._rrb_i] = self.board.rdc() & 0xFFFF
        self._rrb_i = (self._rrb_i + 1) % RRB_SIZE

    def _task_process_readings(self) -> None:
        """Low-pass filter: mean of the resolver read buffer, unwrapped around the last position."""
        ref = self.position16
        acc = 0
        for r in self.rrb:
            d = (r - ref) & 0xFFFF
            acc += d - 65536 if d >= 32768 else d
        step = int(round(acc / RRB_SIZE))
        self.position += step
        self.position16 = (ref + step) & 0xFFFF

    def _task_get_data(self) -> None:
        box = self._data_box
        while box and box[0][0] <= self.now:
            arrived, can_id, data = box.popleft()
            frame = self._decode(can_id, data)
            if isinstance(frame, m.Sync):
                self._on_sync(frame, arrived)
            elif isinstance(frame, m.Demand):
                self._last_demand_tick = arrived
                if self.state == NodeState.OPERATIONAL and self.mode == AxisMode.VOLTAGE:
                    self.demand_request = frame.voltage
            elif isinstance(frame, m.Move):
                self._on_move(frame)

    def _task_get_mode(self) -> None:
        box = self._mode_box
        while box and box[0][0] <= self.now:
            arrived, can_id, data = box.popleft()
            frame = self._decode(can_id, data)
            if isinstance(frame, m.Nmt):
                if frame.node in (0, self.node_id):
                    self._on_nmt(frame.command)
            elif isinstance(frame, m.Heartbeat):
                self._last_master_hb = arrived
            elif isinstance(frame, m.Mode):
                self._on_mode(frame)
            elif isinstance(frame, m.SdoRequest):
                self._on_sdo(frame)
        self._check_master_heartbeat()
        self._check_demand_timeout()

    def _task_send_data(self) -> None:
        if self._sync_pending is not None:
            counter, pos16 = self._sync_pending
            self._sync_pending = None
            self._send(m.Feedback(
                self.node_id, pos16, counter, int(self.state), int(self.mode),
                fault_latched=self.state == NodeState.FAULT, limit_active=self.limit_active,
                demand_clipped=self.demand_clipped, move_done=self.move_done,
                calibrated=self.calibrated, rx_errors=self.rx_errors & 0xFF,
                demand=max(-32768, min(32767, self.demand_applied)),
            ))
        if self.now >= self._next_hb_tick:
            self._next_hb_tick = self.now + self._hb_period_ticks()
            self._send(m.Heartbeat(self.node_id, HEARTBEAT_STATE[self.state], int(self.state)))

    def _task_application(self) -> None:
        """Local IJ controller (Eq 5-4) on the cycloid (Eq 5-3), or RotOffset commissioning."""
        if self.state == NodeState.STOPPING:
            if self.now >= self._stop_until:
                self._shutdown(FaultCode.HEARTBEAT_LOST, 0)
                return
            self._run_ij()
            return
        if self.state != NodeState.OPERATIONAL:
            return
        if self.mode == AxisMode.POSITION:
            self._run_ij()
        elif self.mode == AxisMode.CALIBRATE and self.calibrator is not None:
            cal = self.calibrator
            cal.update(self.position16, self.position)
            self._fixed_angle = cal.angle16
            if cal.done:
                self._fixed_angle = None
                self.calibrator = None
                if cal.failed:
                    self._shutdown(FaultCode.CALIBRATION_FAILED, cal.step)
                else:
                    self.params[Obj.ROT_OFFSET] = cal.result()
                    self.calibrated = True
                    self.mode = AxisMode.IDLE
                    self.demand_request = 0

    def _task_set_limits(self) -> None:
        """Demand limit, and position limits that stop runaway motion."""
        u = self.demand_request
        if self.state not in (NodeState.OPERATIONAL, NodeState.STOPPING) or (
            self.mode == AxisMode.IDLE and self.state == NodeState.OPERATIONAL
        ):
            u = 0
        lim = int(self.params[Obj.DEMAND_LIMIT])
        self.demand_clipped = abs(u) > lim
        if u > lim:
            u = lim
        elif u < -lim:
            u = -lim
        pmin, pmax = int(self.params[Obj.POSITION_MIN]), int(self.params[Obj.POSITION_MAX])
        margin = int(self.params[Obj.DANGER_MARGIN])
        pos = self.position
        self.limit_active = False
        if pos > pmax and u > 0 or pos < pmin and u < 0:
            u = 0
            self.limit_active = True
        if pos > pmax + margin or pos < pmin - margin:
            self.dangerflag = True
        self.demand_applied = u
        if self.mode == AxisMode.POSITION or self.state == NodeState.STOPPING:
            self.ij.applied(float(u))

    def _task_phase_demands(self) -> None:
        """Three phase demands from the demand and the field angle -> eight SMPVs each, into the SMB."""
        if self.state == NodeState.FAULT or not self.board.outputs_enabled:
            zero = _ZERO_SET
            self._smb_back[0] = self._smb_back[1] = self._smb_back[2] = zero
            return
        if self._fixed_angle is not None:
            angle = self._fixed_angle
            u = int(self.params[Obj.CAL_DEMAND])
        else:
            angle = field_angle(self.position16, int(self.params[Obj.ROT_OFFSET]))
            u = self.demand_applied
        da, db, dc = phase_demands(u, angle)
        back = self._smb_back
        back[0] = smpvs(da)
        back[1] = smpvs(db)
        back[2] = smpvs(dc)

    # ------------------------------------------------------------------ handlers
    def _decode(self, can_id: int, data: bytes) -> m.Frame | None:
        try:
            return m.decode(can_id, data)
        except DecodeError:
            self._rx_error(FaultCode.RX_MALFORMED, can_id)
            return None

    def _rx_error(self, code: FaultCode, info: int) -> None:
        self.rx_errors += 1
        self._warn(code, info)

    def _warn(self, code: FaultCode, info: int) -> None:
        if self.now - self._last_warn_tick >= WARN_SPACING_TICKS:
            self._last_warn_tick = self.now
            self._emcy(code, info)

    def _on_sync(self, frame: m.Sync, arrived: int) -> None:
        if self._last_sync_tick >= 0:
            self._sync_period_ticks = arrived - self._last_sync_tick
        self._last_sync_tick = arrived
        self._sync_pending = (frame.counter, self.position16)
        armed = self._move_armed
        if armed is not None and armed[0] == frame.counter:
            self._start_move(armed[1], arrived)

    def _on_move(self, frame: m.Move) -> None:
        if frame.start_counter == m.START_NOW:
            self._start_move(frame, self.now)
        else:
            self._move_armed = (frame.start_counter, frame)
            self.move_done = False

    def _start_move(self, frame: m.Move, start_tick: int) -> None:
        self._move_armed = None
        self.cycloid = Cycloid(self.target, float(frame.target), frame.duration_ms / 1000.0)
        self._move_start_tick = start_tick
        self.move_done = False

    def _run_ij(self) -> None:
        if self.cycloid is not None:
            t = (self.now - self._move_start_tick) / TICK_HZ
            self.target = self.cycloid.position(t)
            if t >= self.cycloid.duration_s:
                self.cycloid = None
                self.move_done = True
        self.demand_request = int(round(self.ij.update(self.target - self.position)))

    def _on_nmt(self, command: int) -> None:
        if command == NmtCommand.RESET_NODE:
            self._power_up()
        elif command == NmtCommand.RESET_COMM:
            self._announce()
        elif self.state == NodeState.FAULT:
            return  # a fault latches: only MODE fault-reset or RESET_NODE leave it
        elif command == NmtCommand.START:
            self._set_state(NodeState.OPERATIONAL)
        elif command == NmtCommand.STOP:
            self._set_state(NodeState.STOPPED)
        elif command == NmtCommand.ENTER_PREOP:
            self._set_state(NodeState.PRE_OPERATIONAL)

    def _on_mode(self, frame: m.Mode) -> None:
        if frame.fault_reset and self.state == NodeState.FAULT:
            if self.board.external_shutdown:
                return  # cause not cleared
            self.board.reset()
            self.dangerflag = False
            self.fault = FaultCode.NONE
            self._emcy(FaultCode.NONE, 0)
            self._set_state(NodeState.PRE_OPERATIONAL)
            return
        if self.state != NodeState.OPERATIONAL:
            return
        self._enter_mode(AxisMode(frame.mode))

    def _enter_mode(self, mode: AxisMode) -> None:
        self.mode = mode
        self.demand_request = 0
        self._fixed_angle = None
        self.calibrator = None
        self.cycloid = None
        self._move_armed = None
        self.move_done = True
        if mode == AxisMode.POSITION:
            self.target = float(self.position)
            self.ij = IjController(self._ij_coeffs())
        elif mode == AxisMode.CALIBRATE:
            self.calibrator = Calibrator()
            self.calibrated = False
            self._fixed_angle = self.calibrator.angle16
        elif mode == AxisMode.VOLTAGE:
            self._last_demand_tick = self.now

    def _on_sdo(self, req: m.SdoRequest) -> None:
        if req.index not in OBJECTS:
            self._sdo_abort(req, ABORT_NO_OBJECT)
        elif req.op == m.SDO_READ:
            value = self._read_object(req.index)
            self._send(m.SdoResponse(self.node_id, req.req_id, 0, req.index, to_raw(req.index, value)))
        else:
            value, abort = check_write(req.index, req.value)
            if abort:
                self._sdo_abort(req, abort)
                return
            self.params[req.index] = value
            if req.index in (Obj.IJ_B1, Obj.IJ_A1, Obj.IJ_A2, Obj.IJ_A3):
                self.ij.coeffs = self._ij_coeffs()
            if req.index == Obj.ROT_OFFSET:
                self.calibrated = True
            self._send(m.SdoResponse(self.node_id, req.req_id, 0, req.index, req.value))

    def _read_object(self, index: int) -> int | float:
        if index == Obj.RX_ERRORS:
            return self.rx_errors
        if index == Obj.FAULT_CODE:
            return int(self.fault)
        if index == Obj.EXTERNAL_SHUTDOWN:
            return int(self.board.external_shutdown)
        if index == Obj.POSITION_UNWRAPPED:
            return self.position
        return self.params[index]

    def _sdo_abort(self, req: m.SdoRequest, code: int) -> None:
        self._send(m.SdoResponse(self.node_id, req.req_id, 1, req.index, code))

    # ------------------------------------------------------------------ safety
    def _check_master_heartbeat(self) -> None:
        timeout_ms = int(self.params[Obj.CONSUMER_HEARTBEAT_MS])
        if timeout_ms == 0 or self._last_master_hb < 0 or self.state != NodeState.OPERATIONAL:
            return
        if self.now - self._last_master_hb > timeout_ms * TICK_HZ // 1000:
            # controlled stop: hold the present position with the local controller, then FAULT
            self.mode = AxisMode.POSITION
            self.cycloid = None
            self._fixed_angle = None
            self.calibrator = None
            self.target = float(self.position)
            self.ij = IjController(self._ij_coeffs())
            self._stop_until = self.now + defaults.STOP_HOLD_TICKS
            self._set_state(NodeState.STOPPING)
            self._emcy(FaultCode.HEARTBEAT_LOST, timeout_ms)

    def _check_demand_timeout(self) -> None:
        if self.state != NodeState.OPERATIONAL or self.mode != AxisMode.VOLTAGE:
            return
        period = self._sync_period_ticks
        if period > 0 and self.now - self._last_demand_tick > 3 * period:
            self._shutdown(FaultCode.DEMAND_TIMEOUT, self.now - self._last_demand_tick)

    def _shutdown(self, code: FaultCode, info: int) -> None:
        """Shutdown procedure: all phases to 0 V, FAULT state, EMCY."""
        self.fault = code
        self.demand_request = 0
        self.demand_applied = 0
        self._smb_back[:] = [_ZERO_SET] * 3
        self._smb_front[:] = [_ZERO_SET] * 3
        self.board.msrc[:] = [D_ZERO >> 3] * 3
        self.cycloid = None
        self.calibrator = None
        self._fixed_angle = None
        self._set_state(NodeState.FAULT)
        self._emcy(code, info)

    def _set_state(self, state: NodeState) -> None:
        self.state = state
        b = self.board
        if state in (NodeState.OPERATIONAL, NodeState.STOPPING, NodeState.FAULT):
            b.outputs_enabled = True  # FAULT drives all phases at 0 V (dynamic braking)
        else:
            b.outputs_enabled = False
            self.mode = AxisMode.IDLE
        if state == NodeState.OPERATIONAL and self._last_master_hb >= 0:
            self._last_master_hb = self.now  # re-arm the consumer

    def _emcy(self, code: FaultCode, info: int) -> None:
        err, reg = emcy_code(int(code))
        self._send(m.Emcy(self.node_id, err, reg, int(code), info & 0xFFFFFFFF))

    def _hb_period_ticks(self) -> int:
        return max(1, int(self.params[Obj.PRODUCER_HEARTBEAT_MS]) * TICK_HZ // 1000)

    def _send(self, frame: m.Frame) -> None:
        try:
            self.tx.append(m.encode(frame))
        except EncodeError:  # a firmware bug; counted, never taken down for it
            self.tx_encode_errors += 1
