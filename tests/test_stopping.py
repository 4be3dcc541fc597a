"""Braked stops of one axis (axis_fw/stopping.py), tick by tick, against SPEC.md "Stops": the
option codes' outcomes, standstill judged over five 10 ms windows (never sooner, never while the
resolver moves), the phases braked (equal duties) until standstill, statusword bit 10, and the
NMT reset node that waits for standstill."""

from __future__ import annotations

import struct

from axis_fw.firmware import AxisFirmware
from protocol.cia402 import DriveState
from protocol.timing import TICK_HZ
from tests.helpers import (
    FixedRdc,
    control,
    drive_state,
    enable,
    master_heartbeat,
    nmt,
    sdo_write,
    statusword,
)

MS = TICK_HZ // 1000


def braked(dut: AxisFirmware) -> bool:
    d = dut.board.duties()
    return d is not None and d[0] == d[1] == d[2]


def test_quick_stop_default_brakes_and_stays(dut: AxisFirmware) -> None:
    """0x605A = 6 (default): QUICK STOP ACTIVE, braked; bit 10 only after 50 ms at rest; still
    braked (not off) 0.5 s later; disable voltage (T12) then switches off."""
    enable(dut, mode=0)
    control(dut, 0x02)
    assert drive_state(dut) is DriveState.QUICK_STOP_ACTIVE and braked(dut)
    dut.step(40 * MS)
    assert not statusword(dut) & 0x400
    dut.step(30 * MS)
    assert statusword(dut) & 0x400
    for _ in range(5):
        master_heartbeat(dut)  # the master is alive: no heartbeat loss meanwhile
        dut.step(100 * MS)
    assert drive_state(dut) is DriveState.QUICK_STOP_ACTIVE and braked(dut)
    control(dut, 0x00)
    assert drive_state(dut) is DriveState.SWITCH_ON_DISABLED and dut.board.duties() is None


def test_quick_stop_option_2_ends_at_standstill(dut: AxisFirmware) -> None:
    """0x605A = 2: T12 follows standstill (after 50 ms at rest, before 70 ms)."""
    assert sdo_write(dut, 0x605A, 0, struct.pack("<h", 2)) == 0
    enable(dut, mode=0)
    control(dut, 0x02)
    dut.step(45 * MS)
    assert drive_state(dut) is DriveState.QUICK_STOP_ACTIVE and braked(dut)
    dut.step(25 * MS)
    assert drive_state(dut) is DriveState.SWITCH_ON_DISABLED


def test_option_0_switches_off_at_once(dut: AxisFirmware) -> None:
    """0x605C = 0: disable operation is T5 at once (the arm would coast: the option says so)."""
    assert sdo_write(dut, 0x605C, 0, struct.pack("<h", 0)) == 0
    enable(dut, mode=0)
    control(dut, 0x07)
    assert drive_state(dut) is DriveState.SWITCHED_ON


def test_no_standstill_while_the_resolver_moves(dut: AxisFirmware, rdc: FixedRdc) -> None:
    """Shutdown (T8, 0x605B = 1) while the joint turns 1 count per tick (about 130 deg/s): the
    drive stays in OPERATION ENABLED, braked, as long as it turns; 70 ms after it stops, T8."""
    enable(dut, mode=0)
    control(dut, 0x06)
    for _ in range(200 * MS):
        rdc.value += 1
        dut.tick()
    assert drive_state(dut) is DriveState.OPERATION_ENABLED and braked(dut)
    dut.step(70 * MS)
    assert drive_state(dut) is DriveState.READY_TO_SWITCH_ON and dut.board.duties() is None


def test_reset_node_waits_for_standstill(dut: AxisFirmware) -> None:
    """NMT RESET_NODE with the drive enabled: braked, no boot-up until standstill; then the reset
    (boot-up, SWITCH ON DISABLED, phases off)."""
    enable(dut, mode=0)
    dut.tx.clear()
    nmt(dut, 0x81)
    assert braked(dut) and (0x701, b"\x00") not in dut.tx
    dut.step(70 * MS)
    assert (0x701, b"\x00") in dut.tx
    assert drive_state(dut) is DriveState.SWITCH_ON_DISABLED and dut.board.duties() is None


def test_halt_brakes_while_set(dut: AxisFirmware) -> None:
    """Controlword bit 8 (halt, 0x605D = 1) in OPERATION ENABLED, mode -1: the demand applied is
    0 while it is set, the drive stays enabled."""
    enable(dut, mode=-1)
    dut.on_frame(0x080, b"\x01")
    dut.step(16)
    dut.on_frame(0x201, struct.pack("<hB", 5000, 1))
    dut.step(32)
    assert dut.demand_applied == 5000
    control(dut, 0x10F)
    dut.step(32)
    assert dut.demand_applied == 0 and drive_state(dut) is DriveState.OPERATION_ENABLED
