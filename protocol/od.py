"""The axis object dictionary: the one source of truth for the EDS, the DBC and both ends of the wire.

Every object the node serves is declared here once, with its CiA 301 data type, access, default,
range and units. ``protocol/generate.py`` writes ``icddr_axis.eds`` (CiA 306) and ``icddr.dbc`` from
it; the firmware's object store (``axis_fw/objects.py``) and the master's codecs read it.

Index ranges (CiA 301 / CiA 402):

* 0x1000..0x1FFF communication profile (CiA 301), PDO parameters at 0x1400/0x1600/0x1800/0x1A00;
* 0x2000..0x5FFF manufacturer objects: the thesis's signals (RotOffset, the Eq 5-4 coefficients, ...);
* 0x6000..0x9FFF the drive profile (CiA 402): controlword, statusword, modes, positions.

A default that depends on the node id is a :class:`NodeIdPlus` (written ``$NODEID+0x180`` in the EDS).
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any


class DataType(enum.IntEnum):
    """CiA 301 static data types (the EDS ``DataType`` codes)."""

    BOOLEAN = 0x0001
    INTEGER8 = 0x0002
    INTEGER16 = 0x0003
    INTEGER32 = 0x0004
    UNSIGNED8 = 0x0005
    UNSIGNED16 = 0x0006
    UNSIGNED32 = 0x0007
    REAL32 = 0x0008
    VISIBLE_STRING = 0x0009


#: struct format (little-endian) of each fixed-size type.
STRUCT_FORMAT: dict[DataType, str] = {
    DataType.BOOLEAN: "<B", DataType.INTEGER8: "<b", DataType.INTEGER16: "<h", DataType.INTEGER32: "<i",
    DataType.UNSIGNED8: "<B", DataType.UNSIGNED16: "<H", DataType.UNSIGNED32: "<I", DataType.REAL32: "<f",
}

#: natural range of each integer type (inclusive).
TYPE_RANGE: dict[DataType, tuple[int, int]] = {
    DataType.BOOLEAN: (0, 1), DataType.INTEGER8: (-2**7, 2**7 - 1), DataType.INTEGER16: (-2**15, 2**15 - 1),
    DataType.INTEGER32: (-2**31, 2**31 - 1), DataType.UNSIGNED8: (0, 2**8 - 1),
    DataType.UNSIGNED16: (0, 2**16 - 1), DataType.UNSIGNED32: (0, 2**32 - 1),
}


class Access(enum.Enum):
    """EDS AccessType."""

    RO = "ro"
    RW = "rw"
    WO = "wo"
    CONST = "const"

    @property
    def readable(self) -> bool:
        return self is not Access.WO

    @property
    def writable(self) -> bool:
        return self in (Access.RW, Access.WO)


class ObjectType(enum.IntEnum):
    """EDS ObjectType codes."""

    VAR = 0x7
    ARRAY = 0x8
    RECORD = 0x9


@dataclass(frozen=True)
class NodeIdPlus:
    """A default of ``node id + offset`` (EDS ``$NODEID+0x...``)."""

    offset: int

    def resolve(self, node_id: int) -> int:
        return self.offset + node_id


Value = int | float | str


@dataclass(frozen=True)
class Entry:
    """One variable: a VAR object or one sub-index of an ARRAY/RECORD."""

    index: int
    subindex: int
    name: str
    data_type: DataType
    access: Access
    default: Value | NodeIdPlus = 0
    minimum: int | float | None = None  #: written as LowLimit; None = the type's own range
    maximum: int | float | None = None  #: written as HighLimit
    pdo_mappable: bool = False
    #: values a write may take, when the range alone does not say it (e.g. mode codes)
    allowed: tuple[int, ...] | None = None
    #: values a write may take outside [minimum, maximum] (0x1006: 0 = not used, CiA 301)
    also: tuple[int, ...] = ()
    doc: str = ""

    @property
    def size_bytes(self) -> int:
        """Encoded size [bytes] (strings: the default's length)."""
        if self.data_type is DataType.VISIBLE_STRING:
            return len(str(self.default).encode("ascii"))
        return struct.calcsize(STRUCT_FORMAT[self.data_type])

    @property
    def bits(self) -> int:
        return 8 * self.size_bytes

    def default_for(self, node_id: int) -> Value:
        d = self.default
        return d.resolve(node_id) if isinstance(d, NodeIdPlus) else d

    def limits(self) -> tuple[float, float] | None:
        """(low, high) a written value must lie in, or None for strings."""
        if self.data_type is DataType.VISIBLE_STRING:
            return None
        if self.data_type is DataType.REAL32:
            lo, hi = -3.4e38, 3.4e38
        else:
            lo, hi = TYPE_RANGE[self.data_type]
        return (lo if self.minimum is None else self.minimum, hi if self.maximum is None else self.maximum)

    def encode(self, value: Value) -> bytes:
        """Value -> little-endian bytes as they travel in SDO and PDO."""
        if self.data_type is DataType.VISIBLE_STRING:
            return str(value).encode("ascii")
        fmt = STRUCT_FORMAT[self.data_type]
        if self.data_type is DataType.REAL32:
            return struct.pack(fmt, float(value))
        return struct.pack(fmt, int(value))

    def decode(self, data: bytes) -> Value:
        """Bytes -> value; ``data`` must have exactly :attr:`size_bytes` bytes (not for strings)."""
        if self.data_type is DataType.VISIBLE_STRING:
            return data.decode("ascii", errors="replace")
        (v,) = struct.unpack(STRUCT_FORMAT[self.data_type], data)
        return v


@dataclass(frozen=True)
class Object:
    """An object of the dictionary: a VAR (one entry, sub-index 0) or an ARRAY/RECORD."""

    index: int
    name: str
    object_type: ObjectType
    entries: tuple[Entry, ...]
    doc: str = ""

    def __getitem__(self, subindex: int) -> Entry:
        for e in self.entries:
            if e.subindex == subindex:
                return e
        raise KeyError(subindex)

    def subindices(self) -> tuple[int, ...]:
        return tuple(e.subindex for e in self.entries)


@dataclass(frozen=True)
class ObjectDictionary:
    objects: tuple[Object, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        seen: set[int] = set()
        for o in self.objects:
            if o.index in seen:
                raise ValueError(f"object 0x{o.index:04X} declared twice")
            seen.add(o.index)

    def __iter__(self) -> Iterator[Object]:
        return iter(self.objects)

    def __contains__(self, index: object) -> bool:
        return any(o.index == index for o in self.objects)

    def __getitem__(self, index: int) -> Object:
        for o in self.objects:
            if o.index == index:
                return o
        raise KeyError(index)

    def entry(self, index: int, subindex: int = 0) -> Entry:
        """The entry at (index, subindex); KeyError if either does not exist."""
        return self[index][subindex]

    def entries(self) -> Iterator[Entry]:
        for o in self.objects:
            yield from o.entries


# ----------------------------------------------------------------------------- builders
def var(index: int, name: str, dt: DataType, access: Access, default: Value | NodeIdPlus = 0,
        doc: str = "", **kw: Any) -> Object:
    return Object(index, name, ObjectType.VAR, (Entry(index, 0, name, dt, access, default, doc=doc, **kw),),
                  doc)


def _count(index: int, n: int, access: Access = Access.RO) -> Entry:
    return Entry(index, 0, "Highest sub-index supported", DataType.UNSIGNED8, access, n)


def record(index: int, name: str, members: list[Entry], doc: str = "",
           object_type: ObjectType = ObjectType.RECORD) -> Object:
    highest = max(e.subindex for e in members)
    return Object(index, name, object_type, (_count(index, highest), *members), doc)


def sub(index: int, subindex: int, name: str, dt: DataType, access: Access,
        default: Value | NodeIdPlus = 0, doc: str = "", **kw: Any) -> Entry:
    return Entry(index, subindex, name, dt, access, default, doc=doc, **kw)


U8, U16, U32 = DataType.UNSIGNED8, DataType.UNSIGNED16, DataType.UNSIGNED32
I8, I16, I32 = DataType.INTEGER8, DataType.INTEGER16, DataType.INTEGER32
F32, STR = DataType.REAL32, DataType.VISIBLE_STRING
RO, RW, CONST = Access.RO, Access.RW, Access.CONST
