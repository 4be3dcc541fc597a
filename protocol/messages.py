"""Typed CANopen frames: frozen dataclasses in, ``(can_id, bytes)`` out and back, through the DBC.

``encode(frame) -> (can_id, data)`` checks every value against the DBC (as cantools ``strict=True``
does, plus the closed value sets below) and raises :class:`EncodeError` naming signal, message,
bound and value. ``decode(can_id, data)`` returns a dataclass or raises :class:`DecodeError`.
cantools types never leave this module; the DBC (``icddr.dbc``, generated from
``protocol.dictionary``) is loaded once, through cantools, and each message's layout is compiled
to a ``struct`` format from it (every signal is a whole little-endian integer), which packs and
unpacks the payloads; ``tests/test_protocol.py`` checks it against cantools' own codec.

Length rules (CiA 301): a frame shorter than its mapping or its service needs is malformed; a
longer one is accepted and the extra bytes are ignored. A SYNC has either no data byte (no counter)
or a counter 1..240 in byte 0. Values outside a signal's DBC range are malformed; so are an NMT
command and a heartbeat state that are not one of the signal's choices (the sets are closed there:
``NMT_COMMANDS``, ``NMT_STATES``). Other value tables (modes, controlword commands, fault codes) only
name values; they do not restrict them.

Node ids 1..4 have messages of their own in the DBC; higher ones (up to 127) share node 1's
layout. The master's heartbeat (node 127) is the DBC's ``MASTER_HEARTBEAT``.
"""

from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass
from importlib import resources
from typing import Any, Union

import cantools

from protocol import dictionary
from protocol.errors import DecodeError, EncodeError

#: Protocol version (major must match between master and node), 0x1018:03.
PROTOCOL_VERSION: tuple[int, int] = dictionary.PROTOCOL_VERSION

# ----------------------------------------------------------------------------- frames


@dataclass(frozen=True)
class Nmt:
    """NMT node control (0x000, 2 bytes)."""

    command: int  #: 1 start, 2 stop, 128 enter pre-operational, 129 reset node, 130 reset communication
    node: int = 0  #: addressed node id; 0 = all nodes


@dataclass(frozen=True)
class Sync:
    """SYNC (0x080): no data byte without a counter, else one byte 1..240."""

    counter: int | None = None


@dataclass(frozen=True)
class Heartbeat:
    """Heartbeat (0x700 + node, 1 byte); node 127 is the master."""

    node: int
    state: int  #: 0 boot-up, 4 stopped, 5 operational, 127 pre-operational


@dataclass(frozen=True)
class Emcy:
    """Emergency (0x080 + node, 8 bytes)."""

    node: int
    error_code: int  #: CiA 301 emergency error code
    error_register: int  #: 0x1001
    fault: int = 0  #: protocol.faults.FaultCode
    info: int = 0  #: fault-specific word


@dataclass(frozen=True)
class Feedback:
    """TPDO1 (0x180 + node, 8 bytes), every SYNC."""

    node: int
    statusword: int  #: 0x6041
    position: int  #: 0x6064 [counts], latched at the SYNC
    counter: int  #: 0x2010, the counter of the SYNC answered
    flags: int  #: 0x2011, protocol.dictionary.AxisFlag bits


@dataclass(frozen=True)
class Status:
    """TPDO2 (0x280 + node, 5 bytes), every SYNC."""

    node: int
    demand: int  #: 0x2012, the demand applied after limits [counts]
    mode: int  #: 0x6061
    error_code: int  #: 0x603F


@dataclass(frozen=True)
class Demand:
    """RPDO1 (0x200 + node, 3 bytes): the voltage demand of mode -1."""

    node: int
    voltage: int  #: 0x2020 [counts]
    counter: int  #: 0x2021, the counter of the SYNC it answers


@dataclass(frozen=True)
class Control:
    """RPDO2 (0x300 + node, 2 bytes)."""

    node: int
    controlword: int  #: 0x6040


@dataclass(frozen=True)
class Move:
    """RPDO3 (0x400 + node, 7 bytes): a profile-position move."""

    node: int
    target: int  #: 0x607A [counts]
    duration_ms: int  #: 0x2030 [ms], >= 1
    start_counter: int = 0  #: 0x2031, start at the SYNC with this counter (1..240); 0 = at once


@dataclass(frozen=True)
class SdoFrame:
    """An SDO frame, 8 raw bytes (parsed by ``protocol.sdo``)."""

    node: int
    to_node: bool  #: True: client -> server, 0x600 + node; False: server -> client, 0x580 + node
    data: bytes


Frame = Union[  # noqa: UP007  (a runtime alias)
    Nmt, Sync, Heartbeat, Emcy, Feedback, Status, Demand, Control, Move, SdoFrame
]

#: (DBC message name prefix, fields in signal order with their DBC signal names) per frame class.
_LAYOUT: dict[type, tuple[str, tuple[tuple[str, str], ...]]] = {
    Nmt: ("NMT", (("command", "Command"), ("node", "Node"))),
    Sync: ("SYNC", (("counter", "Counter"),)),
    Heartbeat: ("HEARTBEAT", (("state", "NmtState"),)),
    Emcy: ("EMCY", (("error_code", "ErrorCode"), ("error_register", "ErrorRegister"),
                    ("fault", "FaultCode"), ("info", "FaultInfo"))),
    Feedback: ("FEEDBACK", (("statusword", "Statusword"), ("position", "Position"),
                            ("counter", "SyncCounter"), ("flags", "AxisFlags"))),
    Status: ("STATUS", (("demand", "DemandApplied"), ("mode", "ModeDisplay"),
                        ("error_code", "ErrorCode"))),
    Demand: ("DEMAND", (("voltage", "VoltageDemand"), ("counter", "DemandCounter"))),
    Control: ("CONTROL", (("controlword", "Controlword"),)),
    Move: ("MOVE", (("target", "TargetPosition"), ("duration_ms", "MoveDuration_ms"),
                    ("start_counter", "MoveStartCounter"))),
}
_BROADCAST: dict[type, str] = {Nmt: "NMT", Sync: "SYNC"}
#: Signals whose value must be one of the signal's choices.
_CLOSED: frozenset[str] = frozenset({"NMT.Command", "HEARTBEAT.NmtState"})
_SDO_TX, _SDO_RX = "SDO_TX", "SDO_RX"
_MASTER_NODE = 0x7F


def _check_layout() -> None:
    """The positional construction in :func:`decode` relies on signal order = field order."""
    for cls, (_, pairs) in _LAYOUT.items():
        names = tuple(f.name for f in dataclasses.fields(cls))
        if cls not in _BROADCAST:
            names = names[1:]
        if names != tuple(f for f, _ in pairs):
            raise AssertionError(f"{cls.__name__}: fields {names} are not in signal order")


_check_layout()

# ----------------------------------------------------------------------------- the DBC, loaded once


def _load() -> Any:
    text = resources.files("protocol").joinpath("icddr.dbc").read_text(encoding="utf-8")
    return cantools.database.load_string(text, database_format="dbc", strict=True)


_DB: Any = _load()
_BY_NAME: dict[str, Any] = {m.name: m for m in _DB.messages}


@dataclass(frozen=True)
class _Codec:
    """Everything encode/decode need about one (class, node), looked up once."""

    cls: type
    node: int  #: 0 for broadcasts
    can_id: int
    name: str  #: the frame's own name (FEEDBACK_7 even when it borrows FEEDBACK_1's layout)
    message: Any  #: the cantools Message (layout)
    length: int
    fields: tuple[str, ...]
    signals: tuple[str, ...]
    #: (signal position, low, high) for signals whose DBC range is narrower than their bits
    ranges: tuple[tuple[int, float, float], ...]
    #: (signal position, allowed values) for the closed value sets
    closed: tuple[tuple[int, frozenset[int]], ...]
    #: the payload's layout compiled from the DBC's (:func:`_layout_struct`), signals in order
    packer: struct.Struct
    #: (signal position, minimum, maximum, values named in the DBC) for every signal: cantools'
    #: strict check (a value the DBC names is in range)
    bounds: tuple[tuple[int, int, int, frozenset[int]], ...]


def _message(prefix: str, node: int) -> Any:
    if prefix == "HEARTBEAT" and node == _MASTER_NODE:
        return _BY_NAME["MASTER_HEARTBEAT"]
    if prefix in ("NMT", "SYNC"):
        return _BY_NAME[prefix]
    return _BY_NAME.get(f"{prefix}_{node}") or _BY_NAME[f"{prefix}_1"]


def _base(prefix: str) -> int:
    """Function-code base id of a per-node message family."""
    return int(_BY_NAME[f"{prefix}_1"].frame_id) - 1


def _make_codec(cls: type, node: int, prefix: str) -> _Codec:
    msg = _message(prefix, node)
    pairs = _LAYOUT[cls][1] if cls in _LAYOUT else ()
    signals = tuple(s for _, s in pairs)
    ranges, closed = [], []
    for k, sig_name in enumerate(signals):
        sig = msg.get_signal_by_name(sig_name)
        natural = (-(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1) if sig.is_signed \
            else (0, (1 << sig.length) - 1)
        if (sig.minimum, sig.maximum) != natural:
            ranges.append((k, sig.minimum, sig.maximum))
        if f"{prefix}.{sig_name}" in _CLOSED:
            closed.append((k, frozenset(int(v) for v in sig.choices)))
    can_id = int(msg.frame_id) if cls in _BROADCAST else _base(prefix) + node
    name = prefix if cls in _BROADCAST else (
        "MASTER_HEARTBEAT" if msg.name == "MASTER_HEARTBEAT" else f"{prefix}_{node}")
    bounds = []
    for k, sig_name in enumerate(signals):
        sig = msg.get_signal_by_name(sig_name)
        lo, hi = _natural(sig)
        bounds.append((k, int(sig.minimum) if sig.minimum is not None else lo,
                       int(sig.maximum) if sig.maximum is not None else hi,
                       frozenset(int(v) for v in (sig.choices or ()))))
    return _Codec(cls, node, can_id, name, msg, int(msg.length), tuple(f for f, _ in pairs), signals,
                  tuple(ranges), tuple(closed),
                  _SDO_PAYLOAD if cls is SdoFrame else _layout_struct(msg, signals), tuple(bounds))


def _natural(sig: Any) -> tuple[int, int]:
    """The range a signal's bits hold."""
    if sig.is_signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


_SDO_PAYLOAD = struct.Struct("8s")  #: SDO frames travel as raw bytes (their services parse them)
_STRUCT_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
                 (32, False): "I", (32, True): "i"}


def _layout_struct(msg: Any, signals: tuple[str, ...]) -> struct.Struct:
    """The DBC message's payload as a ``struct`` format, the signals in ``signals`` order: the
    protocol's messages are made of whole little-endian integers of 8, 16 or 32 bits, unscaled,
    one after the other from bit 0 (``tests/test_protocol.py`` checks the result against cantools'
    own encoding and decoding). A DBC that breaks the rule is refused at import."""
    sigs = [msg.get_signal_by_name(n) for n in signals]
    bit = 0
    codes = []
    for sig in sigs:
        code = _STRUCT_CODES.get((sig.length, bool(sig.is_signed)))
        if (code is None or sig.start != bit or sig.byte_order != "little_endian"
                or sig.scale != 1 or sig.offset != 0):
            raise ValueError(f'DBC message "{msg.name}": signal "{sig.name}" is not a whole '
                             "little-endian integer of 8, 16 or 32 bits following the one before")
        codes.append(code)
        bit += sig.length
    if len(msg.signals) != len(sigs) or bit > 8 * int(msg.length):
        raise ValueError(f'DBC message "{msg.name}": signals {[s.name for s in msg.signals]} are '
                         f"not the frame's {list(signals)}")
    return struct.Struct("<" + "".join(codes) + "x" * (int(msg.length) - bit // 8))


#: Function-code base -> (frame class, DBC prefix) for per-node frames.
_PER_NODE: dict[int, tuple[type, str]] = {
    _base(prefix): (cls, prefix) for cls, (prefix, _) in _LAYOUT.items() if cls not in _BROADCAST}
_PER_NODE[_base(_SDO_TX)] = (SdoFrame, _SDO_TX)
_PER_NODE[_base(_SDO_RX)] = (SdoFrame, _SDO_RX)
_ENCODERS: dict[tuple[type, int, bool], _Codec] = {}
_DECODERS: dict[int, _Codec] = {}


# ----------------------------------------------------------------------------- encode


def _encoder(frame: Frame) -> _Codec:
    cls = type(frame)
    if cls in _BROADCAST:
        key = (cls, 0, False)
        codec = _ENCODERS.get(key)
        if codec is None:
            codec = _ENCODERS[key] = _make_codec(cls, 0, _BROADCAST[cls])
        return codec
    node = frame.node  # type: ignore[union-attr]
    to_node = bool(getattr(frame, "to_node", False))
    key = (cls, node, to_node)
    codec = _ENCODERS.get(key)
    if codec is None:
        if cls not in _LAYOUT and cls is not SdoFrame:
            raise EncodeError(f"not a frame of this protocol: {frame!r}")
        if type(node) is not int or not 1 <= node <= 127:
            raise EncodeError(f"node id must be 1..127 in {cls.__name__}, but got {node!r}")
        prefix = (_SDO_RX if to_node else _SDO_TX) if cls is SdoFrame else _LAYOUT[cls][0]
        codec = _ENCODERS[key] = _make_codec(cls, node, prefix)
    return codec


def can_id_of(frame: Frame) -> int:
    """The 11-bit id a frame travels with."""
    return _encoder(frame).can_id


def encode(frame: Frame) -> tuple[int, bytes]:
    """Encode a typed frame into ``(can_id, data)``; the data has the DBC length (SYNC: 0 or 1 byte)."""
    codec = _encoder(frame)
    if codec.cls is SdoFrame:
        data = frame.data  # type: ignore[union-attr]
        if not isinstance(data, (bytes, bytearray)) or len(data) != codec.length:
            raise EncodeError(f"SDO data must be {codec.length} bytes in message \"{codec.name}\", "
                              f"but got {data!r}")
        return codec.can_id, bytes(data)
    values = [getattr(frame, f) for f in codec.fields]
    if codec.cls is Sync and values[0] is None:
        return codec.can_id, b""
    for k, v in enumerate(values):
        if not isinstance(v, int):
            raise EncodeError(f'Expected signal "{codec.signals[k]}" value to be an integer in message '
                              f'"{codec.name}", but got {v!r}.')
    for k, allowed in codec.closed:
        if values[k] not in allowed:
            raise EncodeError(f'Expected signal "{codec.signals[k]}" value one of '
                              f'{", ".join(map(str, sorted(allowed)))} in message "{codec.name}", '
                              f"but got {values[k]}.")
    for k, lo, hi, named in codec.bounds:  # cantools' strict check, naming the frame's message
        v = values[k]
        if v in named:
            continue
        if v < lo:
            raise EncodeError(f'Expected signal "{codec.signals[k]}" value greater than or equal to '
                              f'{lo} in message "{codec.name}", but got {v}.')
        if v > hi:
            raise EncodeError(f'Expected signal "{codec.signals[k]}" value smaller than or equal to '
                              f'{hi} in message "{codec.name}", but got {v}.')
    return codec.can_id, codec.packer.pack(*values)


# ----------------------------------------------------------------------------- decode


def _decoder(can_id: int) -> _Codec:
    if not 0 <= can_id <= 0x7FF:
        raise DecodeError(f"id 0x{can_id:X} is not an 11-bit identifier")
    if can_id == 0x000:
        codec = _make_codec(Nmt, 0, "NMT")
    elif can_id == 0x080:
        codec = _make_codec(Sync, 0, "SYNC")
    else:
        base, node = can_id & 0x780, can_id & 0x7F
        known = _PER_NODE.get(base)
        if known is None or node == 0:
            raise DecodeError(f"unknown id 0x{can_id:03X}")
        codec = _make_codec(known[0], node, known[1])
    _DECODERS[can_id] = codec
    return codec


def decode(can_id: int, data: bytes | bytearray | memoryview) -> Frame:
    """Decode ``(can_id, data)`` into a typed frame; raise :class:`DecodeError` if unknown or malformed."""
    codec = _DECODERS.get(can_id) or _decoder(can_id)
    n = len(data)
    if n < codec.length:
        if n == 0 and codec.cls is Sync:
            return Sync(None)
        raise DecodeError(f"id 0x{can_id:03X} ({codec.name}): expected {codec.length} data bytes, got {n}")
    payload = bytes(data[:codec.length])
    if codec.cls is SdoFrame:
        return SdoFrame(codec.node, codec.message.name.startswith(_SDO_RX), payload)
    values = codec.packer.unpack(payload)
    for k, lo, hi in codec.ranges:
        if not lo <= values[k] <= hi:
            raise DecodeError(f'id 0x{can_id:03X}: signal "{codec.signals[k]}" of message "{codec.name}" '
                              f"is {values[k]}, outside [{lo}, {hi}]")
    for k, allowed in codec.closed:
        if values[k] not in allowed:
            raise DecodeError(f'id 0x{can_id:03X}: signal "{codec.signals[k]}" of message "{codec.name}" '
                              f"is {values[k]}, not one of {', '.join(map(str, sorted(allowed)))}")
    if codec.node:
        return codec.cls(codec.node, *values)
    return codec.cls(*values)


def describe(can_id: int, data: bytes | bytearray | memoryview
             ) -> tuple[str, Frame, tuple[tuple[str, int | str], ...]]:
    """A frame as the DBC names it: ``(message name, typed frame, ((signal, value), ...))``, a value
    the DBC's value table names given by that name (``NmtState`` 5 is ``"OPERATIONAL"``). SDO
    frames carry no signals here (``protocol.sdo`` parses them). Raises :class:`DecodeError` as
    :func:`decode` does."""
    frame = decode(can_id, data)
    codec = _DECODERS[can_id]
    if codec.cls is SdoFrame:
        return codec.name, frame, ()
    named: list[tuple[str, int | str]] = []
    for sig_name, field in zip(codec.signals, codec.fields):
        v = getattr(frame, field)
        if v is None:
            continue
        choices = codec.message.get_signal_by_name(sig_name).choices or {}
        label = choices.get(v)
        named.append((sig_name, str(label) if label is not None else v))
    return codec.name, frame, tuple(named)
