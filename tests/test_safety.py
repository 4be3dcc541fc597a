"""Safety: watchdog, Dangerflag, external shutdown, limits, heartbeat-loss stop, fault latching.

Times are checked on both sides of each limit (a three-period timeout is told from a two-period
one), and states are read through python-canopen's CiA 402 statusword masks.
"""

from __future__ import annotations

import struct

import pytest
from canopen.profiles.p402 import State402

from axis_fw.board import WATCHDOG_TICKS
from axis_fw.firmware import AxisFirmware
from protocol.timing import TICK_HZ
from tests.helpers import (
    FixedRdc,
    control,
    demand,
    enable,
    master_heartbeat,
    nmt,
    read_int,
    sdo_write,
    statusword,
    sync,
)

MS = TICK_HZ // 1000


def state(dut: AxisFirmware) -> str:
    sw = statusword(dut)
    return next(n for n, (mask, bits) in State402.SW_MASK.items() if sw & mask == bits)


def emcy_codes(dut: AxisFirmware) -> list[int]:
    return [struct.unpack_from("<H", d)[0] for cid, d in dut.tx if cid == 0x80 + dut.node_id]


def test_watchdog_trips_when_the_task_table_stops(dut: AxisFirmware) -> None:
    """A stalled task table stops kicking the watchdog (48 ticks, 2 ms); the hardware forces 0 V,
    the firmware latches WATCHDOG (EMCY 0x6010) when it runs again."""
    enable(dut, mode=0)
    dut.inject_stall(WATCHDOG_TICKS - 2)
    dut.step(WATCHDOG_TICKS)
    assert not dut.board.watchdog_tripped  # a short hiccup is tolerated
    dut.board.msrc[:] = [m + 40 for m in dut.board.msrc]  # the duties the stalled task left
    dut.inject_stall(WATCHDOG_TICKS + 10)
    dut.step(WATCHDOG_TICKS + 5)
    assert dut.board.watchdog_tripped
    assert dut.board.duties() == (0.5, 0.5, 0.5)  # all phases at 0 V
    dut.step(40)
    assert 0x6010 in emcy_codes(dut)
    assert state(dut) == "FAULT" and read_int(dut, 0x2006) == 1


def test_fault_latches_until_a_fault_reset(dut: AxisFirmware) -> None:
    """External shutdown latches FAULT; NMT START and enable commands do not clear it; the
    controlword's bit 7 edge does (T15), with the error-reset EMCY 0x0000."""
    enable(dut, mode=0)
    dut.board.external_shutdown = True
    dut.step(2)
    dut.board.external_shutdown = False
    nmt(dut, 0x01)
    for cw in (0x06, 0x07, 0x0F):
        control(dut, cw)
    assert state(dut) == "FAULT" and read_int(dut, 0x603F) == 0x9000
    control(dut, 0x80)
    assert state(dut) == "SWITCH ON DISABLED" and read_int(dut, 0x603F) == 0
    dut.tx.clear()
    dut.board.external_shutdown = True
    dut.step(2)
    dut.board.external_shutdown = False
    control(dut, 0x00)
    assert emcy_codes(dut) == [0x9000]


def test_reset_refused_while_shutdown_request_stands(dut: AxisFirmware) -> None:
    enable(dut, mode=0)
    dut.board.external_shutdown = True
    dut.step(2)
    control(dut, 0x00)
    control(dut, 0x80)
    assert state(dut) == "FAULT"
    dut.board.external_shutdown = False
    control(dut, 0x00)
    control(dut, 0x80)
    assert state(dut) == "SWITCH ON DISABLED"


def _voltage_demand(dut: AxisFirmware, u: int, counter: int) -> None:
    sync(dut, counter)
    dut.step(16)
    demand(dut, u, counter)
    dut.step(32)


def test_demand_limit(dut: AxisFirmware) -> None:
    """The default limit is chapter 5's 26000 counts (errata 20); a smaller one written is obeyed."""
    enable(dut, mode=-1)
    _voltage_demand(dut, 30000, 1)
    assert dut.demand_applied == 26000 and dut.demand_clipped
    _voltage_demand(dut, -1000, 2)
    assert dut.demand_applied == -1000 and not dut.demand_clipped
    assert sdo_write(dut, 0x2001, 0, struct.pack("<H", 500)) == 0
    _voltage_demand(dut, -1000, 3)
    assert dut.demand_applied == -500


@pytest.mark.parametrize("side", [1, -1], ids=["max", "min"])
def test_position_limit_stops_outward_demand(dut: AxisFirmware, rdc: FixedRdc, side: int) -> None:
    """Beyond +170 deg (30948 counts, 0x607D:02) or -170 deg (0x607D:01) an outward demand is
    blocked, inward allowed."""
    enable(dut, mode=-1)
    rdc.value = (side * (30948 + 100)) & 0xFFFF
    dut.step(64)
    assert dut.position == side * (30948 + 100)
    _voltage_demand(dut, side * 5000, 1)
    assert dut.demand_applied == 0 and dut.limit_active
    _voltage_demand(dut, -side * 5000, 2)
    assert dut.demand_applied == -side * 5000 and not dut.limit_active


def test_dangerflag_far_beyond_the_limit_shuts_down(dut: AxisFirmware, rdc: FixedRdc) -> None:
    """More than the danger margin (910 counts, 5 deg) beyond a soft limit: DANGERFLAG, 0xFF01."""
    enable(dut, mode=0)
    for p in range(0, 30948 + 900, 2000):
        rdc.value = p
        dut.step(16)
    rdc.value = 30948 + 900
    dut.step(64)
    assert state(dut) == "OPERATION ENABLED"  # inside the margin
    rdc.value = 30948 + 920
    dut.step(64)
    assert 0xFF01 in emcy_codes(dut)
    assert state(dut) == "FAULT"


def test_heartbeat_loss_forces_a_controlled_stop(dut: AxisFirmware) -> None:
    """The consumer timeout is 500 ms: at 490 ms without a heartbeat the drive runs, at 510 ms it
    holds its position (FAULT REACTION ACTIVE, EMCY 0x8130) for 0x200A = 500 ms, then FAULT."""
    enable(dut, mode=1)
    master_heartbeat(dut)
    dut.step(32)
    dut.step(400 * MS)
    master_heartbeat(dut)  # heartbeats keep it alive
    dut.step(490 * MS)
    assert state(dut) == "OPERATION ENABLED"
    dut.step(20 * MS)
    assert 0x8130 in emcy_codes(dut)
    assert state(dut) == "FAULT REACTION ACTIVE"
    dut.step(450 * MS)
    assert state(dut) == "FAULT REACTION ACTIVE"
    dut.step(60 * MS)
    assert state(dut) == "FAULT" and read_int(dut, 0x2006) == 4


def test_demand_timeout_is_three_periods(dut: AxisFirmware) -> None:
    """With 0x1006 = 10 ms, 25 ms without a DEMAND is tolerated and 31 ms is not."""
    enable(dut, mode=-1)
    for c in range(1, 4):
        _voltage_demand(dut, 0, c)
        dut.step(10 * MS - 48)
    dut.step(25 * MS - 10 * MS)
    assert state(dut) == "OPERATION ENABLED"
    dut.step(6 * MS)
    assert state(dut) == "FAULT" and read_int(dut, 0x2006) == 7


def test_outputs_follow_the_drive_state(dut: AxisFirmware) -> None:
    """Floating until the drive is enabled; at 0 V (equal duties) when enabled with no mode."""
    dut.step(64)
    assert dut.board.duties() is None
    nmt(dut, 0x01)
    control(dut, 0x06)
    control(dut, 0x07)
    assert dut.board.duties() is None  # switched on: the drive function is still off
    control(dut, 0x0F)
    dut.step(32)
    assert dut.board.duties() == (0.5, 0.5, 0.5)
