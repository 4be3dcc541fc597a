"""Dynamic PDOs of the generic profile (CiA 301, "PDO communication / mapping parameter").

The PDO parameters are objects 0x1400..0x1403, 0x1600..0x1603, 0x1800..0x1803, 0x1A00..0x1A03 of
the store (defaults: ``protocol.dictionary.GENERIC_PDOS``). They are written over SDO in NMT
PRE-OPERATIONAL only (else 0x08000022), by CiA 301's procedure: invalidate the PDO (COB-ID bit 31),
sub-index 0 of the mapping := 0, the entries, sub-index 0 := n, the COB-ID valid again. The write
hooks below refuse what the procedure forbids:

* a COB-ID whose 11-bit id changes while the PDO is valid, or with bit 29 (29-bit id): 0x06090030;
* a mapping written while the PDO is valid, or an entry while sub-index 0 is not 0: 0x06040043;
* an entry that names no object, one not PDO-mappable, of the wrong length, or (RPDO) not writable:
  0x06040041;
* sub-index 0 := n whose entries exceed 64 bits: 0x06040042 (more than 8: 0x06090031, the range).

:func:`channels` reads the parameters into :class:`Channel` s (cached per store version). RPDOs of
transmission type 0..240 are applied at the next SYNC, 254/255 at once; TPDOs of type 1..240 go on
every n-th SYNC, type 0 at a SYNC when their data changed, 254/255 when their data changed (at most
once per inhibit time) and when the event timer runs out.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

from axis_fw.objects import ObjectStore
from protocol.dictionary import (
    COB_EXTENDED,
    COB_INVALID,
    GENERIC_PDOS,
    MAX_MAPPED,
    MAX_PDO_BITS,
    GenericPdo,
)
from protocol.faults import FaultCode
from protocol.od import Entry, Value
from protocol.sdo import (
    ABORT_DEVICE_STATE,
    ABORT_INCOMPATIBLE,
    ABORT_NOT_MAPPABLE,
    ABORT_PDO_LENGTH,
    ABORT_RANGE,
    SdoAbort,
)
from protocol.states import NmtState
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.generic import GenericAxisFirmware

#: Transmission types up to this one are synchronous (CiA 301).
LAST_SYNCHRONOUS: int = 240


@dataclass(frozen=True)
class Channel:
    """One PDO as its parameters stand."""

    pdo: GenericPdo
    cob_id: int  #: 11-bit CAN id
    valid: bool
    transmission_type: int
    entries: tuple[Entry, ...]
    inhibit_ticks: int  #: TPDO: 0x180x:03 [ticks]
    event_ticks: int  #: TPDO: 0x180x:05 [ticks]; 0 = off

    @property
    def length(self) -> int:
        """Data bytes."""
        return sum(e.size_bytes for e in self.entries)

    @property
    def synchronous(self) -> bool:
        return self.transmission_type <= LAST_SYNCHRONOUS


def _entries(store: ObjectStore, pdo: GenericPdo, n: int) -> tuple[Entry, ...]:
    out = []
    for k in range(1, n + 1):
        v = int(store.get(pdo.map_index, k))
        out.append(store.entry(v >> 16, (v >> 8) & 0xFF))
    return tuple(out)


def read_channels(store: ObjectStore) -> tuple[Channel, ...]:
    """Every PDO's parameters as the store holds them."""
    out = []
    for p in GENERIC_PDOS:
        cob = int(store.get(p.comm_index, 1))
        inhibit = event = 0
        if p.tx:
            inhibit = int(store.get(p.comm_index, 3)) * TICK_HZ // 10_000
            event = int(store.get(p.comm_index, 5)) * TICK_HZ // 1000
        out.append(Channel(p, cob & 0x7FF, not cob & COB_INVALID, int(store.get(p.comm_index, 2)),
                           _entries(store, p, int(store.get(p.map_index, 0))), inhibit, event))
    return tuple(out)


def channels(fw: GenericAxisFirmware) -> tuple[Channel, ...]:
    """The PDOs (RPDOs first), read again when the store has changed."""
    st = fw.store
    cache = fw.pdo_cache
    if cache is not None and cache[0] == st.version and cache[1] is st:
        return cache[2]
    chs = read_channels(st)
    rx = {c.cob_id: c for c in chs if not c.pdo.tx and c.valid}
    fw.pdo_cache = (st.version, st, chs, rx)
    return chs


def rpdos_by_id(fw: GenericAxisFirmware) -> dict[int, Channel]:
    """The valid RPDOs by COB-ID."""
    channels(fw)
    assert fw.pdo_cache is not None
    return fw.pdo_cache[3]


def payload(fw: GenericAxisFirmware, ch: Channel) -> bytes:
    st = fw.store
    return b"".join(e.encode(st.get(e.index, e.subindex)) for e in ch.entries)


# ----------------------------------------------------------------------------- RPDOs
def on_rpdo(fw: GenericAxisFirmware, ch: Channel, data: bytes) -> None:
    """An RPDO received in NMT OPERATIONAL: applied now (type 254/255) or at the next SYNC."""
    if len(data) < ch.length:
        fw.rx_error(FaultCode.RX_MALFORMED, ch.cob_id)  # CiA 301: PDO not processed (length)
        return
    if ch.synchronous:
        fw.rpdo_at_sync[ch.pdo.number] = (ch, bytes(data))
    else:
        apply_rpdo(fw, ch, data)


def apply_rpdo(fw: GenericAxisFirmware, ch: Channel, data: bytes) -> None:
    """Write each mapped object (with its checks and write hook); a refused value is counted."""
    off = 0
    for e in ch.entries:
        n = e.size_bytes
        try:
            fw.store.sdo_write(e.index, e.subindex, bytes(data[off:off + n]))
        except SdoAbort:
            fw.rx_error(FaultCode.RX_MALFORMED, ch.cob_id)
        off += n


def apply_sync_rpdos(fw: GenericAxisFirmware) -> None:
    """At a SYNC: the synchronous RPDOs received since the one before."""
    held = fw.rpdo_at_sync
    if not held:
        return
    for number in sorted(held):
        ch, data = held[number]
        apply_rpdo(fw, ch, data)
    held.clear()


# ----------------------------------------------------------------------------- TPDOs
def sync_tpdos(fw: GenericAxisFirmware) -> list[tuple[int, bytes]]:
    """At a SYNC in NMT OPERATIONAL: the synchronous TPDOs due, with the data at the SYNC."""
    out = []
    for ch in channels(fw):
        if not ch.pdo.tx or not ch.valid or not ch.synchronous:
            continue
        n = ch.pdo.number
        data = payload(fw, ch)
        if ch.transmission_type == 0:
            if fw.tpdo_last.get(n) == data:
                continue
        else:
            count = fw.tpdo_syncs.get(n, 0) + 1
            if count < ch.transmission_type:
                fw.tpdo_syncs[n] = count
                continue
            fw.tpdo_syncs[n] = 0
        fw.tpdo_last[n] = data
        out.append((ch.cob_id, data))
    return out


def event_tpdos(fw: GenericAxisFirmware) -> None:
    """Once per cycle in NMT OPERATIONAL: the event-driven TPDOs whose data changed (inhibit time
    permitting) or whose event timer ran out."""
    now = fw.now
    for ch in channels(fw):
        if not ch.pdo.tx or not ch.valid or ch.synchronous:
            continue
        n = ch.pdo.number
        data = payload(fw, ch)
        last = fw.tpdo_sent_at.get(n)
        changed = fw.tpdo_last.get(n) != data
        due = (changed and (last is None or now - last >= ch.inhibit_ticks)
               or ch.event_ticks and last is not None and now - last >= ch.event_ticks)
        if due:
            fw.tpdo_last[n] = data
            fw.tpdo_sent_at[n] = now
            fw._send_raw(ch.cob_id, data)


# ----------------------------------------------------------------------------- SDO write hooks
def _pre_operational(fw: GenericAxisFirmware) -> None:
    if fw.nmt.state is not NmtState.PRE_OPERATIONAL:
        raise SdoAbort(ABORT_DEVICE_STATE)


def _cob_written(fw: GenericAxisFirmware, pdo: GenericPdo, v: Value) -> None:
    _pre_operational(fw)
    new = int(v)
    old = int(fw.store.get(pdo.comm_index, 1))
    if new & COB_EXTENDED:
        raise SdoAbort(ABORT_RANGE)
    if not old & COB_INVALID and not new & COB_INVALID and (new ^ old) & 0x7FF:
        raise SdoAbort(ABORT_RANGE)  # the id of an existing PDO cannot change


def _param_written(fw: GenericAxisFirmware, _v: Value) -> None:
    _pre_operational(fw)


def _check_entry(pdo: GenericPdo, store: ObjectStore, v: int) -> Entry:
    try:
        e = store.entry(v >> 16, (v >> 8) & 0xFF)
    except SdoAbort:
        raise SdoAbort(ABORT_NOT_MAPPABLE) from None
    if (not e.pdo_mappable or e.bits != v & 0xFF
            or (e.access.writable if not pdo.tx else e.access.readable) is False):
        raise SdoAbort(ABORT_NOT_MAPPABLE)
    return e


def _count_written(fw: GenericAxisFirmware, pdo: GenericPdo, v: Value) -> None:
    _pre_operational(fw)
    st = fw.store
    if not int(st.get(pdo.comm_index, 1)) & COB_INVALID:
        raise SdoAbort(ABORT_INCOMPATIBLE)
    bits = 0
    for k in range(1, int(v) + 1):
        bits += _check_entry(pdo, st, int(st.get(pdo.map_index, k))).bits
    if bits > MAX_PDO_BITS:
        raise SdoAbort(ABORT_PDO_LENGTH)


def _mapping_written(fw: GenericAxisFirmware, pdo: GenericPdo, v: Value) -> None:
    _pre_operational(fw)
    st = fw.store
    if not int(st.get(pdo.comm_index, 1)) & COB_INVALID or int(st.get(pdo.map_index, 0)) != 0:
        raise SdoAbort(ABORT_INCOMPATIBLE)
    if int(v) != 0:
        _check_entry(pdo, st, int(v))


def install_hooks(fw: GenericAxisFirmware) -> None:
    """The write hooks of every PDO parameter."""
    hooks = fw.store.write_hooks
    for p in GENERIC_PDOS:
        hooks[(p.comm_index, 1)] = functools.partial(_cob_written, fw, p)
        for k in (2, 3, 5) if p.tx else (2,):
            hooks[(p.comm_index, k)] = functools.partial(_param_written, fw)
        hooks[(p.map_index, 0)] = functools.partial(_count_written, fw, p)
        for k in range(1, MAX_MAPPED + 1):
            hooks[(p.map_index, k)] = functools.partial(_mapping_written, fw, p)
