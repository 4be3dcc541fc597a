"""The CAN contract between master and axis controllers: the only thing they share.

CANopen on the wire: CiA 301 communication and CiA 402 drive control. ``dictionary`` is the one
object dictionary (data model in ``od``); ``generate`` writes the EDS (``icddr_axis.eds``) and the
DBC (``icddr.dbc``) from it; ``messages`` is the typed frame layer over the DBC; ``sdo``, ``cia402``
and ``states`` hold the services' codes and tables; ``SPEC.md`` describes frames, timing, states and
faults. ``compiled`` is not the contract but lives here for the layering: the project's one way to
compile with numba, which the firmware, the master (its identification model) and the rig share,
and ``protocol`` is the one package both sides may import.
"""

from protocol.errors import (
    AxisFaultError,
    BusError,
    ClockOverrunError,
    DecodeError,
    EncodeError,
    IcddrError,
    ProtocolError,
)
from protocol.faults import FaultCode
from protocol.ids import AXIS_NODE_IDS, MASTER_NODE_ID, FunctionCode

__all__ = [
    "AXIS_NODE_IDS", "MASTER_NODE_ID", "AxisFaultError", "BusError", "ClockOverrunError", "DecodeError",
    "EncodeError", "FaultCode", "FunctionCode", "IcddrError", "ProtocolError",
]
