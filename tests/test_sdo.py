"""Parameter requests as scripted exchanges (request -> response bytes), no bus."""

from __future__ import annotations

import pytest

from axis_fw.firmware import AxisFirmware
from protocol import messages as m
from protocol.objects import Obj, from_raw, to_raw
from tests.helpers import of_type, received, send


def exchange(dut: AxisFirmware, req: m.SdoRequest) -> m.SdoResponse:
    send(dut, req)
    dut.step(16)
    (resp,) = of_type(received(dut), m.SdoResponse)
    return resp


@pytest.mark.parametrize("index,value", [
    (Obj.DEMAND_LIMIT, 20000), (Obj.IJ_A1, 123.5), (Obj.POSITION_MIN, -20000),
    (Obj.CONSUMER_HEARTBEAT_MS, 250),
])
def test_write_then_read_back(dut: AxisFirmware, index: int, value: float) -> None:
    w = exchange(dut, m.SdoRequest(1, 7, m.SDO_WRITE, index, to_raw(index, value)))
    assert (w.req_id, w.status, w.index) == (7, 0, index)
    r = exchange(dut, m.SdoRequest(1, 8, m.SDO_READ, index))
    assert r.req_id == 8 and from_raw(index, r.value) == pytest.approx(value)


def test_aborts(dut: AxisFirmware) -> None:
    cases = [
        (m.SdoRequest(1, 1, m.SDO_READ, 0x1234), 0x06020000),  # no such object
        (m.SdoRequest(1, 2, m.SDO_WRITE, Obj.RX_ERRORS, 0), 0x06010002),  # read-only
        (m.SdoRequest(1, 3, m.SDO_WRITE, Obj.DEMAND_LIMIT, 40000), 0x06090030),  # out of range
        (m.SdoRequest(1, 4, m.SDO_WRITE, Obj.IJ_A1, 0x7FC00000), 0x06090030),  # NaN
    ]
    for req, code in cases:
        resp = exchange(dut, req)
        assert (resp.req_id, resp.status, resp.value) == (req.req_id, 1, code)
    assert dut.params[Obj.DEMAND_LIMIT] == 26000  # nothing was changed by the aborted writes


def test_identity_and_live_objects(dut: AxisFirmware) -> None:
    ident = exchange(dut, m.SdoRequest(1, 9, m.SDO_READ, Obj.IDENTITY)).value
    assert ident >> 24 == m.PROTOCOL_VERSION[0]
    dut.on_frame(0x501, bytes(8))
    dut.step(16)
    received(dut)
    assert exchange(dut, m.SdoRequest(1, 10, m.SDO_READ, Obj.RX_ERRORS)).value == 1


def test_writing_rot_offset_marks_the_axis_calibrated(dut: AxisFirmware) -> None:
    assert not dut.calibrated
    exchange(dut, m.SdoRequest(1, 11, m.SDO_WRITE, Obj.ROT_OFFSET, 1234))
    assert dut.calibrated and dut.params[Obj.ROT_OFFSET] == 1234
