"""Fault codes (EMCY_Fault) and their CiA 301 emergency error codes (EMCY_ErrorCode)."""

from __future__ import annotations

import enum


class FaultCode(enum.IntEnum):
    """Axis fault codes (EMCY manufacturer byte 0, object 0x2006).

    A latching fault takes the CiA 402 drive through FAULT REACTION ACTIVE to FAULT, where it stays
    until a controlword fault reset (bit 7) or NMT RESET_NODE. Warnings send an EMCY only."""

    NONE = 0
    WATCHDOG = 1  #: the task table stopped triggering the watchdog
    DANGERFLAG = 2  #: a task raised the Dangerflag (position far beyond limits)
    EXTERNAL_SHUTDOWN = 3  #: the external shutdown input was asserted
    HEARTBEAT_LOST = 4  #: master heartbeat not seen within the consumer timeout
    POSITION_LIMIT = 5  #: position beyond the soft limit while driving outwards too long
    RX_MALFORMED = 6  #: (warning, no latch) a malformed or unknown frame was received
    DEMAND_TIMEOUT = 7  #: mode -1 and no accepted DEMAND for three cycle periods (0x1006)
    CALIBRATION_FAILED = 8  #: RotOffset commissioning did not settle
    RX_OVERFLOW = 9  #: (warning, no latch) the receive mailbox overflowed
    FOLLOWING_ERROR = 10  #: profile position: |target - position| beyond 0x6065 for 0x6066 ms
    BUS_OFF = 11  #: the node's own CAN controller went bus-off (reported after the recovery)


#: (CiA 301 emergency error code, error register, latches?) per fault.
FAULT_TABLE: dict[FaultCode, tuple[int, int, bool, str]] = {
    FaultCode.NONE: (0x0000, 0x00, False, "no fault / error reset"),
    FaultCode.WATCHDOG: (0x6010, 0x81, True, "software reset (watchdog)"),
    FaultCode.DANGERFLAG: (0xFF01, 0x81, True, "Dangerflag raised"),
    FaultCode.EXTERNAL_SHUTDOWN: (0x9000, 0x81, True, "external error (shutdown request)"),
    FaultCode.HEARTBEAT_LOST: (0x8130, 0x11, True, "life guard / heartbeat error"),
    FaultCode.POSITION_LIMIT: (0xFF02, 0x81, True, "position limit"),
    FaultCode.RX_MALFORMED: (0x8200, 0x11, False, "protocol error (malformed or unknown frame)"),
    FaultCode.DEMAND_TIMEOUT: (0x8250, 0x11, True, "RPDO timeout (no DEMAND)"),
    FaultCode.CALIBRATION_FAILED: (0xFF03, 0x81, True, "RotOffset commissioning failed"),
    FaultCode.RX_OVERFLOW: (0x8110, 0x11, False, "CAN overrun (receive mailbox)"),
    FaultCode.FOLLOWING_ERROR: (0x8611, 0x21, True, "following error"),
    FaultCode.BUS_OFF: (0x8140, 0x11, True, "recovered from bus off"),
}


def emcy_code(code: int) -> tuple[int, int]:
    """(CiA 301 error code, error register) for a fault code."""
    entry = FAULT_TABLE.get(FaultCode(code)) if code in FaultCode._value2member_map_ else None
    if entry is None:
        return 0xFF00, 0x81
    return entry[0], entry[1]


def latches(code: int) -> bool:
    """Whether this fault latches the axis into FAULT."""
    try:
        return FAULT_TABLE[FaultCode(code)][2]
    except (ValueError, KeyError):
        return True


def describe_fault(code: int) -> str:
    """Human-readable text for a fault code."""
    try:
        return FAULT_TABLE[FaultCode(code)][3]
    except (ValueError, KeyError):
        return "unknown fault"
