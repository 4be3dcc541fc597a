"""One exception tree for the whole project.

::

    IcddrError
     +-- EncodeError        a value does not fit the frame (names signal, bound, value)
     +-- DecodeError        a frame is malformed or unknown
     +-- BusError           the CAN bus failed (wraps python-can errors)
     +-- ClockOverrunError  real-time mode fell behind the wall clock
     +-- ProtocolError      a peer broke the protocol (bad version, no answer, wrong counter)
     +-- AxisFaultError     an axis reported a fault; carries the fault code table
     +-- ParameterAbortError  an SDO-style parameter request was aborted (carries the abort code)

Bad arguments to functions raise :class:`ValueError` as usual.
"""

from __future__ import annotations


class IcddrError(Exception):
    """Root of every error raised on purpose by this project."""


class EncodeError(IcddrError, ValueError):
    """A value cannot be encoded into a frame."""


class DecodeError(IcddrError):
    """A received frame is malformed (wrong length, value out of range) or unknown."""


class BusError(IcddrError):
    """The CAN bus failed."""


class ClockOverrunError(IcddrError, RuntimeError):
    """Real-time pacing fell behind the wall clock."""


class ProtocolError(IcddrError):
    """A peer broke the protocol contract."""


class AxisFaultError(IcddrError):
    """An axis latched a fault.

    ``code`` is a :class:`protocol.faults.FaultCode`; ``info`` is the fault-specific word.
    """

    def __init__(self, node_id: int, code: int, info: int = 0) -> None:
        from protocol.faults import describe_fault

        self.node_id = node_id
        self.code = code
        self.info = info
        super().__init__(f"axis {node_id}: fault {code} ({describe_fault(code)}), info={info}")


class ParameterAbortError(IcddrError):
    """A parameter read/write was aborted by the axis (CiA 301 SDO abort code)."""

    def __init__(self, node_id: int, index: int, abort_code: int) -> None:
        from protocol.objects import describe_abort

        self.node_id = node_id
        self.index = index
        self.abort_code = abort_code
        super().__init__(
            f"axis {node_id}: parameter 0x{index:04X} aborted with 0x{abort_code:08X} "
            f"({describe_abort(abort_code)})"
        )
