"""The slice tasks of the generic profile (``axis_fw.generic``): the slice table of
``axis_fw.schedule`` names them as it names ``axis_fw.tasks``; ReadResolver, ProcessReadings,
SetLimits, PhaseDemands and Actuation are those of ``axis_fw.tasks`` (the same control path).

* GetData: SYNC only. At a SYNC in NMT OPERATIONAL the synchronous TPDOs due are built from the
  values at the SYNC (position latched) and SendData sends them.
* GetMode: NMT, the watched heartbeat, SDO and the RPDOs; the boot-up message when the boot time
  is over; after a SYNC the synchronous RPDOs; the controlwords whose
  latency is over; the heartbeat timeout; the event-driven TPDOs.
* Application: a braked stop or a halt (``axis_fw.stopping``) as in ``axis_fw.tasks``; the
  commutation offset search at the first enable, then the mode: pp (the trapezoid and the IJ
  loop), csp (the IJ loop on the target in force), cst (the torque in force as the voltage
  demand), homing and no mode (hold).

As the batched rig requires (``axis_fw.batch``), only GetMode and Application change the outputs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from axis_fw import generic, pdo_map
from axis_fw.tasks import (  # noqa: F401  (the slice table names them in this module too)
    _check_following_error,
    _decode,
    _on_nmt,
    actuation,
    commission_step,
    phase_demands,
    process_readings,
    read_resolver,
    set_limits,
    stop_or_idle,
)
from protocol import messages as m
from protocol.cia402 import DriveState, Mode
from protocol.faults import FaultCode
from protocol.states import NmtState, Service
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.generic import GenericAxisFirmware

S = DriveState


def get_data(fw: GenericAxisFirmware) -> None:
    """SYNC."""
    box = fw.mail.fast
    while box and box[0][0] <= fw.now:
        _, can_id, data = box.popleft()
        frame = _decode(fw, can_id, data)
        if not isinstance(frame, m.Sync) or not fw.nmt.offers(Service.SYNC):
            continue
        fw.sync_seen = True
        if fw.nmt.operational:
            out = pdo_map.sync_tpdos(fw)
            if out:
                fw.tpdo_out = out
                fw._sync_pending = (0, fw.position)


def send_data(fw: GenericAxisFirmware) -> None:
    """The synchronous TPDOs of a SYNC; the heartbeat when due."""
    if fw._sync_pending is not None:
        fw._sync_pending = None
        if fw.nmt.operational:
            for can_id, data in fw.tpdo_out:
                fw._send_raw(can_id, data)
        fw.tpdo_out = []
    if fw.hb.due(fw.now) and fw.nmt.state is not NmtState.INITIALISING:
        fw._send(m.Heartbeat(fw.node_id, int(fw.nmt.state)))


def get_mode(fw: GenericAxisFirmware) -> None:
    """NMT, heartbeat, SDO, RPDOs; boot-up, SYNC-taken values, controlwords, timeouts, event TPDOs."""
    if fw.nmt.state is NmtState.INITIALISING:  # booting: nothing is heard
        fw.mail.clear()
        if fw.now >= fw.boot_at:
            fw.finish_boot()
        return
    box = fw.mail.slow
    while box and box[0][0] <= fw.now:
        arrived, can_id, data = box.popleft()
        ch = pdo_map.rpdos_by_id(fw).get(can_id)
        if ch is not None:
            if fw.nmt.operational:
                pdo_map.on_rpdo(fw, ch, data)
            continue
        frame = _decode(fw, can_id, data)
        if isinstance(frame, m.Nmt):
            _on_nmt(fw, frame)
            if fw.nmt.state is NmtState.INITIALISING:
                return  # a reset: the node boots again
        elif isinstance(frame, m.Heartbeat):
            fw.hb.seen(arrived)
        elif isinstance(frame, m.SdoFrame) and fw.nmt.offers(Service.SDO):
            if not fw.sdo.on_request(frame.data, fw.now):
                fw.rx_error(FaultCode.RX_MALFORMED, can_id)
    fw.sdo.poll(fw.now)
    if fw.sync_seen:
        fw.sync_seen = False
        pdo_map.apply_sync_rpdos(fw)
    cws = fw.controlwords
    while cws and cws[0][0] <= fw.now:
        generic.apply_controlword(fw, cws.popleft()[1])
    if fw.hb.expired(fw.now):
        if fw.drive.enabled:
            fw.fault_now(FaultCode.HEARTBEAT_LOST, fw.hb.timeout_ticks())
        else:
            fw.emcy.report(FaultCode.HEARTBEAT_LOST, 0, latched=False)
    if fw.nmt.operational:
        pdo_map.event_tpdos(fw)


def application(fw: GenericAxisFirmware) -> None:
    """The commutation offset search, then the mode (see the module docstring)."""
    generic.update_velocity(fw)
    d = fw.drive
    if stop_or_idle(fw):  # axis_fw.tasks's: stops, reactions, idle
        if d.state is not S.OPERATION_ENABLED:
            fw.calibrator = None  # a search cut short starts again at the next enable
        return
    if fw.calibrator is not None:
        commission_step(fw, fw.calibrator)
        if fw.calibrator is None and fw.calibrated:  # found: hold here from now on
            fw.motion.hold(float(fw.position), fw.ij_coeffs())
            fw.pp.reset(float(fw.position))
            fw.csp_target = float(fw.position)
        return
    mode = d.mode
    motion = fw.motion
    if mode is Mode.PROFILE_POSITION:
        motion.target = fw.pp.update(fw.now, TICK_HZ)
        fw.demand_request = motion.update(fw.now, fw.position)
        _check_following_error(fw)
    elif mode is Mode.CYCLIC_SYNC_POSITION:
        motion.target = fw.csp_target
        fw.demand_request = motion.update(fw.now, fw.position)
        _check_following_error(fw)
    elif mode is Mode.CYCLIC_SYNC_TORQUE:
        fw.demand_request = fw.cst_torque * generic.COUNTS_PER_PERMILLE
    elif mode is Mode.HOMING:
        fw.demand_request = motion.update(fw.now, fw.position)
    else:
        fw.demand_request = 0
