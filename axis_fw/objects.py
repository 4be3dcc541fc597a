"""The node's object store: the values behind ``protocol.dictionary.DICTIONARY``, with CiA 301 checks.

The firmware's tasks read and write values directly (:meth:`ObjectStore.get`, :meth:`ObjectStore.set`:
no checks, no bytes). The SDO server goes through :meth:`ObjectStore.sdo_read` and
:meth:`ObjectStore.sdo_write`, which check existence, access, length, range and allowed values and
raise :class:`protocol.sdo.SdoAbort` with the CiA 301 abort code for each refusal. Objects whose value
is live (the statusword, the position) are served by *read hooks*; writes with side effects (the
controlword, RotOffset) call *write hooks*, which may refuse with an abort of their own.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from protocol.dictionary import DICTIONARY
from protocol.od import DataType, Entry, ObjectDictionary, Value
from protocol.sdo import (
    ABORT_LENGTH_HIGH,
    ABORT_LENGTH_LOW,
    ABORT_NO_OBJECT,
    ABORT_NO_SUBINDEX,
    ABORT_RANGE,
    ABORT_RANGE_HIGH,
    ABORT_RANGE_LOW,
    ABORT_READ_ONLY,
    ABORT_WRITE_ONLY,
    SdoAbort,
)

Key = tuple[int, int]


class ObjectStore:
    """Values of every entry of the dictionary for one node."""

    def __init__(self, node_id: int, dictionary: ObjectDictionary = DICTIONARY,
                 hidden: ObjectDictionary | None = None) -> None:
        self.node_id = node_id
        #: what the SDO server serves; ``hidden`` objects hold values the firmware uses but the wire
        #: never shows (the generic profile's 0x20xx objects)
        self.dictionary = dictionary
        self.hidden = hidden
        self._values: dict[Key, Value] = {}
        self.read_hooks: dict[Key, Callable[[], Value]] = {}  #: live values
        #: side effects of a write; called with the checked value before it is stored
        self.write_hooks: dict[Key, Callable[[Value], None]] = {}
        #: bumped by every write (:meth:`set`, :meth:`sdo_write`, :meth:`reset`): the firmware caches
        #: the configuration its tasks read every cycle and refreshes it when this moves
        self.version = 0
        self.reset()

    def reset(self, communication_only: bool = False) -> None:
        """Back to the defaults: all (reset node), or 0x1000..0x1FFF only (reset communication)."""
        self.version += 1
        entries = list(self.dictionary.entries())
        if self.hidden is not None:
            entries += list(self.hidden.entries())
        for e in entries:
            if communication_only and not 0x1000 <= e.index <= 0x1FFF:
                continue
            self._values[(e.index, e.subindex)] = e.default_for(self.node_id)

    # -------------------------------------------------------------- direct access (firmware)
    def get(self, index: int, subindex: int = 0) -> Value:
        hook = self.read_hooks.get((index, subindex))
        return hook() if hook is not None else self._values[(index, subindex)]

    def set(self, index: int, subindex: int, value: Value) -> None:
        self._values[(index, subindex)] = value
        self.version += 1

    # -------------------------------------------------------------- SDO access (checked)
    @staticmethod
    def entry(index: int, subindex: int) -> Entry:
        """The entry (of the icddr profile's dictionary: :class:`ProfileStore` serves another), or
        the abort for a missing object or sub-index."""
        return _lookup(DICTIONARY, index, subindex)

    def sdo_read(self, index: int, subindex: int) -> bytes:
        e = self.entry(index, subindex)
        if not e.access.readable:
            raise SdoAbort(ABORT_WRITE_ONLY)
        return e.encode(self.get(index, subindex))

    def sdo_write(self, index: int, subindex: int, data: bytes) -> None:
        e = self.entry(index, subindex)
        if not e.access.writable:
            raise SdoAbort(ABORT_READ_ONLY)
        value = check_value(e, data)
        hook = self.write_hooks.get((index, subindex))
        if hook is not None:
            hook(value)
        self._values[(index, subindex)] = value
        self.version += 1


class ProfileStore(ObjectStore):
    """The store of another profile's dictionary (the generic profile's)."""

    def entry(self, index: int, subindex: int) -> Entry:  # type: ignore[override]
        return _lookup(self.dictionary, index, subindex)


def _lookup(dictionary: ObjectDictionary, index: int, subindex: int) -> Entry:
    if index not in dictionary:
        raise SdoAbort(ABORT_NO_OBJECT)
    try:
        return dictionary.entry(index, subindex)
    except KeyError:
        raise SdoAbort(ABORT_NO_SUBINDEX) from None


def check_value(e: Entry, data: bytes) -> Value:
    """Decode ``data`` for entry ``e`` and check its length, range and allowed values."""
    if e.data_type is DataType.VISIBLE_STRING:
        return e.decode(data)
    size = e.size_bytes
    if len(data) > size:
        raise SdoAbort(ABORT_LENGTH_HIGH)
    if len(data) < size:
        raise SdoAbort(ABORT_LENGTH_LOW)
    value = e.decode(data)
    assert not isinstance(value, str)
    if isinstance(value, float) and not math.isfinite(value):
        raise SdoAbort(ABORT_RANGE)
    limits = e.limits()
    if limits is not None and value not in e.also:
        lo, hi = limits
        if value < lo:
            raise SdoAbort(ABORT_RANGE_LOW)
        if value > hi:
            raise SdoAbort(ABORT_RANGE_HIGH)
    if e.allowed is not None and value not in e.allowed:
        raise SdoAbort(ABORT_RANGE)
    return value
