"""Start-up of one drive as a CANopen master does it (CiA 302 style), in NMT PRE-OPERATIONAL.

1. The identity: 0x1000 must be a CiA 402 device type, and the one the description names; the
   vendor id, product code and revision major of 0x1018 what the description names (where it
   names them).
2. The start-up SDO writes of the description.
3. Every PDO the EDS lists: its communication (0x1400../0x1800.. sub 1 COB-ID, sub 2 transmission
   type) and mapping (0x1600../0x1A00..) parameters, read over SDO.
4. For an IC DDR drive the read-back mappings must equal the DBC's fixed layouts (then the master
   keeps its DBC encoders). For another drive, where the mapping is writable the PDOs the master
   needs are set up by the CiA 301 procedure (COB-ID bit 31 set, sub 0 := 0, the entries, sub 0
   := n, COB-ID valid) and read back again; where it is fixed, it must already hold what the
   master needs. The master then packs and unpacks PDOs from what it read back (:class:`PdoLink`).

Every refusal is one line naming the node and what did not match (:class:`StartupError`), raised
before any drive is enabled.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from master.drives import CIA402_PROFILE, Drive
from master.pdo_map import COB_NOT_VALID, MappedPdo, MappingError, entry_of, mapping_word
from protocol import dictionary
from protocol.errors import ProtocolError

Read = Callable[[int, int], Awaitable[Any]]
Write = Callable[[int, int, Any], Awaitable[None]]

RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00
#: CiA 402 objects the master uses, by index (names for the error lines).
CONTROLWORD, STATUSWORD, MODES, MODES_DISPLAY = 0x6040, 0x6041, 0x6060, 0x6061
POSITION_ACTUAL, TARGET_TORQUE, MAX_TORQUE, TORQUE_ACTUAL = 0x6064, 0x6071, 0x6072, 0x6077
TARGET_POSITION, PROFILE_VELOCITY, PROFILE_ACC, PROFILE_DEC = 0x607A, 0x6081, 0x6083, 0x6084
HOMING_METHOD, HOMING_SPEEDS, HOMING_ACC, HOME_OFFSET = 0x6098, 0x6099, 0x609A, 0x607C
SUPPORTED_MODES = 0x6502
NAMES: dict[int, str] = {
    CONTROLWORD: "controlword", STATUSWORD: "statusword", POSITION_ACTUAL: "position actual value",
    TARGET_TORQUE: "target torque", TARGET_POSITION: "target position",
    TORQUE_ACTUAL: "torque actual value", MODES: "modes of operation"}
#: 0x6502 bit of each CiA 402 mode the master may use (CiA 402: bit 0 pp, 5 hm, 7 csp, 9 cst).
MODE_BITS: dict[int, int] = {1: 0, 6: 5, 8: 7, 10: 9}
#: Manufacturer bits of 0x6502 for the IC DDR modes (protocol/dictionary.py).
ICDDR_MODE_BITS: dict[int, int] = {-1: 16, -2: 17}


class StartupError(ProtocolError):
    """A drive the master refuses at start-up (one line: node and what did not match)."""


def _name(index: int) -> str:
    return f"0x{index:04X} ({NAMES[index]})" if index in NAMES else f"0x{index:04X}"


@dataclass
class PdoLink:
    """The PDOs the master uses with one non-IC DDR drive, as read back from it."""

    node_id: int
    rpdo: MappedPdo  #: the RPDO the master sends: controlword and the targets
    feedback: MappedPdo  #: the synchronous TPDO with the position actual value
    tpdos: dict[int, MappedPdo]  #: every valid TPDO by COB-ID
    #: the values the master sends in :attr:`rpdo`, per mapped object (initially read over SDO)
    values: dict[tuple[int, int], int] = field(default_factory=dict)
    statusword: int = 0  #: last statusword received in a TPDO

    def frame(self) -> tuple[int, bytes]:
        return self.rpdo.cob_id, self.rpdo.pack(self.values)

    def set(self, index: int, value: int) -> bool:
        """Put ``value`` in the RPDO's object ``index`` (subindex 0); False if it is not mapped."""
        key = (index, 0)
        if key not in self.values:
            return False
        self.values[key] = value
        return True


def _type_of(od: Any, index: int, subindex: int) -> tuple[int | None, bool]:
    """(bits, signed) of an object in the drive's EDS; (None, False) if it has none."""
    try:
        obj = od[index]
        var = obj if not hasattr(obj, "subindices") else obj[subindex]
    except KeyError:
        return None, False
    fmt = var.STRUCT_TYPES.get(var.data_type) if hasattr(var, "STRUCT_TYPES") else None
    if fmt is None:
        return None, False
    return 8 * fmt.size, fmt.format[-1].islower()


def _pdo_numbers(od: Any, comm_base: int) -> list[int]:
    return [k + 1 for k in range(512) if comm_base + k in od and comm_base + 0x200 + k in od]


async def check_identity(node: int, drive: Drive, read: Read) -> None:
    """0x1000 and 0x1018 against the description."""
    dtype = int(await read(0x1000, 0))
    if dtype & 0xFFFF != CIA402_PROFILE:
        raise StartupError(f"node {node}: device type 0x{dtype:08X} (0x1000) is not a CiA 402 "
                           "drive (bits 0..15 must be 0x0192)")
    if dtype != drive.device_type:
        raise StartupError(f"node {node}: device type 0x{dtype:08X} (0x1000), the description "
                           f"expects 0x{drive.device_type:08X}")
    for sub, want, what in ((1, drive.vendor_id, "vendor id"), (2, drive.product_code, "product code")):
        if want is None:
            continue
        got = int(await read(0x1018, sub))
        if got != want:
            raise StartupError(f"node {node}: {what} 0x{got:08X} (0x1018:{sub:02X}), the "
                               f"description expects 0x{want:08X}")
    if drive.revision_major is not None:
        rev = int(await read(0x1018, 3))
        if rev >> 16 != drive.revision_major:
            raise StartupError(f"node {node}: revision 0x{rev:08X} (0x1018:03) has major "
                               f"{rev >> 16}, the description expects {drive.revision_major}")


async def read_pdo(od: Any, number: int, tx: bool, read: Read) -> MappedPdo:
    """One PDO's communication and mapping parameters, over SDO."""
    comm = (TPDO_COMM if tx else RPDO_COMM) + number - 1
    mapi = comm + 0x200
    cob = int(await read(comm, 1))
    trans = int(await read(comm, 2))
    n = int(await read(mapi, 0))
    entries = []
    for sub in range(1, n + 1):
        raw = int(await read(mapi, sub))
        bits, signed = _type_of(od, raw >> 16, (raw >> 8) & 0xFF)
        try:
            entries.append(entry_of(raw, bits, signed))
        except MappingError as exc:
            kind = "TPDO" if tx else "RPDO"
            raise MappingError(f"{kind}{number} {exc}") from None
    writable = bool(od[mapi][0].writable and od[comm][1].writable)
    return MappedPdo(number, tx, cob, trans, tuple(entries), writable)


async def read_all_pdos(node: int, od: Any, read: Read) -> list[MappedPdo]:
    """Every PDO the EDS lists, read back from the drive."""
    out = []
    for tx, base in ((False, RPDO_COMM), (True, TPDO_COMM)):
        for number in _pdo_numbers(od, base):
            try:
                out.append(await read_pdo(od, number, tx, read))
            except MappingError as exc:
                raise StartupError(f"node {node}: {exc}") from None
    return out


def check_icddr(node: int, pdos: list[MappedPdo]) -> None:
    """The read-back mappings equal the DBC's fixed layouts (``protocol.dictionary.PDOS``)."""
    by = {(p.tx, p.number): p for p in pdos}
    for d in dictionary.PDOS:
        p = by.get((d.tx, d.number))
        kind = "TPDO" if d.tx else "RPDO"
        want = tuple((i, s, dictionary.DICTIONARY.entry(i, s).bits) for i, s in d.mapping)
        got = tuple((e.index, e.subindex, e.bits) for e in p.entries) if p else None
        if p is None or not p.valid or p.cob_id != d.cob_base + node or got != want:
            shown = p.describe() if p else f"{kind}{d.number} is missing"
            raise StartupError(f"node {node}: {shown}, not the IC DDR {d.name} layout the "
                               "description (extensions) promises")
        if p.transmission != d.transmission_type:
            raise StartupError(f"node {node}: {kind}{d.number} transmission type "
                               f"{p.transmission}, the IC DDR {d.name} has {d.transmission_type}")


def needs(drive: Drive) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(RPDO objects, TPDO objects) the master needs of a non-IC DDR drive."""
    rx = [CONTROLWORD]
    if drive.fdc_mode == 10:
        rx.append(TARGET_TORQUE)
    rx.append(TARGET_POSITION)  # csp and profile position
    return tuple(rx), (STATUSWORD, POSITION_ACTUAL)


def _default_plan(drive: Drive, od: Any) -> list[tuple[bool, int, tuple[tuple[int, int], ...], int]]:
    """(tx, number, mapping, transmission) the master sets up where the mapping is writable."""
    rx, tx = needs(drive)
    tmap = [(i, 0) for i in tx]
    if _type_of(od, TORQUE_ACTUAL, 0)[0] is not None:
        tmap.append((TORQUE_ACTUAL, 0))
    return [(False, 1, tuple((i, 0) for i in rx), 255), (True, 1, tuple(tmap), 1)]


async def set_up_pdo(od: Any, pdo: MappedPdo, mapping: tuple[tuple[int, int], ...],
                     transmission: int, read: Read, write: Write) -> MappedPdo:
    """CiA 301's procedure: invalidate, sub 0 := 0, entries, sub 0 := n, transmission type,
    re-validate; then the PDO as read back."""
    comm = (TPDO_COMM if pdo.tx else RPDO_COMM) + pdo.number - 1
    mapi = comm + 0x200
    cob = pdo.cob_raw & ~COB_NOT_VALID
    await write(comm, 1, cob | COB_NOT_VALID)
    await write(comm, 2, transmission)
    await write(mapi, 0, 0)
    for sub, (index, si) in enumerate(mapping, start=1):
        bits, _ = _type_of(od, index, si)
        if bits is None:
            raise MappingError(f"0x{index:04X}:{si:02X} is not in the drive's EDS")
        await write(mapi, sub, mapping_word(index, si, bits))
    await write(mapi, 0, len(mapping))
    await write(comm, 1, cob)
    return await read_pdo(od, pdo.number, pdo.tx, read)


async def invalidate(pdo: MappedPdo, write: Write) -> None:
    comm = (TPDO_COMM if pdo.tx else RPDO_COMM) + pdo.number - 1
    await write(comm, 1, pdo.cob_raw | COB_NOT_VALID)


async def set_up(node: int, drive: Drive, od: Any, pdos: list[MappedPdo], read: Read,
                 write: Write) -> PdoLink:
    """Set up (where writable) and check the PDOs of a non-IC DDR drive; the link to use."""
    by = {(p.tx, p.number): p for p in pdos}
    plan = ([(s.tx, s.number, s.mapping, s.transmission) for s in drive.pdos] if drive.pdos
            else _default_plan(drive, od))
    planned = {(tx, n) for tx, n, _, _ in plan}
    final = dict(by)
    try:
        for tx, number, mapping, trans in plan:
            p = by.get((tx, number))
            kind = "TPDO" if tx else "RPDO"
            if p is None:
                raise StartupError(f"node {node}: {kind}{number} is not in the drive's EDS")
            if not p.writable:
                continue  # fixed: checked below like any other
            final[(tx, number)] = await set_up_pdo(od, p, mapping, trans, read, write)
            got = final[(tx, number)]
            if got.objects != mapping or not got.valid or got.transmission != trans:
                raise StartupError(f"node {node}: {kind}{number} read back as {got.describe()}, "
                                   "not the mapping written")
        for key, p in by.items():  # TPDOs the master does not use: off where it can
            if p.tx and key not in planned and p.valid and p.writable:
                await invalidate(p, write)
                final[key] = await read_pdo(od, p.number, True, read)
    except MappingError as exc:
        raise StartupError(f"node {node}: {exc}") from None
    return _link(node, drive, list(final.values()))


def _link(node: int, drive: Drive, pdos: list[MappedPdo]) -> PdoLink:
    rx_need, tx_need = needs(drive)
    rpdos = [p for p in pdos if not p.tx and p.valid]
    tpdos = [p for p in pdos if p.tx and p.valid]
    rpdo = next((p for p in rpdos if all((i, 0) in p.objects for i in rx_need)), None)
    if rpdo is None:
        fixed = "" if any(p.writable for p in pdos if not p.tx) else " (the mapping is fixed)"
        missing = next((i for i in rx_need if not any((i, 0) in p.objects for p in rpdos)), None)
        what = (_name(missing) if missing is not None
                else ", ".join(_name(i) for i in rx_need) + " together")
        raise StartupError(f"node {node}: no valid RPDO maps {what}{fixed}")
    for i in tx_need:
        if not any((i, 0) in p.objects and p.transmission <= 240 for p in tpdos):
            fixed = "" if any(p.writable for p in pdos if p.tx) else " (the mapping is fixed)"
            raise StartupError(f"node {node}: no valid synchronous TPDO maps {_name(i)}{fixed}")
    fb = next(p for p in tpdos if (POSITION_ACTUAL, 0) in p.objects and p.transmission <= 240)
    return PdoLink(node, rpdo, fb, {p.cob_id: p for p in tpdos})


async def check_modes(node: int, drive: Drive, read: Read) -> None:
    """0x6502 offers the modes the description asks for."""
    modes = int(await read(SUPPORTED_MODES, 0))
    wanted = [drive.fdc_mode, drive.ij_mode] + ([6] if drive.reference == "homing" else [])
    bits = {**MODE_BITS, **ICDDR_MODE_BITS}
    for mode in wanted:
        if not modes >> bits[mode] & 1:
            raise StartupError(f"node {node}: supported drive modes 0x{modes:08X} (0x6502) lack "
                               f"mode {mode}, which the description asks for")
