"""What the master puts on the wire, byte for byte (CiA 301 / CiA 402 / SPEC.md), and how it treats
a missing FEEDBACK. A sniffer on the same virtual channel records every frame the master sends."""

from __future__ import annotations

import can
import pytest

from hil.buses import fresh_virtual_channel
from hil.rig import Rig
from hil.session import SessionConfig, run_session
from master.master import Master
from protocol import messages as m
from protocol.errors import ProtocolError

MASTER_IDS = {0x000, 0x080, 0x77F} | {base + n for base in (0x200, 0x300, 0x400, 0x600) for n in (1, 2)}


def sniffed(channel: str, job) -> list[tuple[int, bytes]]:  # type: ignore[no-untyped-def]
    sniffer = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        run_session(SessionConfig(channel=channel), job)
        out = []
        while (msg := sniffer.recv(0.0)) is not None:
            if msg.arbitration_id in MASTER_IDS:
                out.append((msg.arbitration_id, bytes(msg.data)))
        return out
    finally:
        sniffer.shutdown()


def test_master_frames_are_the_standard_ones() -> None:
    """Discovery, enabling, one cycle and the safe stop, as literal frames."""
    async def job(mst: Master, rig: Rig) -> None:
        counter, _ = await mst.sync()
        mst.send(m.Demand(1, 1000, counter))
        mst.send(m.Move(2, 65536, 1000, 5))
        await mst.end_of_period()

    frames = sniffed(fresh_virtual_channel(), job)
    expected_in_order = [
        (0x77F, b"\x05"),  # master heartbeat: operational
        (0x000, b"\x82\x00"),  # NMT reset communication, all nodes
        (0x601, bytes.fromhex("40 00 10 00 00 00 00 00")),  # SDO upload 0x1000:00 (device type)
        (0x601, bytes.fromhex("40 18 10 03 00 00 00 00")),  # SDO upload 0x1018:03 (revision)
        (0x601, bytes.fromhex("23 06 10 00 10 27 00 00")),  # SDO download 0x1006 = 10000 us
        (0x000, b"\x01\x00"),  # NMT start, all nodes
        (0x301, b"\x06\x00"), (0x302, b"\x06\x00"),  # shutdown
        (0x301, b"\x07\x00"), (0x302, b"\x07\x00"),  # switch on
        (0x301, b"\x0f\x00"), (0x302, b"\x0f\x00"),  # enable operation
        (0x080, b"\x01"),  # SYNC with counter 1
        (0x201, b"\xe8\x03\x01"),  # DEMAND 1000 counts answering SYNC 1
        (0x402, bytes.fromhex("00 00 01 00 e8 03 05")),  # MOVE to 65536 in 1000 ms at SYNC 5
        (0x301, b"\x00\x00"), (0x302, b"\x00\x00"),  # disable voltage
        (0x000, b"\x80\x00"),  # NMT enter pre-operational
    ]
    it = iter(frames)
    for want in expected_in_order:
        assert any(f == want for f in it), f"{want[0]:03X}#{want[1].hex()} missing or out of order"


@pytest.mark.parametrize("missed,fails", [(1, False), (2, True)])
def test_a_missing_feedback_is_reused_once(missed: int, fails: bool) -> None:
    """Axis 2 skips ``missed`` FEEDBACKs in a row: one is replaced by the previous FEEDBACK, the
    second in a row ends the run naming the axis (SPEC.md, master timing)."""
    async def job(mst: Master, rig: Rig) -> int:
        for _ in range(3):
            await mst.sync()
            await mst.end_of_period()
        fw = rig.firmwares[1]
        real = fw.send_tpdos
        skip = [missed]

        def flaky(counter: int, position: int) -> None:
            if skip[0] > 0:
                skip[0] -= 1
                return
            real(counter, position)

        fw.send_tpdos = flaky  # type: ignore[method-assign]
        for _ in range(5):
            await mst.sync()
            await mst.end_of_period()
        return mst.stale_feedback

    if fails:
        with pytest.raises(ProtocolError, match="axis 2.*2 in a row"):
            run_session(SessionConfig(), job)
    else:
        assert run_session(SessionConfig(), job) == 1


def test_a_stand_in_feedback_is_extrapolated_by_the_last_period() -> None:
    """SPEC.md (master timing): a FEEDBACK missing once is replaced by the last one with its
    position extrapolated by the last period's motion. Axis 2 moves under a constant DEMAND; its
    FEEDBACK for one SYNC is late: the stand-in's position is p1 + (p1 - p0), p0 and p1 the last
    two fresh positions (a hand count on the recorded FEEDBACKs), not p1 (a standstill)."""
    async def job(mst: Master, rig: Rig) -> tuple[int, int, int]:
        positions: list[int] = []
        for _ in range(30):
            counter, fb = await mst.sync()
            positions.append(fb[2].position)
            mst.send(m.Demand(2, 6000, counter))
            await mst.end_of_period()
        rig.firmwares[1].inject_stall(40)  # its FEEDBACK misses the 1 ms window
        counter, fb = await mst.sync()
        assert mst.stale_feedback == 1
        stand_in = fb[2].position
        mst.send(m.Demand(2, 0, counter))
        await mst.end_of_period()
        return positions[-2], positions[-1], stand_in

    p0, p1, stand_in = run_session(SessionConfig(), job)
    assert p1 != p0, "the axis should be moving"
    assert stand_in == p1 + (p1 - p0)
