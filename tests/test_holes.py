"""The protocol holes found when the 1.0 node was tried as a new user would, each closed.

Every test drives the firmware with literal CiA 301 / CiA 402 frames (tests/helpers.py) and reads
the outcome from what the node sends or from its hardware, with statusword states decoded through
python-canopen's CiA 402 masks (an independent reference).
"""

from __future__ import annotations

import struct

from canopen.profiles.p402 import State402

from axis_fw.firmware import AxisFirmware
from protocol.timing import TICK_HZ
from tests.helpers import (
    control,
    demand,
    enable,
    master_heartbeat,
    nmt,
    read_int,
    received,
    sdo_exchange,
    sdo_read,
    sdo_write,
    statusword,
    sync,
)

MS = TICK_HZ // 1000  # ticks per millisecond


def canopen_state(sw: int) -> str:
    """The CiA 402 state name python-canopen reads from a statusword."""
    for name, (mask, bits) in State402.SW_MASK.items():
        if sw & mask == bits:
            return name
    return "UNKNOWN"


def test_stale_demand_is_refused(dut: AxisFirmware) -> None:
    """A DEMAND whose counter is not the last SYNC's (k + 100) is not applied, and is counted."""
    enable(dut, mode=-1)
    sync(dut, 5)
    dut.step(32)
    demand(dut, 3000, 105)
    dut.step(32)
    assert dut.demand_applied == 0
    assert read_int(dut, 0x2009) == 1
    demand(dut, 3000, 5)  # the right counter is applied
    dut.step(32)
    assert dut.demand_applied == 3000


def test_commissioning_obeys_the_demand_limit(dut: AxisFirmware) -> None:
    """With the limit at 1000 counts the phases swing at most 1000/32/8 = 3.9 MSRC counts about 128
    (11-bit amplitude 31, one eighth per SMPV); 1.0 drove [138, 12, 232] with the default 12000."""
    assert sdo_write(dut, 0x2001, 0, struct.pack("<H", 1000)) == 0
    enable(dut, mode=-2, calibrate=False)
    worst = 0
    for _ in range(200):
        dut.step(1)
        worst = max(worst, *(abs(v - 128) for v in dut.board.msrc))
    assert 1 <= worst <= 4


def test_reset_communication_leaves_the_drive_safe(dut: AxisFirmware) -> None:
    """NMT RESET_COMM: boot-up, PRE-OPERATIONAL, and a quick stop: with 0x605A = 6 (default) the
    arm is braked (equal duties) and stays so in QUICK STOP ACTIVE, at standstill (bit 10), until
    a disable voltage (0x6040 by SDO in PRE-OPERATIONAL) switches the stage off."""
    enable(dut, mode=0)
    assert dut.board.outputs_enabled
    nmt(dut, 0x82)
    boot = [d for cid, d in dut.tx if cid == 0x701]
    assert boot and boot[0] == b"\x00"
    dut.step(600 * MS)
    beats = [d for cid, d in dut.tx if cid == 0x701]
    assert beats[-1] == b"\x7f"  # pre-operational
    d = dut.board.duties()
    assert d is not None and d[0] == d[1] == d[2]
    assert canopen_state(statusword(dut)) == "QUICK STOP ACTIVE" and statusword(dut) & 0x400
    assert sdo_write(dut, 0x6040, 0, b"\x00\x00") == 0
    assert not dut.board.outputs_enabled and dut.board.duties() is None
    assert canopen_state(statusword(dut)) == "SWITCH ON DISABLED"


def test_nmt_start_does_not_cancel_a_controlled_stop(dut: AxisFirmware) -> None:
    """Master heartbeat lost: the controlled stop (fault reaction) runs to FAULT even if NMT START
    arrives in the middle of it."""
    enable(dut, mode=1)
    master_heartbeat(dut)
    dut.step(32)
    dut.step(510 * MS)  # consumer timeout 500 ms: fault reaction (hold) begins
    assert canopen_state(statusword(dut)) == "FAULT REACTION ACTIVE"
    nmt(dut, 0x01)
    dut.step(600 * MS)
    assert canopen_state(statusword(dut)) == "FAULT"
    assert read_int(dut, 0x603F) == 0x8130


def test_heartbeat_consumer_armed_by_enabling(dut: AxisFirmware) -> None:
    """No master heartbeat ever: enabling the drive arms the consumer, which trips 500 ms later."""
    enable(dut, mode=1)
    dut.step(400 * MS)
    assert canopen_state(statusword(dut)) == "OPERATION ENABLED"
    dut.step(200 * MS)
    emcy = [d for cid, d in dut.tx if cid == 0x81]
    assert any(struct.unpack_from("<H", d)[0] == 0x8130 for d in emcy)
    assert canopen_state(statusword(dut)) in ("FAULT REACTION ACTIVE", "FAULT")


def test_uncalibrated_axis_cannot_move(dut: AxisFirmware) -> None:
    """Profile position and cyclic voltage are refused (abort 0x08000022) before commissioning, and
    a controlled stop of an uncalibrated axis does not drive it (no hold: the power stage brakes)."""
    nmt(dut, 0x01)
    for mode in (1, -1):
        assert sdo_write(dut, 0x6060, 0, struct.pack("<b", mode)) == 0x08000022
    for cw in (0x06, 0x07, 0x0F):
        control(dut, cw)
    assert canopen_state(statusword(dut)) == "OPERATION ENABLED"
    master_heartbeat(dut)
    dut.step(520 * MS)
    assert canopen_state(statusword(dut)) == "FAULT"  # no hold phase: straight through T13, T14
    assert dut.board.duties() == (0.5, 0.5, 0.5)  # braking at 0 V


def test_demand_timeout_counts_in_the_configured_period(dut: AxisFirmware) -> None:
    """One SYNC and one DEMAND, then silence: with 0x1006 = 10 ms the axis faults after three
    periods (30 ms, checked once per 0.67 ms cycle), not never."""
    assert sdo_write(dut, 0x1006, 0, struct.pack("<I", 10_000)) == 0
    enable(dut, mode=-1)
    sync(dut, 1)
    dut.step(16)
    demand(dut, 3000, 1)
    dut.step(16)
    dut.step(28 * MS)
    assert canopen_state(statusword(dut)) == "OPERATION ENABLED"
    dut.step(4 * MS)
    assert canopen_state(statusword(dut)) == "FAULT"
    assert read_int(dut, 0x2006) == 7  # DEMAND_TIMEOUT


def test_unknown_nmt_command_is_counted_and_reported(dut: AxisFirmware) -> None:
    """NMT command 7 is malformed: 0x2005 counts it and an EMCY 0x8200 names id 0x000."""
    dut.on_frame(0x000, b"\x07\x00")
    dut.step(32)
    emcy = [d for cid, d in received_raw(dut) if cid == 0x81]
    assert emcy and struct.unpack("<HBBI", emcy[0]) == (0x8200, 0x11, 6, 0x000)
    assert read_int(dut, 0x2005) == 1


def test_unknown_command_specifier_is_aborted(dut: AxisFirmware) -> None:
    """An SDO request with command specifier 7 gets abort 0x05040001 (CiA 301), index echoed."""
    resp = sdo_exchange(dut, bytes.fromhex("e0 00 10 00 00 00 00 00"))
    assert resp == bytes.fromhex("80 00 10 00 01 00 04 05")


def test_fault_brakes_and_disabled_floats(dut: AxisFirmware) -> None:
    """The power stage follows one definition: floating when switch on disabled, all phases at the
    same duty (0 V) in FAULT."""
    assert dut.board.duties() is None
    enable(dut, mode=0)
    dut.board.external_shutdown = True
    dut.step(32)
    assert canopen_state(statusword(dut)) == "FAULT"
    assert dut.board.duties() == (0.5, 0.5, 0.5)
    dut.board.external_shutdown = False
    control(dut, 0x80)
    assert canopen_state(statusword(dut)) == "SWITCH ON DISABLED"
    assert dut.board.duties() is None
    assert isinstance(sdo_read(dut, 0x1001), bytes)
    received(dut)


def received_raw(dut: AxisFirmware) -> list[tuple[int, bytes]]:
    out = list(dut.tx)
    dut.tx.clear()
    return out
