"""Bad input to an axis is counted and reported, never an exception; the axis keeps running."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from axis_fw.firmware import AxisFirmware
from protocol import messages as m
from protocol.faults import FaultCode
from protocol.states import AxisMode, NodeState
from tests.helpers import make_operational, of_type, received, send


def test_malformed_and_unknown_frames_are_counted_and_reported(dut: AxisFirmware) -> None:
    make_operational(dut, AxisMode.VOLTAGE)
    received(dut)
    dut.on_frame(0x201, b"\x01\x02\x03")  # DEMAND with 3 bytes
    dut.on_frame(0x301, bytes([9, 0, 0, 0, 0, 0, 0, 0]))  # MODE 9 is outside the DBC range
    dut.on_frame(0x501, bytes(8))  # function code 0x500 is not in the contract
    dut.on_frame(0x080, b"")  # SYNC without payload
    dut.on_frame(0x202, bytes(8))  # another node's DEMAND: not ours, silently ignored
    dut.step(32)
    assert dut.rx_errors == 4
    out = received(dut)
    emcy = of_type(out, m.Emcy)
    assert emcy and emcy[0].fault == FaultCode.RX_MALFORMED
    assert dut.state == NodeState.OPERATIONAL and dut.mode == AxisMode.VOLTAGE
    send(dut, m.Sync(5, 10000))
    send(dut, m.Demand(1, 5, 100))
    dut.step(32)
    fb = of_type(received(dut), m.Feedback)
    assert fb and fb[0].rx_errors == 4 and fb[0].counter == 5  # still answering, and reporting


@settings(max_examples=300, deadline=None)
@given(st.integers(min_value=0, max_value=0x7FF), st.binary(max_size=12))
def test_any_frame_is_survivable(can_id: int, data: bytes) -> None:
    """Whatever arrives, the firmware neither raises nor stops running its task table."""
    dut = AxisFirmware(1)
    dut.on_frame(can_id, data)
    dut.step(64)
    assert dut.now == 64
    assert dut.state in tuple(NodeState)
