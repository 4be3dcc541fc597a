"""One exception tree for the whole project.

::

    IcddrError
     +-- EncodeError        a value does not fit the frame (names signal, bound, value)
     +-- DecodeError        a frame is malformed or unknown
     +-- BusError           the CAN bus failed (wraps python-can errors)
     +-- ClockOverrunError  real-time mode fell behind the wall clock
     +-- ProtocolError      a peer broke the protocol (bad version, no answer, wrong counter)
     |    +-- LinkLostError the other process of a cross-process lockstep session stopped answering
     +-- AxisFaultError     an axis reported a fault; carries the fault code table
     +-- SdoAbortedError    an SDO transfer was aborted (protocol.sdo; carries the CiA 301 abort code)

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


class LinkLostError(ProtocolError):
    """The other process of a cross-process lockstep session (the rig, or the master granting it
    time) stopped answering: nothing more can be measured over this link."""


class SdoTimeoutError(ProtocolError):
    """No SDO response within the client's timeout (the client then aborts with 0x05040000)."""


class AxisFaultError(IcddrError):
    """An axis latched a fault.

    ``code`` is a :class:`protocol.faults.FaultCode`, or None when the master saw the FAULT state in
    a statusword but not the EMCY that names it (lost on the bus; 0x2006 holds it); ``info`` is the
    fault-specific word.
    """

    def __init__(self, node_id: int, code: int | None, info: int = 0) -> None:
        from protocol.faults import describe_fault

        self.node_id = node_id
        self.code = code
        self.info = info
        if code is None:
            super().__init__(f"axis {node_id}: in FAULT, code not known (its EMCY was not received; "
                             "the axis holds it in 0x2006)")
        else:
            super().__init__(f"axis {node_id}: fault {code} ({describe_fault(code)}), info={info}")
