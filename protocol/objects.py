"""The axis object dictionary: parameters readable/writable with SDO_REQ / SDO_RESP.

Values travel as a raw 32-bit word; each object says how to read it (``u32``, ``s32`` or ``f32``,
IEEE-754 single). Indices below 0x2000 follow CiA 301 where an equivalent object exists.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass


class ObjType(enum.Enum):
    U32 = "u32"
    S32 = "s32"
    F32 = "f32"


class Access(enum.Enum):
    RO = "ro"
    RW = "rw"


@dataclass(frozen=True)
class ObjectDef:
    """One object of the dictionary."""

    index: int
    name: str
    type: ObjType
    access: Access
    minimum: float
    maximum: float
    doc: str


class Obj(enum.IntEnum):
    DEVICE_TYPE = 0x1000
    CONSUMER_HEARTBEAT_MS = 0x1016
    PRODUCER_HEARTBEAT_MS = 0x1017
    IDENTITY = 0x1018
    ROT_OFFSET = 0x2000
    DEMAND_LIMIT = 0x2001
    POSITION_MIN = 0x2002
    POSITION_MAX = 0x2003
    IJ_B1 = 0x2004
    IJ_A1 = 0x2005
    IJ_A2 = 0x2006
    IJ_A3 = 0x2007
    CAL_DEMAND = 0x2008
    RX_ERRORS = 0x2009
    FAULT_CODE = 0x200A
    DANGER_MARGIN = 0x200B
    EXTERNAL_SHUTDOWN = 0x200C
    POSITION_UNWRAPPED = 0x200D


_I32 = 2**31 - 1

OBJECTS: dict[int, ObjectDef] = {
    d.index: d
    for d in (
        ObjectDef(Obj.DEVICE_TYPE, "device_type", ObjType.U32, Access.RO, 0, 2**32 - 1,
                  "1 = IC DDR axis controller"),
        ObjectDef(Obj.CONSUMER_HEARTBEAT_MS, "consumer_heartbeat_ms", ObjType.U32, Access.RW, 0, 60000,
                  "master-heartbeat timeout [ms]; 0 disables the consumer"),
        ObjectDef(Obj.PRODUCER_HEARTBEAT_MS, "producer_heartbeat_ms", ObjType.U32, Access.RW, 10, 60000,
                  "own heartbeat period [ms]"),
        ObjectDef(Obj.IDENTITY, "identity", ObjType.U32, Access.RO, 0, 2**32 - 1,
                  "protocol major<<24 | minor<<16 | fw major<<8 | fw minor"),
        ObjectDef(Obj.ROT_OFFSET, "rot_offset", ObjType.U32, Access.RW, 0, 65535,
                  "RotOffset [RDC counts] (appendix B); set by CALIBRATE"),
        ObjectDef(Obj.DEMAND_LIMIT, "demand_limit", ObjType.U32, Access.RW, 0, 32767,
                  "|voltage demand| limit [counts] (SetLimits); chapter 5 uses 26000"),
        ObjectDef(Obj.POSITION_MIN, "position_min", ObjType.S32, Access.RW, -_I32, _I32,
                  "soft lower position limit [counts, unwrapped]"),
        ObjectDef(Obj.POSITION_MAX, "position_max", ObjType.S32, Access.RW, -_I32, _I32,
                  "soft upper position limit [counts, unwrapped]"),
        ObjectDef(Obj.IJ_B1, "ij_b1", ObjType.F32, Access.RW, -10, 10, "Eq 5-4 b1 [1]"),
        ObjectDef(Obj.IJ_A1, "ij_a1", ObjType.F32, Access.RW, -1e6, 1e6, "Eq 5-4 a1 [counts/count]"),
        ObjectDef(Obj.IJ_A2, "ij_a2", ObjType.F32, Access.RW, -1e6, 1e6, "Eq 5-4 a2 [counts/count]"),
        ObjectDef(Obj.IJ_A3, "ij_a3", ObjType.F32, Access.RW, -1e6, 1e6, "Eq 5-4 a3 [counts/count]"),
        ObjectDef(Obj.CAL_DEMAND, "cal_demand", ObjType.U32, Access.RW, 0, 32767,
                  "phase amplitude used by CALIBRATE [demand counts]"),
        ObjectDef(Obj.RX_ERRORS, "rx_errors", ObjType.U32, Access.RO, 0, 2**32 - 1,
                  "malformed or unknown frames received since boot"),
        ObjectDef(Obj.FAULT_CODE, "fault_code", ObjType.U32, Access.RO, 0, 255, "latched fault code"),
        ObjectDef(Obj.DANGER_MARGIN, "danger_margin", ObjType.U32, Access.RW, 0, 65535,
                  "Dangerflag is raised this far beyond a soft limit [counts]"),
        ObjectDef(Obj.EXTERNAL_SHUTDOWN, "external_shutdown", ObjType.U32, Access.RO, 0, 1,
                  "state of the external shutdown request input"),
        ObjectDef(Obj.POSITION_UNWRAPPED, "position_unwrapped", ObjType.S32, Access.RO, -_I32, _I32,
                  "filtered position [counts, unwrapped multi-turn]"),
    )
}

#: CiA 301 SDO abort codes used by the axes.
ABORT_CODES: dict[int, str] = {
    0x05040001: "command specifier not valid",
    0x06010002: "attempt to write a read-only object",
    0x06020000: "object does not exist",
    0x06090030: "value range of parameter exceeded",
    0x08000022: "data cannot be transferred in the present device state",
}


def describe_abort(code: int) -> str:
    return ABORT_CODES.get(code, "unknown abort code")


def to_raw(index: int, value: float | int) -> int:
    """Encode a value for object ``index`` into the 32-bit SDO word."""
    d = OBJECTS.get(index)
    if d is None:
        raise ValueError(f"object 0x{index:04X} does not exist; known: "
                         + ", ".join(f"0x{i:04X}" for i in OBJECTS))
    if d.type is ObjType.F32:
        return int(struct.unpack("<I", struct.pack("<f", float(value)))[0])
    iv = int(value)
    if d.type is ObjType.S32:
        return iv & 0xFFFFFFFF
    return iv & 0xFFFFFFFF


def from_raw(index: int, raw: int) -> float | int:
    """Decode the 32-bit SDO word of object ``index``."""
    d = OBJECTS.get(index)
    if d is None:
        return raw
    if d.type is ObjType.F32:
        return float(struct.unpack("<f", struct.pack("<I", raw & 0xFFFFFFFF))[0])
    if d.type is ObjType.S32:
        return raw - (1 << 32) if raw & 0x80000000 else raw
    return raw
