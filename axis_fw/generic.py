"""The generic profile of the emulated axis: a CiA 402 drive as vendors ship them (SPEC.md, "The
generic profile").

The same firmware (task table, commutation, submodulation, limits, the IJ position loop, the
CiA 402 state machine) behind another face: the object dictionary ``GENERIC_DICTIONARY`` (no
0x20xx object on the wire: the firmware keeps them in ``GENERIC_HIDDEN``), dynamic PDOs
(``axis_fw.pdo_map``), the standard modes 10 (cst), 8 (csp), 1 (pp, ``axis_fw.profile_position``)
and 6 (homing), a boot-up after a settable time and each controlword acted on a settable latency
after it arrives. At the first enable after boot the drive finds its commutation offset itself
(the RotOffset procedure of appendix B, ``axis_fw.calibration``); until it is done the statusword
shows SWITCHED ON. The slice tasks that differ are in ``axis_fw.generic_tasks``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from axis_fw import generic_tasks, pdo_map, reactions
from axis_fw.board import Board
from axis_fw.calibration import Calibrator
from axis_fw.firmware import AxisFirmware
from axis_fw.mailbox import Mailboxes
from axis_fw.objects import ObjectStore, ProfileStore
from axis_fw.pdo_map import Channel
from axis_fw.profile_position import ProfilePosition
from protocol.cia402 import STATE_BITS, DriveState, Mode, Status
from protocol.dictionary import (
    GENERIC_DICTIONARY,
    GENERIC_HIDDEN,
    HOMING_ABSOLUTE,
    Ix,
)
from protocol.faults import FaultCode
from protocol.od import Value
from protocol.sdo import ABORT_DEVICE_STATE, SdoAbort
from protocol.states import NmtState
from protocol.timing import GENERIC_BOOT_MS, GENERIC_TRANSITION_MS, TICK_HZ

S = DriveState
#: Defaults of the settable timings [ms] (``protocol.timing``).
DEFAULT_BOOT_MS: int = GENERIC_BOOT_MS
DEFAULT_TRANSITION_MS: int = GENERIC_TRANSITION_MS
#: 1 per mille of torque (0x6071, 0x6072, 0x6077) = 32 voltage demand counts (one 11-bit PWM step:
#: the drive's "torque" is the phase voltage amplitude; the IC DDR has no current loop).
COUNTS_PER_PERMILLE: int = 32
#: The velocity actual value (0x606C) is the position change over this many cycles.
VELOCITY_CYCLES: int = 16
_CYCLE_HZ = TICK_HZ // 16


class HomingState:
    NOT_STARTED = 0  #: statusword bits 13, 12, 10 = 0 0 1 (CiA 402: not started / interrupted)
    ATTAINED = 1  #: 0 1 1
    ERROR = 2  #: 1 0 0


class GenericMailboxes(Mailboxes):
    """SYNC into the fast box; NMT, the watched heartbeat, SDO requests and the valid RPDOs (by
    their COB-IDs, which the master may have changed) into the slow one."""

    def __init__(self, node_id: int, rpdo_ids: Callable[[], dict[int, Channel]]) -> None:
        super().__init__(node_id)
        self._rpdo_ids = rpdo_ids

    def route(self, can_id: int, data: bytes, now: int, heartbeat_producer: int) -> str:
        if can_id == 0x080:
            box = self.fast
        elif (can_id == 0x000 or can_id == 0x700 + heartbeat_producer
              or can_id == 0x600 + self.node_id or can_id in self._rpdo_ids()):
            box = self.slow
        elif can_id & 0x7F == self.node_id:
            return self.UNKNOWN
        else:
            return self.IGNORED
        if len(box) >= 32:
            self.overflows += 1
            return self.OVERFLOW
        box.append((now, can_id, bytes(data)))
        return self.ACCEPTED


class GenericAxisFirmware(AxisFirmware):
    """One axis in the generic profile."""

    TASKS = generic_tasks
    PROFILE = "generic"

    def __init__(self, node_id: int, board: Board | None = None, boot_ms: int = DEFAULT_BOOT_MS,
                 transition_ms: int = DEFAULT_TRANSITION_MS) -> None:
        if not 0 <= boot_ms <= 60_000:
            raise ValueError(f"boot_ms: got {boot_ms}; accepted: 0..60000 [ms]")
        if not 0 <= transition_ms <= 10_000:
            raise ValueError(f"transition_ms: got {transition_ms}; accepted: 0..10000 [ms]")
        self.boot_ticks = boot_ms * TICK_HZ // 1000  #: power-on/reset to boot-up message [ticks]
        self.transition_ticks = transition_ms * TICK_HZ // 1000  #: controlword to effect [ticks]
        self.pdo_cache: tuple[int, ObjectStore, tuple[Channel, ...], dict[int, Channel]] | None = None
        super().__init__(node_id, board)

    def _mailboxes(self) -> Mailboxes:
        return GenericMailboxes(self.node_id, lambda: pdo_map.rpdos_by_id(self))

    def _new_store(self) -> ObjectStore:
        return ProfileStore(self.node_id, GENERIC_DICTIONARY, GENERIC_HIDDEN)

    def _power_up(self) -> None:
        self.boot_at = 0  #: tick of the boot-up message
        self.controlwords: deque[tuple[int, int]] = deque()  #: (due tick, controlword)
        self.rpdo_at_sync: dict[int, tuple[Channel, bytes]] = {}
        self.sync_seen = False  #: a SYNC arrived since GetMode last ran
        self.tpdo_out: list[tuple[int, bytes]] = []  #: the synchronous TPDOs of the last SYNC
        self.tpdo_last: dict[int, bytes] = {}
        self.tpdo_syncs: dict[int, int] = {}
        self.tpdo_sent_at: dict[int, int] = {}
        self.pp = ProfilePosition()
        self.homing = HomingState.NOT_STARTED
        self.csp_target = 0.0  #: csp: the target in force [counts] (:func:`take_target`)
        self.cst_torque = 0  #: cst: the target torque in force [per mille]
        self.velocity = 0  #: 0x606C [counts/s]
        self._positions = [0] * VELOCITY_CYCLES
        self._pos_i = 0
        super()._power_up()
        self._positions = [self.position] * VELOCITY_CYCLES
        self.pp.reset(float(self.position))
        self.csp_target = float(self.position)
        install_hooks(self)
        self.store.set(Ix.DEMAND_LIMIT, 0, int(self.store.get(Ix.MAX_TORQUE)) * COUNTS_PER_PERMILLE)

    def _boot_up(self) -> None:
        """The boot-up message after the boot time (``generic_tasks.get_mode`` sends it)."""
        self.nmt.state = NmtState.INITIALISING
        self.boot_at = self.now + self.boot_ticks
        self.tpdo_last.clear()
        self.tpdo_syncs.clear()
        self.tpdo_sent_at.clear()
        self.rpdo_at_sync.clear()
        self.controlwords.clear()
        if self.boot_ticks == 0:
            self.finish_boot()

    def finish_boot(self) -> None:
        super()._boot_up()

    def on_frame(self, can_id: int, data: bytes) -> None:
        """Frames before the boot-up message are not heard (nor counted, nor answered by EMCY)."""
        if self.nmt.state is not NmtState.INITIALISING:
            super().on_frame(can_id, data)


# ----------------------------------------------------------------------------- objects
def install_hooks(fw: GenericAxisFirmware) -> None:
    st = fw.store
    st.read_hooks[(Ix.STATUSWORD, 0)] = lambda: statusword(fw)
    st.read_hooks[(Ix.VELOCITY, 0)] = lambda: fw.velocity
    st.read_hooks[(Ix.TORQUE_ACTUAL, 0)] = lambda: max(-32768, min(
        32767, int(fw.demand_applied / COUNTS_PER_PERMILLE)))
    st.write_hooks[(Ix.CONTROLWORD, 0)] = lambda v: controlword_written(fw, v)
    st.write_hooks[(Ix.MODES, 0)] = lambda v: set_mode(fw, Mode(int(v)))
    st.write_hooks[(Ix.MAX_TORQUE, 0)] = lambda v: st.set(
        Ix.DEMAND_LIMIT, 0, int(v) * COUNTS_PER_PERMILLE)
    st.write_hooks[(Ix.TARGET_POSITION, 0)] = lambda v: take_target(fw, position=int(v))
    st.write_hooks[(Ix.TARGET_TORQUE, 0)] = lambda v: take_target(fw, torque=int(v))
    pdo_map.install_hooks(fw)


def controlword_written(fw: GenericAxisFirmware, v: Value) -> None:
    """0x6040 by SDO or RPDO: refused (0x08000022) where it would switch on outside NMT
    OPERATIONAL; otherwise acted on after the transition latency (:func:`apply_controlword`)."""
    if reactions.switches_on_outside_operational(fw, int(v)):
        raise SdoAbort(ABORT_DEVICE_STATE)
    fw.controlwords.append((fw.now + fw.transition_ticks, int(v)))


def apply_controlword(fw: GenericAxisFirmware, value: int) -> None:
    """Device control, then the first enable's commutation offset search, then the mode's bits."""
    d = fw.drive
    was = d.state
    prev = reactions.device_control(fw, value)
    if d.state is not S.OPERATION_ENABLED:
        return
    if was is not S.OPERATION_ENABLED:
        fw.pp.reset(float(fw.position))
        fw.csp_target = float(fw.position)  # enabled: hold here, no torque, until a target comes
        fw.cst_torque = 0
        if not fw.calibrated and fw.calibrator is None:
            fw.calibrator = Calibrator()  # the drive's own commutation offset (appendix B)
    if fw.calibrator is not None:
        return
    rising = value & 0x10 and not prev & 0x10
    if d.mode is Mode.PROFILE_POSITION:
        if rising:
            st = fw.store
            target = float(int(st.get(Ix.TARGET_POSITION)))
            if value & 0x40:
                target += fw.pp.last_target
            fw.pp.new_setpoint(target, float(int(st.get(Ix.PROFILE_VELOCITY))),
                               float(int(st.get(Ix.PROFILE_ACCELERATION))),
                               float(int(st.get(Ix.PROFILE_DECELERATION))), bool(value & 0x20), fw.now)
        elif not value & 0x10:
            fw.pp.acknowledged = False
    elif d.mode is Mode.HOMING and rising:
        home(fw)


def home(fw: GenericAxisFirmware) -> None:
    """Homing (no motion): method -1 sets 0x6064 to the absolute resolver angle (the joint angle
    the icddr profile reports) + 0x607C; 35 and 37 set it to 0x607C."""
    st = fw.store
    method = int(st.get(Ix.HOMING_METHOD))
    offset = int(st.get(Ix.HOME_OFFSET))
    p16 = fw.position16
    new = (p16 - 65536 if p16 >= 32768 else p16) + offset if method == HOMING_ABSOLUTE else offset
    fw.position = new
    fw._positions = [new] * VELOCITY_CYCLES
    fw.motion.hold(float(new), fw.ij_coeffs())
    fw.pp.reset(float(new))
    fw.csp_target = float(new)
    fw.homing = HomingState.ATTAINED


def set_mode(fw: GenericAxisFirmware, mode: Mode) -> None:
    """0x6060: takes effect at once; the drive holds its position (0 torque in cst) in the new
    mode until a target is written (csp, cst) or a set-point taken (pp)."""
    d = fw.drive
    d.mode = mode
    fw.demand_request = 0
    fw.motion.hold(float(fw.position), fw.ij_coeffs())
    fw.pp.reset(float(fw.position))
    fw.csp_target = float(fw.position)
    fw.cst_torque = 0
    fw.homing = HomingState.NOT_STARTED


def take_target(fw: GenericAxisFirmware, position: int | None = None, torque: int | None = None
                ) -> None:
    """A write of 0x607A or 0x6071: csp and cst take it when it is written, that is at once by SDO
    or an event-driven RPDO (254/255), at the next SYNC by a synchronous RPDO (0..240: CiA 301
    applies those at the SYNC, ``pdo_map.apply_sync_rpdos``)."""
    if position is not None:
        fw.csp_target = float(position)
    if torque is not None:
        fw.cst_torque = torque


def statusword(fw: GenericAxisFirmware) -> int:
    """0x6041: the state bits (SWITCHED ON while the commutation offset is being found), remote,
    internal limit, and the mode's bits 10, 12, 13. No manufacturer bits."""
    d = fw.drive
    state = d.state
    finding = state is S.OPERATION_ENABLED and fw.calibrator is not None
    sw = STATE_BITS[S.SWITCHED_ON if finding else state] | Status.REMOTE
    if fw.demand_clipped or fw.limit_active:
        sw |= Status.INTERNAL_LIMIT
    if finding:
        return sw
    mode = d.mode
    enabled = state is S.OPERATION_ENABLED
    if mode is Mode.PROFILE_POSITION:
        if fw.pp.target_reached:
            sw |= Status.TARGET_REACHED
        if fw.pp.acknowledged:
            sw |= Status.MODE_BIT12
        if fw.fault is FaultCode.FOLLOWING_ERROR:
            sw |= Status.MODE_BIT13
    elif mode is Mode.HOMING:
        if fw.homing == HomingState.ATTAINED:
            sw |= Status.TARGET_REACHED | Status.MODE_BIT12
        elif fw.homing == HomingState.ERROR:
            sw |= Status.MODE_BIT13
        else:
            sw |= Status.TARGET_REACHED
    elif mode is Mode.CYCLIC_SYNC_POSITION:
        if enabled:
            sw |= Status.MODE_BIT12  # the drive follows the target
        if fw.fault is FaultCode.FOLLOWING_ERROR:
            sw |= Status.MODE_BIT13
    elif mode is Mode.CYCLIC_SYNC_TORQUE and enabled:
        sw |= Status.MODE_BIT12
    return sw


def update_velocity(fw: GenericAxisFirmware) -> None:
    """0x606C: the position's change over the last :data:`VELOCITY_CYCLES` cycles [counts/s]."""
    i = fw._pos_i
    old = fw._positions[i]
    fw._positions[i] = fw.position
    fw._pos_i = (i + 1) % VELOCITY_CYCLES
    fw.velocity = (fw.position - old) * _CYCLE_HZ // VELOCITY_CYCLES
