"""The axis's object dictionary values and the SDO rules (protocol/objects.py, SPEC.md)."""

from __future__ import annotations

from axis_fw import defaults
from protocol import messages as m
from protocol.objects import OBJECTS, Access, Obj, from_raw
from protocol.timing import DEFAULT_HEARTBEAT_MS, DEFAULT_HEARTBEAT_TIMEOUT_MS

#: Firmware version (major, minor, patch).
FIRMWARE_VERSION: tuple[int, int, int] = (1, 0, 0)

#: CiA 301 abort codes.
ABORT_NO_OBJECT = 0x06020000
ABORT_READ_ONLY = 0x06010002
ABORT_RANGE = 0x06090030


def factory_parameters(node_id: int) -> dict[int, int | float]:
    """Power-up values of every stored object."""
    ij = defaults.IJ_DEFAULTS.get(node_id, defaults.IJ_DEFAULTS[2])
    return {
        Obj.DEVICE_TYPE: 1,
        Obj.CONSUMER_HEARTBEAT_MS: DEFAULT_HEARTBEAT_TIMEOUT_MS,
        Obj.PRODUCER_HEARTBEAT_MS: DEFAULT_HEARTBEAT_MS,
        Obj.IDENTITY: (m.PROTOCOL_VERSION[0] << 24) | (m.PROTOCOL_VERSION[1] << 16)
        | (FIRMWARE_VERSION[0] << 8) | FIRMWARE_VERSION[1],
        Obj.ROT_OFFSET: 0,
        Obj.DEMAND_LIMIT: defaults.DEMAND_LIMIT,
        Obj.POSITION_MIN: defaults.POSITION_MIN,
        Obj.POSITION_MAX: defaults.POSITION_MAX,
        Obj.CAL_DEMAND: defaults.CAL_DEMAND,
        Obj.DANGER_MARGIN: defaults.DANGER_MARGIN,
        Obj.IJ_B1: ij.b1, Obj.IJ_A1: ij.a1, Obj.IJ_A2: ij.a2, Obj.IJ_A3: ij.a3,
    }


def check_write(index: int, raw: int) -> tuple[int | float, int]:
    """Decode a write to ``index``: (value, 0) if allowed, else (0, abort code)."""
    d = OBJECTS.get(index)
    if d is None:
        return 0, ABORT_NO_OBJECT
    if d.access is Access.RO:
        return 0, ABORT_READ_ONLY
    value = from_raw(index, raw)
    if value != value or not d.minimum <= value <= d.maximum:  # NaN or out of range
        return 0, ABORT_RANGE
    return value, 0
