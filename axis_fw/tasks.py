"""The thesis's tasks (5.1.2, Table 5.1), one function each, run by the slice table of ``schedule``.

Tasks talk only through the firmware's attributes (the thesis's global variables) and the board.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from axis_fw import pdo, reactions, stopping
from axis_fw.commutation import field_angle
from axis_fw.commutation import phase_demands as commutate
from axis_fw.sdo_server import SdoServer
from axis_fw.submodulation import D_ZERO, SMPV_TABLE, smpvs
from protocol import messages as m
from protocol.cia402 import DriveState, Mode, PowerStage
from protocol.dictionary import DICTIONARY, Ix
from protocol.errors import DecodeError
from protocol.faults import FaultCode
from protocol.states import NmtCommand, NmtState, Service
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.calibration import Calibrator
    from axis_fw.firmware import AxisFirmware

#: 0x1006 = 0 ("not used", CiA 301): the cycle's timeouts assume the default period [us]
_DEFAULT_PERIOD_US: int = int(DICTIONARY.entry(Ix.CYCLE_PERIOD).default_for(0))
_ZERO_SET = SMPV_TABLE[D_ZERO]  #: 0 V on every SMPV (Table 5.2: 1024 >> 3, no residual)
S = DriveState
_DRIVE = PowerStage.DRIVE


class CycleConfig(NamedTuple):
    """The objects the cycle's tasks read every cycle, read from the store once per store version
    (``ObjectStore.version``): none has a read hook, so the values are what ``store.get`` gives."""

    demand_limit: int  #: 0x2001 [counts]
    soft_min: int  #: 0x607D:01 [counts]
    soft_max: int  #: 0x607D:02 [counts]
    danger_margin: int  #: 0x2002 [counts]
    rot_offset: int  #: RotOffset [counts]
    cal_demand: int  #: commissioning demand [counts]
    following_window: int  #: [counts]
    following_timeout: int  #: [ticks]
    period_ticks: int  #: the cycle period 0x1006 [ticks]


def config(fw: AxisFirmware) -> CycleConfig:
    st = fw.store
    if st.version == fw._cfg_version and st is fw._cfg_store:
        return fw._cfg
    g = st.get
    cfg = fw._cfg = CycleConfig(
        int(g(Ix.DEMAND_LIMIT)), int(g(Ix.SOFT_LIMITS, 1)), int(g(Ix.SOFT_LIMITS, 2)),
        int(g(Ix.DANGER_MARGIN)), int(g(Ix.ROT_OFFSET)), int(g(Ix.CAL_DEMAND)),
        int(g(Ix.FOLLOWING_WINDOW)), int(g(Ix.FOLLOWING_TIMEOUT)) * TICK_HZ // 1000,
        max(1, (int(g(Ix.CYCLE_PERIOD)) or _DEFAULT_PERIOD_US) * TICK_HZ // 1_000_000))
    fw._cfg_version = st.version
    fw._cfg_store = st
    return cfg


def safety(fw: AxisFirmware) -> None:
    """Check Dangerflag / external shutdown / watchdog, then trigger the watchdog."""
    b = fw.board
    if b.watchdog_tripped and fw.fault is not FaultCode.WATCHDOG:
        fw.fault_now(FaultCode.WATCHDOG, 0)
    elif fw.drive.state is not S.FAULT:
        if fw.dangerflag:
            fw.fault_now(FaultCode.DANGERFLAG, fw.position & 0xFFFFFFFF)
        elif b.external_shutdown:
            fw.fault_now(FaultCode.EXTERNAL_SHUTDOWN, 1)
    if not b.watchdog_tripped:
        b.kick_watchdog()

def actuation(fw: AxisFirmware) -> None:
    """Write one set of three SMPVs (index = slice / 2) to the MSRCs."""
    i = fw.tc - 1 if fw.tc else 15  # tc already advanced by the sequencer
    k = i >> 1
    if k == 0:
        fw._smb_front, fw._smb_back = fw._smb_back, fw._smb_front
    if fw.board.watchdog_tripped:
        return
    f = fw._smb_front
    msrc = fw.board.msrc
    msrc[0] = f[0][k]
    msrc[1] = f[1][k]
    msrc[2] = f[2][k]

def read_resolver(fw: AxisFirmware) -> None:
    fw.rrb[fw._rrb_i] = fw.board.rdc() & 0xFFFF
    fw._rrb_i = (fw._rrb_i + 1) & 3

def process_readings(fw: AxisFirmware) -> None:
    """Low-pass filter: mean of the resolver read buffer, unwrapped around the last position."""
    ref = fw.position16
    acc = 0
    for r in fw.rrb:
        d = (r - ref) & 0xFFFF
        acc += d - 65536 if d >= 32768 else d
    step = int(round(acc / len(fw.rrb)))
    fw.position += step
    fw.position16 = (ref + step) & 0xFFFF

def _decode(fw: AxisFirmware, can_id: int, data: bytes) -> m.Frame | None:
    try:
        return m.decode(can_id, data)
    except DecodeError:
        fw.rx_error(FaultCode.RX_MALFORMED, can_id)
        return None

def get_data(fw: AxisFirmware) -> None:
    """SYNC, DEMAND and MOVE."""
    box = fw.mail.fast
    pdo_on = fw.nmt.operational
    while box and box[0][0] <= fw.now:
        arrived, can_id, data = box.popleft()
        frame = _decode(fw, can_id, data)
        if isinstance(frame, m.Sync):
            if not fw.nmt.offers(Service.SYNC):
                continue
            limit = int(fw.store.get(Ix.SYNC_OVERFLOW)) or 240
            if frame.counter is None:
                fw._sync_count = fw._sync_count % limit + 1
                counter = fw._sync_count
            else:
                counter = frame.counter
            fw.cyclic.on_sync(counter, fw.now, config(fw).period_ticks, limit)
            fw.motion.on_sync(counter, arrived)
            if pdo_on:
                fw._sync_pending = (counter, fw.position)
        elif pdo_on and isinstance(frame, m.Demand):
            pdo.on_demand(fw, frame)
        elif pdo_on and isinstance(frame, m.Move):
            pdo.on_move(fw, frame)

def get_mode(fw: AxisFirmware) -> None:
    """NMT, the master's heartbeat, CONTROL and SDO; then the timeouts."""
    box = fw.mail.slow
    while box and box[0][0] <= fw.now:
        arrived, can_id, data = box.popleft()
        frame = _decode(fw, can_id, data)
        if isinstance(frame, m.Nmt):
            _on_nmt(fw, frame)
        elif isinstance(frame, m.Heartbeat):
            if frame.state != NmtState.INITIALISING:  # a boot-up says nothing of being alive
                fw.hb.seen(arrived)
        elif isinstance(frame, m.Control):
            if fw.nmt.operational:
                pdo.on_control(fw, frame)
        elif isinstance(frame, m.SdoFrame) and fw.nmt.offers(Service.SDO):
            if not fw.sdo.on_request(frame.data, fw.now):
                fw.rx_error(FaultCode.RX_MALFORMED, can_id)
    fw.sdo.poll(fw.now)
    if fw.hb.expired(fw.now):
        if fw.drive.enabled:
            fw.fault_now(FaultCode.HEARTBEAT_LOST, fw.hb.timeout_ticks())
        else:
            fw.emcy.report(FaultCode.HEARTBEAT_LOST, 0, latched=False)
    d = fw.drive
    if (d.state is S.OPERATION_ENABLED and d.mode is Mode.CYCLIC_VOLTAGE and fw.stop is None
            and fw.cyclic.timed_out(fw.now, config(fw).period_ticks)):  # braking needs no DEMAND
        fw.fault_now(FaultCode.DEMAND_TIMEOUT, fw.now - fw.cyclic.last_accepted)

def _on_nmt(fw: AxisFirmware, frame: m.Nmt) -> None:
    was_operational = fw.nmt.operational
    cmd = fw.nmt.command(frame.command, frame.node, fw.node_id)
    if cmd is None:
        return
    if cmd is NmtCommand.RESET_NODE:
        reactions.reset_node(fw)
        return
    if was_operational and not fw.nmt.operational or cmd is NmtCommand.RESET_COMM:
        reactions.leave_operational(fw)
    if cmd is NmtCommand.RESET_COMM:
        fw.store.reset(communication_only=True)
        fw.sdo = SdoServer(fw.node_id, fw.store, fw._send_raw)
        fw.hb.disarm()
        fw._boot_up()

def send_data(fw: AxisFirmware) -> None:
    """FEEDBACK and STATUS for a pending SYNC; the heartbeat when due."""
    pending = fw._sync_pending
    if pending is not None:
        fw._sync_pending = None
        if fw.nmt.operational:
            fw.send_tpdos(*pending)
    if fw.hb.due(fw.now) and fw.nmt.state is not NmtState.INITIALISING:
        fw._send(m.Heartbeat(fw.node_id, int(fw.nmt.state)))

def stop_or_idle(fw: AxisFirmware) -> bool:
    """The part of Application every profile shares (``axis_fw.generic_tasks`` too): a braked stop
    (``axis_fw.stopping``), the quick-stop and fault reactions, and demand 0 outside OPERATION
    ENABLED or under halt. True when it set the demand (the mode's part is then skipped)."""
    st = fw.drive.state
    if fw.stop is not None:  # a braked stop (axis_fw.stopping)
        stopping.step(fw)
        return True
    if st in (S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE):
        fw.demand_request = (fw.motion.update(fw.now, fw.position)
                             if reactions.reaction_step(fw) else 0)
        return True
    if st is not S.OPERATION_ENABLED or stopping.halted(fw):
        fw.demand_request = 0
        return True
    return False


def application(fw: AxisFirmware) -> None:
    """Local IJ controller (Eq 5-4) on the cycloid (Eq 5-3), RotOffset commissioning, holds."""
    if stop_or_idle(fw):
        return
    d = fw.drive
    mode = d.mode
    if mode is Mode.PROFILE_POSITION:
        fw.demand_request = fw.motion.update(fw.now, fw.position)
        _check_following_error(fw)
    elif mode is Mode.CYCLIC_VOLTAGE:
        fw.demand_request = fw.cyclic.voltage
    elif mode is Mode.COMMISSIONING and fw.calibrator is not None:
        commission_step(fw, fw.calibrator)
    else:
        fw.demand_request = 0

def commission_step(fw: AxisFirmware, cal: Calibrator) -> None:
    """One cycle of RotOffset commissioning (appendix B): the fixed field angle, and at the end
    RotOffset (the axis calibrated) or the CALIBRATION_FAILED fault."""
    cal.update(fw.position16)
    fw._fixed_angle = cal.angle16
    if cal.done:
        fw._fixed_angle = None
        fw.calibrator = None
        if cal.failed:
            fw.fault_now(FaultCode.CALIBRATION_FAILED, cal.step)
        else:
            fw.store.set(Ix.ROT_OFFSET, 0, cal.result())
            fw.calibrated = True
    fw.demand_request = 0

def _check_following_error(fw: AxisFirmware) -> None:
    err = int(round(fw.motion.target)) - fw.position
    fw.following_error = err
    cfg = config(fw)
    window = cfg.following_window
    if window == 0xFFFFFFFF or abs(err) <= window:
        fw._following_since = -1
        return
    if fw._following_since < 0:
        fw._following_since = fw.now
    elif fw.now - fw._following_since > cfg.following_timeout:
        fw.fault_now(FaultCode.FOLLOWING_ERROR, err & 0xFFFFFFFF)

def set_limits(fw: AxisFirmware) -> None:
    """Demand limit, and position limits that stop runaway motion."""
    u = fw.demand_request if fw.drive.power is _DRIVE else 0
    cfg = config(fw)
    lim = cfg.demand_limit
    fw.demand_clipped = abs(u) > lim
    if u > lim:
        u = lim
    elif u < -lim:
        u = -lim
    pmin, pmax, margin = cfg.soft_min, cfg.soft_max, cfg.danger_margin
    pos = fw.position
    fw.limit_active = False
    if pos > pmax and u > 0 or pos < pmin and u < 0:
        u = 0
        fw.limit_active = True
    if pos > pmax + margin or pos < pmin - margin:
        fw.dangerflag = True
    fw.demand_applied = u
    fw.motion.ij.applied(float(u))

def phase_demands(fw: AxisFirmware) -> None:
    """Three phase demands from the demand and the field angle -> eight SMPVs each, into the SMB."""
    back = fw._smb_back
    if fw.drive.power is not _DRIVE or not fw.board.outputs_enabled:
        back[0] = back[1] = back[2] = _ZERO_SET
        return
    cfg = config(fw)
    if fw._fixed_angle is not None:
        angle = fw._fixed_angle
        u = min(cfg.cal_demand, cfg.demand_limit)  # commissioning obeys the limit too
    else:
        angle = field_angle(fw.position16, cfg.rot_offset)
        u = fw.demand_applied
    da, db, dc = commutate(u, angle)
    back[0] = smpvs(da)
    back[1] = smpvs(db)
    back[2] = smpvs(dc)
