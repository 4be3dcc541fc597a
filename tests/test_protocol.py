"""The typed layer over the DBC."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import messages as m
from protocol.errors import DecodeError, EncodeError
from protocol.ids import AXIS_NODE_IDS, FunctionCode
from protocol.objects import OBJECTS, Obj, from_raw, to_raw


def test_dbc_families_share_layouts_and_ids() -> None:
    """Per-node messages are function code + node id, with identical signal layouts."""
    db = m.database()
    for cls in (m.Emcy, m.Feedback, m.Demand, m.Mode, m.Move, m.Identity, m.SdoRequest,
                m.SdoResponse, m.Heartbeat):
        layouts = set()
        for n in AXIS_NODE_IDS:
            msg = db.get_message_by_name(f"{cls.NAME}_{n}")
            assert msg.frame_id == int(cls.CODE) + n
            assert msg.length == 8
            layouts.add(tuple((s.name, s.start, s.length, s.is_signed) for s in msg.signals))
        assert len(layouts) == 1


def test_encode_is_byte_exact() -> None:
    assert m.encode(m.Sync(7, 10000)) == (0x080, bytes([7, 0x10, 0x27]) + b"\xff" * 5)
    cid, data = m.encode(m.Demand(2, 3, -2))
    assert cid == 0x202 and data[:3] == bytes([3, 0xFE, 0xFF])


@given(st.integers(1, 4), st.integers(0, 65535), st.integers(0, 255), st.integers(0, 5),
       st.integers(0, 3), st.booleans(), st.integers(0, 255), st.integers(-32768, 32767))
def test_feedback_round_trip(node, pos, cnt, state, mode, flt, rxe, dem) -> None:  # type: ignore[no-untyped-def]
    fb = m.Feedback(node, pos, cnt, state, mode, fault_latched=flt, rx_errors=rxe, demand=dem)
    assert m.decode(*m.encode(fb)) == fb


def test_encode_errors_name_signal_bound_and_value() -> None:
    with pytest.raises(EncodeError, match=r'"DM_Voltage".*32767.*40000'):
        m.encode(m.Demand(1, 0, 40000))


def test_decode_rejects_bad_frames() -> None:
    with pytest.raises(DecodeError, match="8 data bytes"):
        m.decode(0x181, b"\x00")
    with pytest.raises(DecodeError, match="unknown id"):
        m.decode(0x501, bytes(8))
    with pytest.raises(DecodeError, match="MD_Mode"):
        m.decode(0x301, bytes([7]) + bytes(7))


def test_node_ids_beyond_the_dbc_reuse_the_layout() -> None:
    cid, data = m.encode(m.Heartbeat(0x7F, 5, 2))
    assert cid == int(FunctionCode.HEARTBEAT) + 0x7F
    assert m.decode(cid, data) == m.Heartbeat(0x7F, 5, 2)


def test_object_values_round_trip() -> None:
    assert from_raw(Obj.IJ_A1, to_raw(Obj.IJ_A1, 137.25)) == pytest.approx(137.25)
    assert from_raw(Obj.POSITION_MIN, to_raw(Obj.POSITION_MIN, -30948)) == -30948
    with pytest.raises(ValueError, match="0x1234"):
        to_raw(0x1234, 1)
    assert all(d.index == i for i, d in OBJECTS.items())
