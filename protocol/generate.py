"""Write ``icddr_axis.eds`` and ``generic_axis.eds`` (CiA 306) and ``icddr.dbc`` from
``protocol.dictionary``.

``python -m protocol.generate`` rewrites both files next to this module;
``python -m protocol.generate --check`` exits 1 when a checked-in file differs from what would be
written. The output depends on nothing but the dictionary and ``protocol.faults.FaultCode``: no
clock, no host, so two runs give the same bytes.

The DBC is built as a cantools ``Database`` and written by cantools. It has no database-level
comment, ``DBName`` or ``Baudrate`` attribute: any of those makes cantools create a bus, and
``cantools.tester.Tester`` then demands that bus's name. Without one it works with no extra argument.
"""

from __future__ import annotations

import argparse
import datetime
import re
import sys
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from protocol import dictionary as d
from protocol.dictionary import DICTIONARY, PDOS, Ix, mapped_entries, pdo_length
from protocol.faults import FaultCode
from protocol.od import DataType, Entry, NodeIdPlus, Object, ObjectType

HERE = Path(__file__).resolve().parent
EDS_PATH = HERE / "icddr_axis.eds"
#: The generic profile's EDS (``protocol.dictionary.GENERIC_DICTIONARY``).
GENERIC_EDS_PATH = HERE / "generic_axis.eds"
DBC_PATH = HERE / "icddr.dbc"

#: Release date of each protocol version: the EDS's FileInfo dates (so the file is reproducible).
RELEASES: dict[tuple[int, int], datetime.date] = {(2, 0): datetime.date(2026, 12, 14)}

#: Node ids the DBC spells out (others share node 1's layout); the master's node id.
AXIS_NODES: tuple[int, ...] = (1, 2, 3, 4)
MASTER_NODE: int = 0x7F
MASTER = "MASTER"

#: Short DBC signal name and unit of each PDO-mapped entry. An entry missing here gets the
#: CamelCase of its name and the first ``[unit]`` of its doc.
SIGNAL_NAMES: dict[tuple[int, int], tuple[str, str]] = {
    (Ix.STATUSWORD, 0): ("Statusword", ""),
    (Ix.POSITION, 0): ("Position", "counts"),
    (Ix.SYNC_ECHO, 0): ("SyncCounter", ""),
    (Ix.AXIS_FLAGS, 0): ("AxisFlags", ""),
    (Ix.DEMAND_APPLIED, 0): ("DemandApplied", "counts"),
    (Ix.MODES_DISPLAY, 0): ("ModeDisplay", ""),
    (Ix.ERROR_CODE, 0): ("ErrorCode", ""),
    (Ix.VOLTAGE_DEMAND, 0): ("VoltageDemand", "counts"),
    (Ix.DEMAND_COUNTER, 0): ("DemandCounter", ""),
    (Ix.CONTROLWORD, 0): ("Controlword", ""),
    (Ix.TARGET_POSITION, 0): ("TargetPosition", "counts"),
    (Ix.MOVE_DURATION, 0): ("MoveDuration_ms", "ms"),
    (Ix.MOVE_START, 0): ("MoveStartCounter", ""),
}

#: Value tables (DBC signal choices).
NMT_COMMANDS: dict[int, str] = {
    0x01: "START", 0x02: "STOP", 0x80: "ENTER_PRE_OPERATIONAL", 0x81: "RESET_NODE",
    0x82: "RESET_COMMUNICATION",
}
NMT_STATES: dict[int, str] = {0x00: "BOOT_UP", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE_OPERATIONAL"}
MODES: dict[int, str] = {
    1: "PROFILE_POSITION", 0: "NO_MODE", -1: "CYCLIC_VOLTAGE", -2: "ROT_OFFSET_COMMISSIONING",
}
CONTROLWORD_COMMANDS: dict[int, str] = {
    0x00: "DISABLE_VOLTAGE", 0x02: "QUICK_STOP", 0x06: "SHUTDOWN", 0x07: "SWITCH_ON",
    0x0F: "ENABLE_OPERATION", 0x80: "FAULT_RESET",
}
ENTRY_CHOICES: dict[tuple[int, int], dict[int, str]] = {
    (Ix.MODES_DISPLAY, 0): MODES,
    (Ix.CONTROLWORD, 0): CONTROLWORD_COMMANDS,
}

#: GenMsgCycleTime [ms]: SYNC, the TPDOs and DEMAND follow the SYNC period (0x1006), heartbeats 0x1017.
SYNC_MS: int = int(DICTIONARY.entry(Ix.CYCLE_PERIOD).default_for(0)) // 1000
HEARTBEAT_MS: int = int(DICTIONARY.entry(Ix.PRODUCER_HEARTBEAT).default_for(0))
CYCLIC_PDOS: frozenset[str] = frozenset({"FEEDBACK", "STATUS", "DEMAND"})


def axis_node(n: int) -> str:
    return f"AXIS_{n}"


def release_date() -> datetime.date:
    try:
        return RELEASES[d.PROTOCOL_VERSION]
    except KeyError:
        raise SystemExit(f"error: protocol {d.PROTOCOL_VERSION} has no release date in "
                         "protocol.generate.RELEASES; add one") from None


# ============================================================================ EDS (CiA 306)
def _number(value: float, data_type: DataType) -> str:
    """A number as the EDS writes it: UNSIGNED32 in hex, other integers and integral reals in decimal."""
    if data_type is DataType.REAL32:
        f = float(value)
        # python-canopen parses LowLimit/HighLimit with int(): write integral reals without a point
        return str(int(f)) if f.is_integer() else repr(f)
    if data_type is DataType.UNSIGNED32:
        return f"0x{int(value):08X}"
    return str(int(value))


def _default(entry: Entry) -> str:
    v = entry.default
    if isinstance(v, NodeIdPlus):
        return f"$NODEID+0x{v.offset:X}"
    if entry.data_type is DataType.VISIBLE_STRING:
        s = str(v)
        if ";" in s or "\n" in s or s != s.strip():
            raise ValueError(f"0x{entry.index:04X}:{entry.subindex:02X}: the EDS cannot carry {s!r}")
        return s
    return _number(v, entry.data_type)  # type: ignore[arg-type]


def _variable(entry: Entry) -> list[str]:
    lines = [
        f"ParameterName={entry.name}",
        f"ObjectType=0x{int(ObjectType.VAR):X}",
        f"DataType=0x{int(entry.data_type):04X}",
        f"AccessType={entry.access.value}",
        f"DefaultValue={_default(entry)}",
    ]
    if entry.minimum is not None:
        lines.append(f"LowLimit={_number(entry.minimum, entry.data_type)}")
    if entry.maximum is not None:
        lines.append(f"HighLimit={_number(entry.maximum, entry.data_type)}")
    lines.append(f"PDOMapping={int(entry.pdo_mappable)}")
    return lines


def _object_sections(obj: Object) -> list[tuple[str, list[str]]]:
    if obj.object_type is ObjectType.VAR:
        return [(f"{obj.index:04X}", _variable(obj.entries[0]))]
    head = [f"ParameterName={obj.name}", f"ObjectType=0x{int(obj.object_type):X}",
            f"SubNumber={len(obj.entries)}"]
    return [(f"{obj.index:04X}", head)] + [
        (f"{obj.index:04X}sub{e.subindex:X}", _variable(e)) for e in obj.entries]


def _object_list(indices: Sequence[int]) -> list[str]:
    return [f"SupportedObjects={len(indices)}"] + [
        f"{k}=0x{i:04X}" for k, i in enumerate(indices, start=1)]


def eds_text(profile: str = "icddr") -> str:
    """The EDS of the axis in ``profile`` (``protocol.dictionary.PROFILES``), as text."""
    generic = profile == "generic"
    dictionary = d.GENERIC_DICTIONARY if generic else DICTIONARY
    date = release_date().strftime("%m-%d-%Y")
    major, minor = d.PROTOCOL_VERSION
    revision = int(dictionary.entry(Ix.IDENTITY, 3).default_for(0))
    product = int(dictionary.entry(Ix.IDENTITY, 2).default_for(0))
    name = str(dictionary.entry(Ix.DEVICE_NAME).default)
    mandatory = [o.index for o in dictionary if o.index in (Ix.DEVICE_TYPE, Ix.ERROR_REGISTER, Ix.IDENTITY)]
    manufacturer = [o.index for o in dictionary if 0x2000 <= o.index <= 0x5FFF]
    optional = [o.index for o in dictionary if o.index not in mandatory and o.index not in manufacturer]
    file_name = GENERIC_EDS_PATH.name if generic else EDS_PATH.name
    n_rx, n_tx = ((len(d.GENERIC_RPDOS), len(d.GENERIC_TPDOS)) if generic
                  else (len(d.RPDOS), len(d.TPDOS)))
    mapping_line = ("Line2=Dynamic PDO mapping (CiA 301 procedure, in PRE-OPERATIONAL); node-id "
                    "relative defaults are written $NODEID+offset." if generic else
                    "Line2=Static PDO mapping; node-id relative defaults are written $NODEID+offset.")
    description = (f"{name}, revision {revision >> 16}.{revision & 0xFFFF}" if generic
                   else f"{name}, protocol {major}.{minor}")
    order = (f"ICDDR-AXIS-402-{revision >> 16}.{revision & 0xFFFF}" if generic
             else f"ICDDR-AXIS-{major}.{minor}")
    sections: list[tuple[str, list[str]]] = [
        ("FileInfo", [
            f"FileName={file_name}", f"FileVersion={major}", f"FileRevision={minor}", "EDSVersion=4.0",
            f"Description={description}",
            "CreationTime=12:00PM", f"CreationDate={date}", "CreatedBy=protocol/generate.py",
            "ModificationTime=12:00PM", f"ModificationDate={date}", "ModifiedBy=protocol/generate.py",
        ]),
        ("DeviceInfo", [
            "VendorName=IC DDR HIL", f"VendorNumber=0x{d.VENDOR_ID:08X}", f"ProductName={name}",
            f"ProductNumber=0x{product:08X}", f"RevisionNumber=0x{revision:08X}",
            f"OrderCode={order}",
            *(f"BaudRate_{r}={int(r == 1000)}" for r in (10, 20, 50, 125, 250, 500, 800, 1000)),
            "SimpleBootUpMaster=0", "SimpleBootUpSlave=1", f"Granularity={8 if generic else 0}",
            "DynamicChannelsSupported=0", "GroupMessaging=0",
            f"NrOfRXPDO={n_rx}", f"NrOfTXPDO={n_tx}", "LSS_Supported=0",
        ]),
        ("DummyUsage", [f"Dummy{t:04d}=0" for t in range(1, 8)]),
        ("Comments", ["Lines=2",
                      "Line1=Generated by protocol/generate.py from protocol/dictionary.py: do not edit.",
                      mapping_line]),
        ("MandatoryObjects", _object_list(mandatory)),
    ]
    sections += [s for o in dictionary if o.index in mandatory for s in _object_sections(o)]
    sections.append(("OptionalObjects", _object_list(optional)))
    sections += [s for o in dictionary if o.index in optional for s in _object_sections(o)]
    sections.append(("ManufacturerObjects", _object_list(manufacturer)))
    sections += [s for o in dictionary if o.index in manufacturer for s in _object_sections(o)]
    return "".join(f"[{name}]\n" + "".join(f"{line}\n" for line in body) + "\n" for name, body in sections)


# ============================================================================ DBC
def _camel(name: str) -> str:
    return "".join(w[:1].upper() + w[1:] for w in re.findall(r"[A-Za-z0-9]+", name))


def signal_name_and_unit(entry: Entry) -> tuple[str, str]:
    """The DBC signal name and unit of a PDO-mapped entry."""
    known = SIGNAL_NAMES.get((entry.index, entry.subindex))
    if known is not None:
        return known
    unit = re.search(r"\[([^\]\d][^\]]*)\]", entry.doc)
    return _camel(entry.name), unit.group(1) if unit else ""


def _signal(name: str, start: int, bits: int, receivers: Iterable[str], *, signed: bool = False,
            minimum: float | None = None, maximum: float | None = None, unit: str = "",
            choices: dict[int, str] | None = None, comment: str | None = None,
            is_float: bool = False) -> Signal:
    if minimum is None and not is_float:
        minimum = -(1 << (bits - 1)) if signed else 0
    if maximum is None and not is_float:
        maximum = (1 << (bits - 1)) - 1 if signed else (1 << bits) - 1
    table: Any = OrderedDict(sorted(choices.items())) if choices else None
    conversion = BaseConversion.factory(scale=1, offset=0, choices=table, is_float=is_float)
    return Signal(name, start, bits, byte_order="little_endian", is_signed=signed, conversion=conversion,
                  minimum=minimum, maximum=maximum, unit=unit or None, comment=comment,
                  receivers=list(receivers))


def _pdo_signals(pdo: d.PdoDef, receivers: list[str]) -> list[Signal]:
    out, start = [], 0
    for e in mapped_entries(pdo):
        name, unit = signal_name_and_unit(e)
        lo, hi = e.limits() or (None, None)
        out.append(_signal(
            name, start, e.bits, receivers,
            signed=e.data_type in (DataType.INTEGER8, DataType.INTEGER16, DataType.INTEGER32),
            minimum=lo, maximum=hi, unit=unit, choices=ENTRY_CHOICES.get((e.index, e.subindex)),
            comment=f"0x{e.index:04X}:{e.subindex:02X} {e.name}" + (f": {e.doc}" if e.doc else ""),
            is_float=e.data_type is DataType.REAL32))
        start += e.bits
    return out


def _message(frame_id: int, name: str, length: int, signals: list[Signal], sender: str,
             comment: str, cycle_ms: int | None = None) -> Message:
    return Message(frame_id=frame_id, name=name, length=length, signals=signals, senders=[sender],
                   comment=comment, cycle_time=cycle_ms, strict=True)


def _per_axis_messages(n: int) -> list[Message]:
    axis, master = axis_node(n), [MASTER]
    msgs = []
    for pdo in PDOS:
        sender, receivers = (axis, master) if pdo.tx else (MASTER, [axis])
        kind = "TPDO" if pdo.tx else "RPDO"
        msgs.append(_message(pdo.cob_base + n, f"{pdo.name}_{n}", pdo_length(pdo),
                             _pdo_signals(pdo, receivers), sender,
                             f"{kind}{pdo.number} of node {n}: {pdo.doc}",
                             SYNC_MS if pdo.name in CYCLIC_PDOS else None))
    faults = {int(f): f.name for f in FaultCode}
    msgs.append(_message(0x80 + n, f"EMCY_{n}", 8, [
        _signal("ErrorCode", 0, 16, master, comment="CiA 301 emergency error code"),
        _signal("ErrorRegister", 16, 8, master, comment="0x1001 error register"),
        _signal("FaultCode", 24, 8, master, choices=faults, comment="protocol.faults.FaultCode"),
        _signal("FaultInfo", 32, 32, master, comment="fault-specific word"),
    ], axis, f"EMCY of node {n} (CiA 301 emergency object)"))
    msgs.append(_message(0x700 + n, f"HEARTBEAT_{n}", 1, [
        _signal("NmtState", 0, 8, master, minimum=0, maximum=0x7F, choices=NMT_STATES),
    ], axis, f"heartbeat of node {n} (0x1017); state 0 is the boot-up message", HEARTBEAT_MS))
    for name, base, sender, receivers, what in (
            ("SDO_TX", 0x580, axis, master, "server -> client"),
            ("SDO_RX", 0x600, MASTER, [axis], "client -> server")):
        msgs.append(_message(base + n, f"{name}_{n}", 8, [
            _signal("Command", 0, 8, receivers, comment="SDO command specifier byte"),
            _signal("Index", 8, 16, receivers),
            _signal("Subindex", 24, 8, receivers),
            _signal("Data", 32, 32, receivers),
        ], sender, f"SDO of node {n}, {what} (parsed by protocol.sdo)"))
    return msgs


def build_database() -> Database:
    """The DBC as a cantools database."""
    axes = [axis_node(n) for n in AXIS_NODES]
    messages = [
        _message(0x000, "NMT", 2, [
            _signal("Command", 0, 8, axes, minimum=1, maximum=0x82, choices=NMT_COMMANDS),
            _signal("Node", 8, 8, axes, maximum=0x7F, comment="0 = all nodes"),
        ], MASTER, "NMT node control"),
        _message(0x080, "SYNC", 1, [
            _signal("Counter", 0, 8, axes, minimum=1, maximum=240,
                    comment="1..240 (0x1019); a SYNC without counter has no data bytes"),
        ], MASTER, "SYNC (0x1005, period 0x1006)", SYNC_MS),
        _message(0x700 + MASTER_NODE, "MASTER_HEARTBEAT", 1, [
            _signal("NmtState", 0, 8, axes, minimum=0, maximum=0x7F, choices=NMT_STATES),
        ], MASTER, f"heartbeat of the master (node {MASTER_NODE}), consumed per 0x1016", HEARTBEAT_MS),
    ]
    for n in AXIS_NODES:
        messages += _per_axis_messages(n)
    messages.sort(key=lambda m: m.frame_id)
    nodes = [Node(MASTER, comment=f"master controller, node id {MASTER_NODE}")] + [
        Node(axis_node(n), comment=f"axis controller, node id {n}") for n in AXIS_NODES]
    major, minor = d.PROTOCOL_VERSION
    return Database(messages=messages, nodes=nodes, version=f"ICDDR {major}.{minor}", strict=True)


def dbc_text() -> str:
    return str(build_database().as_dbc_string(sort_signals=None))


# ============================================================================ CLI
def outputs() -> dict[Path, str]:
    return {EDS_PATH: eds_text(), GENERIC_EDS_PATH: eds_text("generic"), DBC_PATH: dbc_text()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m protocol.generate", description=(
        "Write protocol/icddr_axis.eds, protocol/generic_axis.eds and protocol/icddr.dbc from "
        "protocol/dictionary.py."))
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if a checked-in file is not what would be written")
    args = parser.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        current = path.read_bytes() if path.exists() else None
        if current == text.encode("utf-8"):
            continue
        stale.append(path.name)
        if not args.check:
            path.write_bytes(text.encode("utf-8"))
    if args.check and stale:
        sys.stderr.write(f"error: out of date: {', '.join(stale)} (run python -m protocol.generate)\n")
        return 1
    if not args.check:
        sys.stderr.write(f"wrote {', '.join(stale)}\n" if stale else "up to date\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
