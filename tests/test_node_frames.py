"""What the node puts on the wire, byte for byte, written from CiA 301 / CiA 402 and SPEC.md."""

from __future__ import annotations

from axis_fw.firmware import AxisFirmware
from tests.helpers import FixedRdc, demand, enable, nmt, read_int, sync


def test_boot_up_and_heartbeats(rdc: FixedRdc) -> None:
    """Boot-up 0x701 [00] at power-up; then 0x701 [7F] every 100 ms in PRE-OPERATIONAL, [05] in
    OPERATIONAL, [04] in STOPPED."""
    dut = AxisFirmware(1)
    assert dut.tx == [(0x701, b"\x00")]
    dut.tx.clear()
    dut.step(2400 + 16)
    assert dut.tx == [(0x701, b"\x7f")]
    nmt(dut, 0x01)
    dut.tx.clear()
    dut.step(2400)
    assert dut.tx == [(0x701, b"\x05")]
    nmt(dut, 0x02)
    dut.tx.clear()
    dut.step(2400)
    assert dut.tx == [(0x701, b"\x04")]


def test_tpdos_answer_a_sync(dut: AxisFirmware, rdc: FixedRdc) -> None:
    """Mode -1, enabled, calibrated, at 1000 counts; SYNC 7 -> FEEDBACK 0x181
    [37 03 | e8 03 00 00 | 07 | 09]: statusword 0x0337 (operation enabled 0x37, remote 0x200,
    calibrated 0x100), position 1000, counter 7, flags calibrated + move done; STATUS 0x281
    [00 00 | ff | 00 00]: demand 0, mode -1, no error."""
    rdc.value = 1000
    enable(dut, mode=-1)
    dut.step(64)
    dut.tx.clear()
    sync(dut, 7)
    dut.step(16)
    pdos = [(cid, d) for cid, d in dut.tx if cid in (0x181, 0x281)]
    assert pdos == [(0x181, bytes.fromhex("37 03 e8 03 00 00 07 09")),
                    (0x281, bytes.fromhex("00 00 ff 00 00"))]


def test_emcy_of_an_external_shutdown(dut: AxisFirmware) -> None:
    """EMCY 0x081 [00 90 | 81 | 03 | 01 00 00 00]: error code 0x9000, error register 0x81 (generic +
    manufacturer), fault 3 (EXTERNAL_SHUTDOWN), info 1."""
    enable(dut, mode=0)
    dut.board.external_shutdown = True
    dut.step(2)
    assert [(c, d) for c, d in dut.tx if c == 0x81] == [(0x81, bytes.fromhex("00 90 81 03 01 00 00 00"))]


def _period(dut: AxisFirmware, counter: int, voltage: int | None, demand_counter: int | None = None,
            sync_lost: bool = False) -> list[tuple[int, bytes]]:
    """One 10 ms period (0x1006 default, 240 ticks): the SYNC (unless lost), then the DEMAND
    (none: lost) for ``demand_counter`` (default: this SYNC's). The TPDOs sent."""
    dut.tx.clear()
    if not sync_lost:
        sync(dut, counter)
    dut.step(40)
    out = [(cid, d) for cid, d in dut.tx if cid in (0x181, 0x281)]
    if voltage is not None:
        demand(dut, voltage, counter if demand_counter is None else demand_counter)
    dut.step(200)
    return out


def _flags(tpdos: list[tuple[int, bytes]]) -> list[int]:
    return [d[7] for cid, d in tpdos if cid == 0x181]


def test_feedback_says_a_demand_was_held(dut: AxisFirmware, rdc: FixedRdc) -> None:
    """Mode -1 at 1000 counts. The first SYNC in the mode holds nothing: FEEDBACK
    [37 03 | e8 03 00 00 | 01 | 09]. The DEMAND for SYNC 2 lost: the FEEDBACK of SYNC 3 has bit 4
    (demand held) [.. 03 | 19], its STATUS the demand held, 500 [f4 01 | ff | 00 00]; that of
    SYNC 4 has bit 5 (held the period before) [.. 04 | 29]; then nothing [.. 05 | 09]."""
    rdc.value = 1000
    enable(dut, mode=-1)
    dut.step(64)
    assert _period(dut, 1, 500) == [(0x181, bytes.fromhex("37 03 e8 03 00 00 01 09")),
                                    (0x281, bytes.fromhex("00 00 ff 00 00"))]
    assert _flags(_period(dut, 2, None)) == [0x09]
    assert _period(dut, 3, 300) == [(0x181, bytes.fromhex("37 03 e8 03 00 00 03 19")),
                                    (0x281, bytes.fromhex("f4 01 ff 00 00"))]
    assert _period(dut, 4, 300)[0] == (0x181, bytes.fromhex("37 03 e8 03 00 00 04 29"))
    assert _period(dut, 5, 300)[0] == (0x181, bytes.fromhex("37 03 e8 03 00 00 05 09"))


def test_feedback_tells_held_demands_across_a_lost_sync(dut: AxisFirmware, rdc: FixedRdc) -> None:
    """A SYNC lost: the master sends that period's DEMAND with the counter of the last SYNC
    answered, and the axis tells the two periods apart by the 0x1006 period before the next SYNC.
    The first DEMAND lost, the second in time: the FEEDBACK after says the period before the last
    held (bit 5: 0x29); the second lost: the last period held (bit 4: 0x19), and the next FEEDBACK
    bit 5. A DEMAND refused as stale is a held one too. A SYNC repeated with its counter (a
    duplicate) after the DEMAND starts no period; both DEMANDs of a lost SYNC in time: 0x09."""
    rdc.value = 1000
    enable(dut, mode=-1)
    dut.step(64)
    for c in (1, 2, 3, 4):
        assert _flags(_period(dut, c, 100)) == [0x09]
    _period(dut, 5, None)  # its DEMAND lost
    assert _period(dut, 6, 200, demand_counter=5, sync_lost=True) == []
    assert _flags(_period(dut, 7, 200)) == [0x29]
    assert _flags(_period(dut, 8, 200)) == [0x09]
    _period(dut, 9, None, sync_lost=True)  # the SYNC and the DEMAND (counter 8) lost
    assert _flags(_period(dut, 10, 200)) == [0x19]
    assert _flags(_period(dut, 11, 200, demand_counter=10)) == [0x29]  # refused: stale
    assert _flags(_period(dut, 12, 200)) == [0x19]
    dut.tx.clear()
    sync(dut, 13)
    dut.step(40)
    demand(dut, 200, 13)
    dut.step(60)
    sync(dut, 13)  # the duplicate
    dut.step(140)
    assert _flags([(cid, d) for cid, d in dut.tx if cid == 0x181]) == [0x29, 0x29]
    assert _flags(_period(dut, 14, 200)) == [0x09]
    _period(dut, 15, 200)
    _period(dut, 16, 200, demand_counter=15, sync_lost=True)
    assert _flags(_period(dut, 17, 200)) == [0x09]
    assert read_int(dut, 0x2009) == 1  # the stale DEMAND, counted
