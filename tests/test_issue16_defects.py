"""The three small defects of issue 16: 0x2005 survives no NMT reset node; a frame on one of the
node's own transmit ids from someone else is counted and reported; a boot-up heartbeat (state 0)
from the master is not a sign of life."""

from __future__ import annotations

import struct

import can

from axis_fw.firmware import AxisFirmware
from hil.rig import Rig
from protocol.timing import TICK_HZ
from tests.helpers import enable, master_heartbeat, nmt, read_int

MS = TICK_HZ // 1000


def test_rx_error_count_returns_to_0_on_reset_node(dut: AxisFirmware) -> None:
    """SPEC: NMT RESET_NODE restores every object's default; 0x2005 (default 0) included. Two
    unknown frames count 2, the reset makes it 0 again; reset communication keeps it (0x2005 is
    not in 0x1000..0x1FFF)."""
    dut.on_frame(0x501, bytes(8))
    dut.on_frame(0x501, bytes(8))
    dut.step(32)
    assert read_int(dut, 0x2005) == 2
    nmt(dut, 0x82)
    assert read_int(dut, 0x2005) == 2
    nmt(dut, 0x81)
    assert read_int(dut, 0x2005) == 0


def test_boot_up_heartbeat_is_not_alive(dut: AxisFirmware) -> None:
    """A master heartbeat carrying state 0 (boot-up) neither arms nor feeds the consumer: with only
    boot-ups every 100 ms, the enabled drive loses its master 500 ms after the last real heartbeat
    (FAULT REACTION ACTIVE, EMCY 0x8130); with state 5 it would not."""
    enable(dut, mode=0)
    master_heartbeat(dut)
    dut.step(32)
    for _ in range(6):
        dut.on_frame(0x77F, b"\x00")
        dut.step(100 * MS)
    assert read_int(dut, 0x2006) == 4  # HEARTBEAT_LOST latched
    fresh = AxisFirmware(1)
    fresh.board.rdc = dut.board.rdc
    enable(fresh, mode=0)
    master_heartbeat(fresh)
    for _ in range(6):
        master_heartbeat(fresh)
        fresh.step(100 * MS)
    assert read_int(fresh, 0x2006) == 0


def test_foreign_frame_on_own_id_is_counted_and_reported() -> None:
    """On the rig: frames on axis 1's transmit ids (0x181, 0x281, 0x081, 0x581, 0x701) sent by
    another participant reach axis 1, which counts each in 0x2005 and reports it by EMCY
    RX_MALFORMED (0x8200, fault 6, info = the id); axis 2 counts none of them, and neither axis
    counts the other's frames."""
    buses = [can.Bus(interface="virtual", channel="i16-own") for _ in range(2)]
    other = can.Bus(interface="virtual", channel="i16-own", receive_own_messages=False)
    try:
        rig = Rig(buses)
        rig.run_for(0.05)
        assert [fw.rx_errors for fw in rig.firmwares] == [0, 0]  # boot-ups of each other: fine
        ids = (0x181, 0x281, 0x081, 0x581, 0x701)
        for cid in ids:
            other.send(can.Message(arbitration_id=cid, data=bytes(8), is_extended_id=False))
        rig.drain()
        rig.run_for(0.05)
        assert [fw.rx_errors for fw in rig.firmwares] == [len(ids), 0]
        infos = []
        while (msg := other.recv(timeout=0.0)) is not None:
            if msg.arbitration_id == 0x81:
                code, _, fault, info = struct.unpack("<HBBI", bytes(msg.data))
                assert (code, fault) == (0x8200, 6)
                infos.append(info)
        assert infos and set(infos) <= set(ids)
    finally:
        for b in (*buses, other):
            b.shutdown()
