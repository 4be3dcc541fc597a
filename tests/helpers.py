"""Helpers for scripted exchanges with a firmware under test (no bus involved)."""

from __future__ import annotations

from axis_fw.firmware import AxisFirmware
from protocol import messages as m
from protocol.ids import MASTER_NODE_ID
from protocol.states import AxisMode, NmtCommand, NodeState


def send(dut: AxisFirmware, frame: m.Frame) -> None:
    dut.on_frame(*m.encode(frame))


def received(dut: AxisFirmware) -> list[m.Frame]:
    """Decode and clear everything the firmware sent."""
    out = [m.decode(cid, data) for cid, data in dut.tx]
    dut.tx.clear()
    return out


def of_type(frames: list[m.Frame], cls: type) -> list:
    return [f for f in frames if isinstance(f, cls)]


def make_operational(dut: AxisFirmware, mode: AxisMode = AxisMode.IDLE) -> None:
    send(dut, m.Nmt(int(NmtCommand.START), 0))
    dut.step(32)
    send(dut, m.Mode(dut.node_id, int(mode)))
    dut.step(32)
    assert dut.state == NodeState.OPERATIONAL
    assert dut.mode == mode


def master_heartbeat(dut: AxisFirmware) -> None:
    send(dut, m.Heartbeat(MASTER_NODE_ID, 0x05, int(NodeState.OPERATIONAL)))


class FixedRdc:
    """A resolver input the test sets by hand [counts]."""

    def __init__(self, value: int = 0) -> None:
        self.value = value

    def __call__(self) -> int:
        return self.value & 0xFFFF
