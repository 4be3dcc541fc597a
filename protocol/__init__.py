"""The CAN contract between master and axis controllers: the only thing they share.

``icddr.dbc`` is the single source of truth for frame layouts; ``messages`` is a typed layer over
it; ``SPEC.md`` describes frames, timing, the node state machine and the fault codes.
"""

from protocol.errors import (
    AxisFaultError,
    BusError,
    ClockOverrunError,
    DecodeError,
    EncodeError,
    IcddrError,
    ParameterAbortError,
    ProtocolError,
)
from protocol.faults import FaultCode
from protocol.ids import AXIS_NODE_IDS, MASTER_NODE_ID, FunctionCode
from protocol.messages import (
    PROTOCOL_VERSION,
    SDO_READ,
    SDO_WRITE,
    START_NOW,
    Demand,
    Emcy,
    Feedback,
    Frame,
    Heartbeat,
    Identity,
    Mode,
    Move,
    Nmt,
    SdoRequest,
    SdoResponse,
    Sync,
    decode,
    encode,
)
from protocol.objects import Obj
from protocol.states import AxisMode, NmtCommand, NodeState

__all__ = [
    "AXIS_NODE_IDS", "MASTER_NODE_ID", "PROTOCOL_VERSION", "SDO_READ", "SDO_WRITE", "START_NOW",
    "AxisFaultError", "AxisMode", "BusError", "ClockOverrunError", "DecodeError", "Demand", "Emcy",
    "EncodeError", "FaultCode", "Feedback", "Frame", "FunctionCode", "Heartbeat", "IcddrError",
    "Identity", "Mode", "Move", "Nmt", "NmtCommand", "NodeState", "Obj", "ParameterAbortError",
    "ProtocolError", "SdoRequest", "SdoResponse", "Sync", "decode", "encode",
]
