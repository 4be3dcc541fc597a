"""What the drive does on each CiA 402 transition: entry actions, quick stop and fault reactions.

Every state change of the drive goes through :func:`apply` (which asks ``Drive.event``, and so the
one transition table), so the power stage, the local controller and the heartbeat consumer always
follow the state.

* Entering OPERATION ENABLED holds the present position (profile position), restarts the demand
  timeout (mode -1) and arms the heartbeat consumer.
* Quick stop (T11), by controlword or because NMT left OPERATIONAL: with option code 2 (0x605A) a
  calibrated axis holds its position with the local controller for 0x200A ms, then T12; with option
  code 0, or uncalibrated, T12 at once (power stage off).
* Fault (T13): master-heartbeat loss on a calibrated, enabled axis holds the position for 0x200A ms
  (the controlled stop), then T14; every other fault brakes at once (all phases at 0 V) and T14.
* Fault reset (T15) only once the cause is gone (no external shutdown request).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from protocol.cia402 import (
    SWITCHING_ON,
    TRANSITIONS,
    DriveState,
    Event,
    Mode,
    PowerStage,
    command_of,
)
from protocol.dictionary import Ix
from protocol.faults import FaultCode, latches
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware

S = DriveState


def initialise(fw: AxisFirmware) -> None:
    """T1 at the end of power-up."""
    apply(fw, Event.INIT_DONE)


def apply(fw: AxisFirmware, ev: Event) -> str | None:
    """One drive event, then the entry actions of the state reached."""
    before = fw.drive.state
    number = fw.drive.event(ev, fw.nmt.operational)
    if number is None:
        return None
    after = fw.drive.state
    fw.board.outputs_enabled = fw.drive.power is not PowerStage.OFF
    if after is S.OPERATION_ENABLED:
        fw.motion.hold(float(fw.position), fw.ij_coeffs())
        fw.cyclic.restart(fw.now)
        fw.hb.arm(fw.now)
    elif after is S.QUICK_STOP_ACTIVE:
        _quick_stop(fw)
    elif after is S.FAULT:
        fw.zero_outputs()
    if before in (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE) and after is not S.OPERATION_ENABLED:
        fw.calibrator = None
        fw._fixed_angle = None
    return number


def controlword(fw: AxisFirmware, value: int) -> None:
    """A controlword from the CONTROL RPDO or an SDO write of 0x6040."""
    d = fw.drive
    prev = device_control(fw, value)
    # profile position: bit 4 rising edge starts a move to 0x607A in 0x2030 ms
    if (value & 0x10 and not prev & 0x10 and d.state is S.OPERATION_ENABLED
            and d.mode is Mode.PROFILE_POSITION):
        st = fw.store
        fw.motion.start(int(st.get(Ix.TARGET_POSITION)), int(st.get(Ix.MOVE_DURATION)), fw.now)


def device_control(fw: AxisFirmware, value: int) -> int:
    """The device control part of a controlword (CiA 402 state machine commands); returns the
    controlword before it."""
    d = fw.drive
    prev = d.controlword
    d.controlword = value
    ev = command_of(value, prev)
    if ev is Event.FAULT_RESET and d.state is S.FAULT and fw.board.external_shutdown:
        ev = None  # the cause stands: the reset edge is spent, the fault stays
    if ev is not None:
        before = d.state
        if apply(fw, ev) is not None and before is S.FAULT:
            _fault_reset(fw)
    return prev


def switches_on_outside_operational(fw: AxisFirmware, value: int) -> bool:
    """A controlword written over SDO outside NMT OPERATIONAL that asks a switching-on transition
    (T3, T3+T4, T4): refused with 0x08000022 (issue 15 item 7; the other commands are acted on)."""
    if fw.nmt.operational:
        return False
    ev = command_of(value, fw.drive.controlword)
    hit = TRANSITIONS.get((fw.drive.state, ev)) if ev is not None else None
    return hit is not None and hit[1] in SWITCHING_ON


def leave_operational(fw: AxisFirmware) -> None:
    """NMT left OPERATIONAL (STOP, ENTER_PREOP, a reset): a quick stop for the drive."""
    apply(fw, Event.QUICK_STOP)


def hold_ticks(fw: AxisFirmware) -> int:
    return int(fw.store.get(Ix.STOP_HOLD_MS)) * TICK_HZ // 1000


def _quick_stop(fw: AxisFirmware) -> None:
    if int(fw.store.get(Ix.QUICK_STOP_OPTION)) == 2 and fw.calibrated:
        fw.motion.hold(float(fw.position), fw.ij_coeffs())
        fw.drive.hold_until = fw.now + hold_ticks(fw)
    else:
        apply(fw, Event.QUICK_STOP_DONE)


def fault(fw: AxisFirmware, code: FaultCode, info: int) -> None:
    """A fault: warnings send an EMCY only; latching faults take the drive to FAULT."""
    if not latches(int(code)):
        fw.emcy.warn(code, info, fw.now)
        return
    d = fw.drive
    if d.state is S.FAULT:
        return  # already latched
    was_enabled = d.enabled
    fw.fault = code
    fw.store.set(Ix.FAULT_CODE, 0, int(code))
    fw.emcy.report(code, info, latched=True)
    if d.state is S.FAULT_REACTION_ACTIVE:  # a second fault during a controlled stop: brake now
        apply(fw, Event.REACTION_DONE)
        return
    apply(fw, Event.FAULT)
    if code is FaultCode.HEARTBEAT_LOST and was_enabled and fw.calibrated:
        fw.motion.hold(float(fw.position), fw.ij_coeffs())
        d.hold_until = fw.now + hold_ticks(fw)
    else:
        fw.zero_outputs()
        apply(fw, Event.REACTION_DONE)


def reaction_step(fw: AxisFirmware) -> bool:
    """In QUICK STOP ACTIVE or FAULT REACTION ACTIVE: finish the hold when it is due.
    Returns True while the hold goes on (the local controller must run)."""
    d = fw.drive
    if fw.now < d.hold_until:
        return True
    apply(fw, Event.QUICK_STOP_DONE if d.state is S.QUICK_STOP_ACTIVE else Event.REACTION_DONE)
    return False


def _fault_reset(fw: AxisFirmware) -> None:
    fw.board.reset()
    fw.board.outputs_enabled = False
    fw.dangerflag = False
    fw.fault = FaultCode.NONE
    fw.store.set(Ix.FAULT_CODE, 0, 0)
    fw.emcy.error_reset()
