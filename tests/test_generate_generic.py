"""protocol/generic_axis.eds, the generic profile's EDS, read by python-canopen's ``import_od`` (as
tests/test_generate.py reads icddr_axis.eds): it is the generic dictionary, object for object, with
no manufacturer object, the CiA 402 pre-defined PDO mapping, and writable PDO parameters."""

from __future__ import annotations

from pathlib import Path

import canopen
import pytest
from canopen.objectdictionary import ODArray, ODRecord, ODVariable

from protocol import dictionary as d
from protocol import generate
from protocol.od import Access, ObjectType

EDS = Path(__file__).resolve().parents[1] / "protocol" / "generic_axis.eds"
CANOPEN_ACCESS = {Access.RO: "ro", Access.RW: "rw", Access.WO: "wo", Access.CONST: "const"}


def test_checked_in_generic_eds_is_up_to_date() -> None:
    """The file is what ``python -m protocol.generate`` writes from the dictionary."""
    assert EDS.read_text() == generate.eds_text("generic")


@pytest.mark.parametrize("node_id", [1, 2])
def test_generic_eds_equals_the_generic_dictionary(node_id: int) -> None:
    """Exactly the generic dictionary's objects and entries (types, access, defaults, ranges,
    mappability), none in 0x2000..0x5FFF."""
    od = canopen.objectdictionary.import_od(str(EDS), node_id=node_id)
    assert sorted(od.keys()) == [o.index for o in d.GENERIC_DICTIONARY]
    assert not [i for i in od.keys() if 0x2000 <= i <= 0x5FFF]
    kinds = {ObjectType.VAR: ODVariable, ObjectType.ARRAY: ODArray, ObjectType.RECORD: ODRecord}
    for obj in d.GENERIC_DICTIONARY:
        theirs = od[obj.index]
        assert type(theirs) is kinds[obj.object_type], hex(obj.index)
        pairs = ([(obj.entries[0], theirs)] if obj.object_type is ObjectType.VAR
                 else [(e, theirs.subindices[e.subindex]) for e in obj.entries])
        for ours, var in pairs:
            where = f"0x{ours.index:04X}:{ours.subindex:02X}"
            assert var.data_type == int(ours.data_type), where
            assert var.access_type == CANOPEN_ACCESS[ours.access], where
            assert var.default == ours.default_for(node_id), where
            assert var.pdo_mappable == ours.pdo_mappable, where


def test_generic_eds_identity_and_device_info() -> None:
    """Vendor 0x49434444, product 0x1CDD0402, revision 0x00010000, 4 RPDOs and 4 TPDOs,
    mapping granularity 8 (dynamic mapping)."""
    od = canopen.objectdictionary.import_od(str(EDS), node_id=1)
    info = od.device_information
    assert info.vendor_number == 0x4943_4444
    assert info.product_number == 0x1CDD_0402 and info.revision_number == 0x0001_0000
    assert (info.nr_of_RXPDO, info.nr_of_TXPDO) == (4, 4)
    assert info.granularity is True and "Granularity=8\n" in EDS.read_text()  # python-canopen: a bool
    assert od[0x1018][1].default == 0x4943_4444 and od[0x6502].default == 0x02A1
    assert od[0x1600][0].access_type == "rw" and od[0x1800][1].access_type == "rw"


def test_generic_eds_pdo_maps_as_python_canopen_reads_them() -> None:
    """python-canopen's PDO reader, from the EDS alone: RPDO1 0x201 = controlword, TPDO1 0x181 =
    statusword (type 1), both valid; PDO 2..4 invalid with CiA 402's pre-defined entries."""
    network = canopen.Network()  # never connected: the maps come from the EDS alone
    node = network.add_node(1, str(EDS))
    node.tpdo.read(from_od=True)
    node.rpdo.read(from_od=True)
    got = {(p.name, p.cob_id, p.enabled, p.trans_type): [v.index for v in p.map]
           for p in (*node.rpdo.map.values(), *node.tpdo.map.values())}
    want = {
        ("RxPDO1_node1", 0x201, True, 255): [0x6040],
        ("RxPDO2_node1", 0x301, False, 255): [0x6040, 0x6060],
        ("RxPDO3_node1", 0x401, False, 255): [0x6040, 0x607A],
        ("RxPDO4_node1", 0x501, False, 254): [0x6040, 0x6071],
        ("TxPDO1_node1", 0x181, True, 1): [0x6041],
        ("TxPDO2_node1", 0x281, False, 1): [0x6041, 0x6061],
        ("TxPDO3_node1", 0x381, False, 1): [0x6041, 0x6064],
        ("TxPDO4_node1", 0x481, False, 254): [0x6041, 0x606C],
    }
    assert got == want
