"""The node's PDOs, with the fixed mapping of ``protocol.dictionary.PDOS``.

TPDOs (FEEDBACK and STATUS) answer every SYNC in NMT OPERATIONAL; RPDOs (DEMAND, CONTROL, MOVE)
are processed in NMT OPERATIONAL only, as CiA 301 says, and are otherwise dropped unseen.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from axis_fw import reactions, stopping
from protocol import messages as m
from protocol.cia402 import DriveState, Mode
from protocol.dictionary import AxisFlag, Ix
from protocol.faults import FaultCode

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware


def flags(fw: AxisFirmware) -> int:
    """0x2011. The DEMAND_HELD bits only in mode -1 with the operation enabled, where DEMANDs are
    applied."""
    cyc = fw.cyclic
    cyclic = fw.drive.state is DriveState.OPERATION_ENABLED and fw.drive.mode is Mode.CYCLIC_VOLTAGE
    return ((AxisFlag.CALIBRATED if fw.calibrated else 0)
            | (AxisFlag.DEMAND_CLIPPED if fw.demand_clipped else 0)
            | (AxisFlag.LIMIT_ACTIVE if fw.limit_active else 0)
            | (AxisFlag.MOVE_DONE if fw.motion.done else 0)
            | (AxisFlag.DEMAND_HELD if cyclic and cyc.held else 0)
            | (AxisFlag.DEMAND_HELD_BEFORE if cyclic and cyc.held_before else 0))


def statusword(fw: AxisFirmware) -> int:
    """0x6041 from the drive state and the mode-specific bits."""
    d = fw.drive
    mode = d.mode
    bit12 = bit13 = False
    if mode is Mode.PROFILE_POSITION:
        bit12 = not fw.motion.done
        bit13 = fw.fault is FaultCode.FOLLOWING_ERROR
    elif mode is Mode.CYCLIC_VOLTAGE:
        bit12 = fw.cyclic.followed
    elif mode is Mode.COMMISSIONING:
        bit12 = fw.calibrated
        bit13 = fw.fault is FaultCode.CALIBRATION_FAILED
    # bit 10: during a braked stop (quick stop, a braked transition) "at standstill" (CiA 402);
    # else profile position's "target reached"
    reached = (stopping.standstill(fw) if fw.stop is not None
               else mode is Mode.PROFILE_POSITION and fw.motion.done)
    return d.statusword(fw.calibrated, reached,
                        fw.demand_clipped or fw.limit_active, bit12, bit13)


def tpdos(fw: AxisFirmware, counter: int, position: int) -> tuple[m.Frame, m.Frame]:
    """FEEDBACK (TPDO1) and STATUS (TPDO2) for the SYNC with ``counter``."""
    n = fw.node_id
    return (m.Feedback(n, statusword(fw), position, counter, flags(fw)),
            m.Status(n, max(-32768, min(32767, fw.demand_applied)), int(fw.drive.mode),
                     int(fw.store.get(Ix.ERROR_CODE))))


def on_demand(fw: AxisFirmware, frame: m.Demand) -> None:
    fw.store.set(Ix.VOLTAGE_DEMAND, 0, frame.voltage)
    fw.store.set(Ix.DEMAND_COUNTER, 0, frame.counter)
    if fw.drive.state is DriveState.OPERATION_ENABLED and fw.drive.mode is Mode.CYCLIC_VOLTAGE:
        fw.cyclic.on_demand(frame.counter, frame.voltage, fw.now)


def on_move(fw: AxisFirmware, frame: m.Move) -> None:
    st = fw.store
    st.set(Ix.TARGET_POSITION, 0, frame.target)
    st.set(Ix.MOVE_DURATION, 0, max(1, frame.duration_ms))
    st.set(Ix.MOVE_START, 0, frame.start_counter)
    if fw.drive.state is DriveState.OPERATION_ENABLED and fw.drive.mode is Mode.PROFILE_POSITION:
        fw.motion.request(frame.target, max(1, frame.duration_ms), frame.start_counter, fw.now)


def on_control(fw: AxisFirmware, frame: m.Control) -> None:
    reactions.controlword(fw, frame.controlword)
