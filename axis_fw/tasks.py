"""The thesis's tasks (5.1.2, Table 5.1), one function each, run by the slice table of ``schedule``.

Tasks talk only through the firmware's attributes (the thesis's global variables) and the board.

The control path's arithmetic and decisions are plain functions of numbers (:func:`filter_readings`,
:func:`following_error`, :func:`limit_demand`, :func:`phase_codes`, and those they call in
``motion``, ``local_control``, ``calibration``, ``commutation`` and ``sine_table``): the tasks
here call them on the firmware's attributes, and the compiled quiet slices
(``axis_fw.quiet_cycle``, run by ``hil.quiet_run``) call the very same functions compiled on
their packed state. A change to one of them changes both paths.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

from axis_fw import pdo, reactions, stopping
from axis_fw.commutation import field_angle
from axis_fw.commutation import phase_demands as commutate
from axis_fw.sdo_server import SdoServer
from axis_fw.sine_table import TABLE as SINE_ROM
from axis_fw.submodulation import D_ZERO, SMPV_TABLE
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
    """Check Dangerflag / external shutdown / watchdog, then trigger the watchdog. (Compiled
    slices run only where it finds nothing: ``quiet_cycle.quiet_limit``; ``batch`` calls it
    where a condition is set.)"""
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
    """Write one set of three SMPVs (index = slice / 2) to the MSRCs (:func:`write_set`); set 0
    swaps the buffers first. Compiled: ``quiet_cycle.run_slice`` swaps the buffers' codes at
    ``SWAP_SLICE``, the MSRCs follow in ``quiet_cycle.unpack`` and, for the plant,
    ``hil.quiet_run._duties``; ``batch.run_slices`` inlines it."""
    i = fw.tc - 1 if fw.tc else 15  # tc already advanced by the sequencer
    k = i >> 1
    if k == 0:
        fw._smb_front, fw._smb_back = fw._smb_back, fw._smb_front
    if fw.board.watchdog_tripped:
        return
    write_set(fw.board.msrc, fw._smb_front, k)

def write_set(msrc: list[int], front: list[tuple[int, ...]], k: int) -> None:
    """Actuation's write: SMPV set ``k`` (0..7) of the ``front`` buffer's three phases to the MSRCs
    (``axis_fw.batch`` and ``quiet_cycle.unpack`` write the same way)."""
    msrc[0] = front[0][k]
    msrc[1] = front[1][k]
    msrc[2] = front[2][k]

def read_resolver(fw: AxisFirmware) -> None:
    """One RDC reading into the read buffer (compiled: ``quiet_cycle.run_slice`` in
    ``READ_SLICES``, the reading from ``hil.quiet_run``'s plant)."""
    fw.rrb[fw._rrb_i] = fw.board.rdc() & 0xFFFF
    fw._rrb_i = (fw._rrb_i + 1) & 3

def filter_readings(position: int, position16: int, rrb: Sequence[int]) -> tuple[int, int]:
    """Low-pass filter: the mean of the resolver read buffer ``rrb`` [16-bit counts], unwrapped
    around the last position; returns the new (position, position16) [counts]. Compiled in
    ``quiet_cycle.run_slice`` (the read buffer as an array)."""
    acc = 0
    for r in rrb:
        d = (r - position16) & 0xFFFF
        acc += d - 65536 if d >= 32768 else d
    step = int(round(acc / len(rrb)))
    return position + step, (position16 + step) & 0xFFFF

def process_readings(fw: AxisFirmware) -> None:
    """Low-pass filter of the resolver read buffer (:func:`filter_readings`, which
    ``quiet_cycle.run_slice`` runs compiled at ``PROCESS_SLICE``)."""
    fw.position, fw.position16 = filter_readings(fw.position, fw.position16, fw.rrb)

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
    """Local IJ controller (Eq 5-4) on the cycloid (Eq 5-3), RotOffset commissioning, holds.
    Compiled: ``quiet_cycle._application`` for profile position (``motion.profile_step`` and
    :func:`following_error`), cyclic voltage, a commissioning cycle inside a settling window and
    demand 0; a stop, a halt, a fault and a window's end stay here (``quiet_cycle.refuses``,
    ``quiet_cycle._kind``)."""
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
    RotOffset (the axis calibrated) or the CALIBRATION_FAILED fault. (``Calibrator.update``'s
    cycle inside a window is ``calibration.accumulate`` and ``ramp_angle``, which
    ``quiet_cycle._application`` runs compiled.)"""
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

def following_error(target: float, position: int, window: int, since: int, now: int,
                    timeout: int) -> tuple[int, int, bool]:
    """The following-error check at tick ``now`` (0x6065 ``window`` [counts], 0xFFFFFFFF: off;
    0x6066 ``timeout`` [ticks]): (the error [counts], the tick it has been outside the window
    since, -1 inside, and whether it has lasted strictly longer than the timeout: the fault).
    Compiled in ``quiet_cycle._application`` and ``quiet_cycle.refuses`` (which leaves a faulting
    cycle to the Python tasks)."""
    err = int(round(target)) - position
    if window == 0xFFFFFFFF or abs(err) <= window:
        return err, -1, False
    if since < 0:
        return err, now, False
    return err, since, now - since > timeout

def _check_following_error(fw: AxisFirmware) -> None:
    """:func:`following_error` on the reference; the FOLLOWING_ERROR fault when it says so."""
    cfg = config(fw)
    err, fw._following_since, fault = following_error(
        fw.motion.target, fw.position, cfg.following_window, fw._following_since, fw.now,
        cfg.following_timeout)
    fw.following_error = err
    if fault:
        fw.fault_now(FaultCode.FOLLOWING_ERROR, err & 0xFFFFFFFF)

def limit_demand(request: int, driving: bool, position: int, demand_limit: int, soft_min: int,
                 soft_max: int, danger_margin: int) -> tuple[int, bool, bool, bool]:
    """SetLimits on a demand [counts]: 0 unless the power stage drives, clipped to +-0x2001; 0 if
    it would drive further past a soft limit (0x607D); returns (the demand applied, clipped, held
    at a soft limit, past a soft limit by more than the margin 0x2002: Dangerflag). Compiled in
    ``quiet_cycle._limits_and_phases``."""
    u = request if driving else 0
    clipped = abs(u) > demand_limit
    if u > demand_limit:
        u = demand_limit
    elif u < -demand_limit:
        u = -demand_limit
    active = False
    if position > soft_max and u > 0 or position < soft_min and u < 0:
        u = 0
        active = True
    danger = position > soft_max + danger_margin or position < soft_min - danger_margin
    return u, clipped, active, danger

def set_limits(fw: AxisFirmware) -> None:
    """Demand limit, and position limits that stop runaway motion (:func:`limit_demand`, which
    ``quiet_cycle._set_limits`` runs compiled)."""
    cfg = config(fw)
    u, fw.demand_clipped, fw.limit_active, danger = limit_demand(
        fw.demand_request, fw.drive.power is _DRIVE, fw.position, cfg.demand_limit, cfg.soft_min,
        cfg.soft_max, cfg.danger_margin)
    if danger:
        fw.dangerflag = True
    fw.demand_applied = u
    fw.motion.ij.applied(float(u))

def phase_codes(on: bool, fixed_angle: int, applied: int, position16: int, rot_offset: int,
                cal_demand: int, demand_limit: int,
                table: Sequence[int] = SINE_ROM) -> tuple[int, int, int]:
    """PhaseDemands' three 11-bit phase codes: 0 V unless ``on`` (the stage drives and the outputs
    are enabled); at a commissioning's ``fixed_angle`` (-1: none) the commissioning demand within
    the demand limit, else the ``applied`` demand at the rotor's field angle (5.1.2). ``table``:
    the sine ROM (an array in ``quiet_cycle._limits_and_phases``, which compiles this)."""
    if not on:
        return D_ZERO, D_ZERO, D_ZERO
    if fixed_angle >= 0:
        return commutate(min(cal_demand, demand_limit), fixed_angle, table)
    return commutate(applied, field_angle(position16, rot_offset), table)

def phase_demands(fw: AxisFirmware) -> None:
    """Three phase demands from the demand and the field angle -> eight SMPVs each, into the SMB
    (:func:`phase_codes`, which ``quiet_cycle._phase_demands`` runs compiled; the SMPVs of a
    code: Table 5.2, ``SMPV_TABLE``)."""
    cfg = config(fw)
    fixed = fw._fixed_angle
    da, db, dc = phase_codes(fw.drive.power is _DRIVE and fw.board.outputs_enabled,
                             -1 if fixed is None else fixed, fw.demand_applied, fw.position16,
                             cfg.rot_offset, cfg.cal_demand, cfg.demand_limit)
    back = fw._smb_back
    back[0] = SMPV_TABLE[da]
    back[1] = SMPV_TABLE[db]
    back[2] = SMPV_TABLE[dc]
