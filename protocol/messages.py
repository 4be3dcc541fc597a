"""Typed frames: frozen dataclasses in, bytes out and back, through the DBC (cantools).

``encode(frame) -> (can_id, data)`` checks every value against the DBC (``strict=True``) and raises
:class:`EncodeError` naming signal, bound and value. ``decode(can_id, data)`` returns a dataclass or
raises :class:`DecodeError` (unknown id, wrong length, value outside the DBC range). cantools types
never leave this module.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from importlib import resources
from typing import Any, ClassVar, Union

import cantools

from protocol.errors import DecodeError, EncodeError
from protocol.ids import FunctionCode

#: Protocol version carried in IDENTITY (major must match; minor may differ).
PROTOCOL_VERSION: tuple[int, int] = (1, 0)
#: Every frame of this protocol is a classic CAN frame with 8 data bytes.
FRAME_DLC: int = 8


@functools.lru_cache(maxsize=1)
def database() -> Any:
    """The DBC, loaded once."""
    text = resources.files("protocol").joinpath("icddr.dbc").read_text()
    return cantools.database.load_string(text, database_format="dbc", strict=True)


@dataclass(frozen=True)
class Nmt:
    command: int  #: :class:`protocol.states.NmtCommand`
    node: int = 0  #: 0 = all nodes
    CODE: ClassVar[FunctionCode] = FunctionCode.NMT
    NAME: ClassVar[str] = "NMT"
    SIGNALS: ClassVar[dict[str, str]] = {"command": "NMT_Command", "node": "NMT_Node"}


@dataclass(frozen=True)
class Sync:
    counter: int  #: 0..255, wraps
    period_us: int  #: the master's cycle period [us]
    CODE: ClassVar[FunctionCode] = FunctionCode.SYNC
    NAME: ClassVar[str] = "SYNC"
    SIGNALS: ClassVar[dict[str, str]] = {"counter": "SYNC_Counter", "period_us": "SYNC_Period_us"}


@dataclass(frozen=True)
class Heartbeat:
    node: int
    state: int  #: CiA 301 heartbeat byte
    node_state: int  #: :class:`protocol.states.NodeState`
    CODE: ClassVar[FunctionCode] = FunctionCode.HEARTBEAT
    NAME: ClassVar[str] = "HEARTBEAT"
    SIGNALS: ClassVar[dict[str, str]] = {"state": "HB_State", "node_state": "HB_NodeState"}


@dataclass(frozen=True)
class Emcy:
    node: int
    error_code: int  #: CiA 301 emergency error code
    error_register: int
    fault: int  #: :class:`protocol.faults.FaultCode`
    info: int = 0
    CODE: ClassVar[FunctionCode] = FunctionCode.EMCY
    NAME: ClassVar[str] = "EMCY"
    SIGNALS: ClassVar[dict[str, str]] = {
        "error_code": "EMCY_ErrorCode", "error_register": "EMCY_ErrorRegister",
        "fault": "EMCY_Fault", "info": "EMCY_Info",
    }


@dataclass(frozen=True)
class Feedback:
    node: int
    position: int  #: filtered resolver position [RDC counts, 16 bit]
    counter: int  #: SYNC counter this feedback answers
    state: int  #: NodeState
    mode: int  #: AxisMode
    fault_latched: bool = False
    limit_active: bool = False
    demand_clipped: bool = False
    move_done: bool = False
    calibrated: bool = False
    rx_errors: int = 0  #: malformed/unknown frames received, modulo 256
    demand: int = 0  #: demand applied after limits [counts]
    CODE: ClassVar[FunctionCode] = FunctionCode.FEEDBACK
    NAME: ClassVar[str] = "FEEDBACK"
    SIGNALS: ClassVar[dict[str, str]] = {
        "position": "FB_Position", "counter": "FB_Counter", "state": "FB_State", "mode": "FB_Mode",
        "fault_latched": "FB_FaultLatched", "limit_active": "FB_LimitActive",
        "demand_clipped": "FB_DemandClipped", "move_done": "FB_MoveDone",
        "calibrated": "FB_Calibrated", "rx_errors": "FB_RxErrors", "demand": "FB_Demand",
    }


@dataclass(frozen=True)
class Demand:
    node: int
    counter: int  #: echoes the SYNC counter it answers
    voltage: int  #: signed voltage demand [counts]; 32768 counts = half the supply per phase
    CODE: ClassVar[FunctionCode] = FunctionCode.DEMAND
    NAME: ClassVar[str] = "DEMAND"
    SIGNALS: ClassVar[dict[str, str]] = {"counter": "DM_Counter", "voltage": "DM_Voltage"}


@dataclass(frozen=True)
class Mode:
    node: int
    mode: int  #: AxisMode
    fault_reset: bool = False
    CODE: ClassVar[FunctionCode] = FunctionCode.MODE
    NAME: ClassVar[str] = "MODE"
    SIGNALS: ClassVar[dict[str, str]] = {"mode": "MD_Mode", "fault_reset": "MD_FaultReset"}


#: MV_StartCounter value meaning "start at once".
START_NOW: int = 255


@dataclass(frozen=True)
class Move:
    node: int
    target: int  #: absolute target [counts, unwrapped]
    duration_ms: int  #: cycloid duration t_f [ms] (Eq 5-3)
    start_counter: int = START_NOW  #: start when this SYNC counter arrives
    move_id: int = 0
    CODE: ClassVar[FunctionCode] = FunctionCode.MOVE
    NAME: ClassVar[str] = "MOVE"
    SIGNALS: ClassVar[dict[str, str]] = {
        "target": "MV_Target", "duration_ms": "MV_Duration_ms",
        "start_counter": "MV_StartCounter", "move_id": "MV_Id",
    }


@dataclass(frozen=True)
class Identity:
    node: int
    protocol_major: int
    protocol_minor: int
    fw_major: int
    fw_minor: int
    fw_patch: int
    node_id: int
    device_type: int = 1
    CODE: ClassVar[FunctionCode] = FunctionCode.IDENTITY
    NAME: ClassVar[str] = "IDENTITY"
    SIGNALS: ClassVar[dict[str, str]] = {
        "protocol_major": "ID_ProtocolMajor", "protocol_minor": "ID_ProtocolMinor",
        "fw_major": "ID_FwMajor", "fw_minor": "ID_FwMinor", "fw_patch": "ID_FwPatch",
        "node_id": "ID_NodeId", "device_type": "ID_DeviceType",
    }


#: SDO operations.
SDO_READ: int = 1
SDO_WRITE: int = 2


@dataclass(frozen=True)
class SdoRequest:
    node: int
    req_id: int  #: the response echoes it
    op: int  #: SDO_READ or SDO_WRITE
    index: int
    value: int = 0  #: raw 32-bit word (see protocol.objects.to_raw)
    CODE: ClassVar[FunctionCode] = FunctionCode.SDO_REQ
    NAME: ClassVar[str] = "SDO_REQ"
    SIGNALS: ClassVar[dict[str, str]] = {
        "req_id": "SQ_ReqId", "op": "SQ_Op", "index": "SQ_Index", "value": "SQ_Value",
    }


@dataclass(frozen=True)
class SdoResponse:
    node: int
    req_id: int
    status: int  #: 0 ok, 1 aborted (value is then the abort code)
    index: int
    value: int = 0
    CODE: ClassVar[FunctionCode] = FunctionCode.SDO_RESP
    NAME: ClassVar[str] = "SDO_RESP"
    SIGNALS: ClassVar[dict[str, str]] = {
        "req_id": "SR_ReqId", "status": "SR_Status", "index": "SR_Index", "value": "SR_Value",
    }


Frame = Union[  # noqa: UP007  (a runtime alias; `X | Y` of classes needs 3.10 at import)
    Nmt, Sync, Heartbeat, Emcy, Feedback, Demand, Mode, Move, Identity, SdoRequest, SdoResponse
]

_BROADCAST = (Nmt, Sync)
_PER_NODE = (Heartbeat, Emcy, Feedback, Demand, Mode, Move, Identity, SdoRequest, SdoResponse)
_BY_CODE: dict[int, type] = {int(c.CODE): c for c in _PER_NODE}


def _message_for(cls: Any, node: int) -> Any:
    db = database()
    if cls in _BROADCAST:
        return db.get_message_by_name(cls.NAME)
    name = f"{cls.NAME}_{node}"
    try:
        return db.get_message_by_name(name)
    except KeyError:
        # nodes beyond the DBC's explicit ones share node 1's layout
        return db.get_message_by_name(f"{cls.NAME}_1")


def can_id_of(frame: Frame) -> int:
    """The 11-bit id a frame travels with."""
    if isinstance(frame, _BROADCAST):
        return int(frame.CODE)
    node = int(frame.node)
    if not 1 <= node <= 127:
        raise EncodeError(f"node id must be 1..127 in {type(frame).__name__}, but got {node}")
    return int(frame.CODE) + node


def encode(frame: Frame) -> tuple[int, bytes]:
    """Encode a typed frame into (can_id, 8 data bytes)."""
    can_id = can_id_of(frame)
    node = getattr(frame, "node", 0)
    msg = _message_for(type(frame), node)
    values = {sig: int(getattr(frame, field)) for field, sig in frame.SIGNALS.items()}
    try:
        data = msg.encode(values, strict=True, padding=True)
    except Exception as exc:  # cantools raises EncodeError or its own subclasses
        raise EncodeError(str(exc)) from exc
    return can_id, bytes(data)


def decode(can_id: int, data: bytes | bytearray) -> Frame:
    """Decode (can_id, data) into a typed frame; raise DecodeError if unknown or malformed."""
    if not 0 <= can_id <= 0x7FF:
        raise DecodeError(f"id 0x{can_id:X} is not an 11-bit identifier")
    if len(data) != FRAME_DLC:
        raise DecodeError(f"id 0x{can_id:03X}: expected {FRAME_DLC} data bytes, got {len(data)}")
    cls: Any
    node = can_id & 0x7F
    if can_id == int(FunctionCode.NMT):
        cls, node = Nmt, 0
    elif can_id == int(FunctionCode.SYNC):
        cls, node = Sync, 0
    else:
        code = can_id & 0x780
        if node == 0 or code not in _BY_CODE:
            raise DecodeError(f"unknown id 0x{can_id:03X}")
        cls = _BY_CODE[code]
    msg = _message_for(cls, node)
    try:
        raw = msg.decode(bytes(data), decode_choices=False, scaling=False)
    except Exception as exc:
        raise DecodeError(f"id 0x{can_id:03X}: {exc}") from exc
    kwargs: dict[str, Any] = {}
    for field, sig_name in cls.SIGNALS.items():
        sig = msg.get_signal_by_name(sig_name)
        v = int(raw[sig_name])
        if (sig.minimum is not None and v < sig.minimum) or (sig.maximum is not None and v > sig.maximum):
            raise DecodeError(
                f'signal "{sig_name}" of message "{msg.name}" is {v}, outside '
                f"[{sig.minimum}, {sig.maximum}]"
            )
        ftype = next(f.type for f in dataclasses.fields(cls) if f.name == field)
        kwargs[field] = bool(v) if ftype in ("bool", bool) else v
    if cls not in _BROADCAST:
        kwargs["node"] = node
    frame: Frame = cls(**kwargs)
    return frame
