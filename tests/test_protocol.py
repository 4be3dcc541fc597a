"""The typed layer (protocol.messages): byte-exact frames, CiA 301 length rules, range checks."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import dictionary, sdo
from protocol import messages as m
from protocol.errors import DecodeError, EncodeError

#: (frame, id, data) written from CiA 301 and the PDO mapping of protocol.dictionary, byte by byte.
LITERALS: list[tuple[m.Frame, int, bytes]] = [
    (m.Nmt(1, 0), 0x000, b"\x01\x00"),  # start all nodes
    (m.Nmt(0x81, 3), 0x000, b"\x81\x03"),  # reset node 3
    (m.Nmt(0x80, 127), 0x000, b"\x80\x7f"),
    (m.Sync(None), 0x080, b""),
    (m.Sync(1), 0x080, b"\x01"),
    (m.Sync(240), 0x080, b"\xf0"),
    (m.Heartbeat(5, 0x7F), 0x705, b"\x7f"),
    (m.Heartbeat(1, 0), 0x701, b"\x00"),  # boot-up
    (m.Heartbeat(127, 5), 0x77F, b"\x05"),  # the master
    (m.Heartbeat(9, 4), 0x709, b"\x04"),
    # error code 0x8130 (heartbeat), register 0x11, fault 4, info 0x12345678, all little-endian
    (m.Emcy(2, 0x8130, 0x11, 4, 0x12345678), 0x082, b"\x30\x81\x11\x04\x78\x56\x34\x12"),
    (m.Emcy(1, 0x0000, 0x00), 0x081, b"\x00" * 8),
    # TPDO1: statusword 0x0637, position -2 (i32), SYNC counter 7, flags 0x09
    (m.Feedback(1, 0x0637, -2, 7, 0x09), 0x181, b"\x37\x06\xfe\xff\xff\xff\x07\x09"),
    (m.Feedback(4, 0x0027, 0x12345678, 240, 0), 0x184, b"\x27\x00\x78\x56\x34\x12\xf0\x00"),
    # TPDO2: demand -300 (i16 0xFED4), mode -1 (i8), error code 0x8130
    (m.Status(2, -300, -1, 0x8130), 0x282, b"\xd4\xfe\xff\x30\x81"),
    # RPDO1: voltage -2 (i16), counter 200
    (m.Demand(3, -2, 200), 0x203, b"\xfe\xff\xc8"),
    (m.Control(4, 0x000F), 0x304, b"\x0f\x00"),
    (m.Control(1, 0x0080), 0x301, b"\x80\x00"),
    # RPDO3: target 100000 (0x000186A0), duration 1500 ms (0x05DC), start at SYNC 12
    (m.Move(1, 100_000, 1500, 12), 0x401, b"\xa0\x86\x01\x00\xdc\x05\x0c"),
    (m.Move(10, -1, 1), 0x40A, b"\xff\xff\xff\xff\x01\x00\x00"),
    # SDO upload request 0x1018:03, and its expedited 4-byte answer 0x00020000
    (m.SdoFrame(1, True, b"\x40\x18\x10\x03\x00\x00\x00\x00"), 0x601, b"\x40\x18\x10\x03\x00\x00\x00\x00"),
    (m.SdoFrame(1, False, b"\x43\x18\x10\x03\x00\x00\x02\x00"), 0x581, b"\x43\x18\x10\x03\x00\x00\x02\x00"),
    (m.SdoFrame(127, True, b"\x80" + bytes(7)), 0x67F, b"\x80" + bytes(7)),
]


@pytest.mark.parametrize("frame,can_id,data", LITERALS, ids=lambda v: repr(v) if isinstance(v, int) else None)
def test_encode_is_byte_exact(frame: m.Frame, can_id: int, data: bytes) -> None:
    """Each frame type encodes to the literal id and bytes of CiA 301 and the mapping."""
    assert m.encode(frame) == (can_id, data)
    assert m.can_id_of(frame) == can_id


@pytest.mark.parametrize("frame,can_id,data", LITERALS)
def test_decode_of_literals(frame: m.Frame, can_id: int, data: bytes) -> None:
    """The literal bytes decode to the frame."""
    assert m.decode(can_id, data) == frame


def test_sdo_builders_travel_unchanged() -> None:
    """protocol.sdo's 8-byte frames pass through SdoFrame as they are."""
    req = sdo.initiate_download_request(0x2001, 0, (20000).to_bytes(2, "little"))
    assert req == b"\x2b\x01\x20\x00\x20\x4e\x00\x00"
    assert m.encode(m.SdoFrame(2, True, req)) == (0x602, req)
    assert m.decode(0x582, sdo.abort_frame(0x2001, 0, sdo.ABORT_RANGE_HIGH)) == m.SdoFrame(
        2, False, b"\x80\x01\x20\x00\x31\x00\x09\x06")


def test_protocol_version_is_the_dictionary_s() -> None:
    """messages re-exports the dictionary's protocol version."""
    assert m.PROTOCOL_VERSION == dictionary.PROTOCOL_VERSION == (2, 0)


def test_nodes_beyond_the_dbc_share_node_1_layout() -> None:
    """Node 100 uses node 1's layout at base + 100."""
    _, one = m.encode(m.Feedback(1, 0x27, 123, 5, 1))
    assert m.encode(m.Feedback(100, 0x27, 123, 5, 1)) == (0x180 + 100, one)
    assert m.decode(0x180 + 100, one) == m.Feedback(100, 0x27, 123, 5, 1)


# ----------------------------------------------------------------------------- length rules
#: (id, the shortest valid data) per service and PDO.
SHORTEST: list[tuple[int, bytes]] = [
    (0x000, b"\x01\x00"), (0x080, b"\x01"), (0x701, b"\x05"), (0x77F, b"\x05"), (0x081, bytes(8)),
    (0x181, bytes(8)), (0x281, bytes(5)), (0x201, bytes(3)), (0x301, bytes(2)),
    (0x401, b"\x00\x00\x00\x00\x01\x00\x00"), (0x581, bytes(8)), (0x601, bytes(8)),
]


@pytest.mark.parametrize("can_id,data", [c for c in SHORTEST if c[0] != 0x080])  # empty SYNC: no counter
def test_short_frames_are_malformed(can_id: int, data: bytes) -> None:
    """One byte less than the mapping or service needs is a DecodeError naming id and lengths."""
    short = data[:-1]
    pattern = rf"0x{can_id:03X}.*expected {len(data)} data bytes, got {len(short)}"
    with pytest.raises(DecodeError, match=pattern):
        m.decode(can_id, short)


@pytest.mark.parametrize("can_id,data", SHORTEST)
def test_long_frames_ignore_extra_bytes(can_id: int, data: bytes) -> None:
    """Bytes beyond the mapping are ignored (CiA 301)."""
    longer = (data + b"\xaa" * 8)[:8] if len(data) < 8 else data + b"\xaa"
    assert m.decode(can_id, longer) == m.decode(can_id, data)


def test_sync_lengths() -> None:
    """SYNC: no byte -> no counter; a first byte must be 1..240."""
    assert m.decode(0x080, b"") == m.Sync(None)
    assert m.decode(0x080, b"\x05\x00\x00") == m.Sync(5)
    for bad in (b"\x00", b"\xf1", b"\xff\x01"):
        with pytest.raises(DecodeError, match='"Counter"'):
            m.decode(0x080, bad)


@pytest.mark.parametrize("can_id,data,signal", [
    (0x000, b"\x07\x00", "Command"),  # not an NMT command: the node counts it as malformed
    (0x000, b"\x01\x80", "Node"),  # node id 128
    (0x705, b"\x03", "NmtState"),
    (0x77F, b"\x80", "NmtState"),
    (0x401, b"\x00\x00\x00\x00\x00\x00\x00", "MoveDuration_ms"),  # duration 0
    (0x401, b"\x00\x00\x00\x00\x01\x00\xf1", "MoveStartCounter"),  # counter 241
])
def test_values_outside_the_dbc_are_malformed(can_id: int, data: bytes, signal: str) -> None:
    """Range and closed value sets are checked on decode."""
    with pytest.raises(DecodeError, match=f'"{signal}"'):
        m.decode(can_id, data)


@pytest.mark.parametrize("can_id", [
    0x001, 0x07F,  # NMT's function code with a node id
    0x100, 0x101,  # TIME
    0x180, 0x200, 0x280, 0x300, 0x400, 0x580, 0x600, 0x700,  # node id 0
    0x381, 0x481, 0x501, 0x681, 0x7E5,  # function codes outside the protocol
    0x800, -1,  # not 11-bit
])
def test_unknown_ids_raise(can_id: int) -> None:
    """Ids outside the protocol are DecodeErrors, whatever the data."""
    with pytest.raises(DecodeError):
        m.decode(can_id, bytes(8))


@given(st.integers(0, 0x7FF), st.binary(max_size=12))
def test_random_frames_raise_nothing_but_decode_error(can_id: int, data: bytes) -> None:
    """Any (id, data) decodes or raises DecodeError; what decodes encodes back to the same bytes."""
    try:
        frame = m.decode(can_id, data)
    except DecodeError:
        return
    out_id, out = m.encode(frame)
    assert out_id == can_id
    assert data[:len(out)] == out


# ----------------------------------------------------------------------------- encode errors
@pytest.mark.parametrize("frame,pattern", [
    (m.Demand(1, 40_000, 1), r'"VoltageDemand".*32767.*"DEMAND_1".*40000'),
    (m.Move(2, 0, 0), r'"MoveDuration_ms".*1.*"MOVE_2".*got 0'),
    (m.Move(2, 0, 10, 241), r'"MoveStartCounter".*240.*"MOVE_2".*241'),
    (m.Sync(0), r'"Counter".*1.*"SYNC".*got 0'),
    (m.Nmt(7), r'"Command".*1, 2, 128, 129, 130.*"NMT".*got 7'),
    (m.Heartbeat(1, 3), r'"NmtState".*"HEARTBEAT_1".*got 3'),
    (m.Feedback(5, 0, 2**31, 0, 0), r'"Position".*2147483647.*"FEEDBACK_5".*2147483648'),
    (m.Control(1, 1.5), r'"Controlword".*integer.*"CONTROL_1".*1.5'),  # type: ignore[arg-type]
    (m.Control(0, 6), r"node id must be 1\.\.127.*got 0"),
    (m.Emcy(128, 0, 0), r"node id must be 1\.\.127.*got 128"),
    (m.SdoFrame(1, True, b"\x40"), r'8 bytes.*"SDO_RX_1"'),
])
def test_encode_errors_name_signal_bound_and_value(frame: m.Frame, pattern: str) -> None:
    """Strict encoding: the message names signal, bound, message and value."""
    with pytest.raises(EncodeError, match=pattern):
        m.encode(frame)


# ----------------------------------------------------------------------------- layout vs cantools
@settings(max_examples=60, deadline=None)
@given(st.data())
def test_compiled_layouts_are_cantools_codec(data: st.DataObject) -> None:
    """Every DBC message's compiled ``struct`` layout packs and unpacks as cantools' own codec
    does (the independent reference), over the whole range of every signal."""
    for msg in m._DB.messages:
        if msg.name.startswith("SDO"):
            continue
        names = tuple(s.name for s in sorted(msg.signals, key=lambda s: s.start))
        packer = m._layout_struct(msg, names)
        values = {s.name: data.draw(st.integers(*m._natural(s))) for s in msg.signals}
        wire = packer.pack(*(values[n] for n in names))
        assert wire == bytes(msg.encode(values, scaling=False, strict=False)), msg.name
        back = msg.decode(wire, scaling=False, decode_choices=False)
        assert dict(zip(names, packer.unpack(wire))) == back, msg.name
