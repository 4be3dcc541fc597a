"""python-canopen, the independent reference client, commissions the emulated axes through hil.serve.

No project code on the client side: the EDS, python-canopen's Network, SDO client, PDO reader, EMCY
consumer and BaseNode402 state machine. The rig runs on the wall clock in its own thread, so waits
are generous and only outcomes are asserted, never durations.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from pathlib import Path

import canopen
import pytest
from canopen.objectdictionary import ODArray, ODRecord, ODVariable

import hil
from hil.buses import fresh_virtual_channel
from protocol.dictionary import DEVICE_NAME

EDS = str(Path(__file__).resolve().parents[1] / "protocol" / "icddr_axis.eds")
TIMEOUT_S = 5.0


@pytest.fixture
def network_and_rig() -> Iterator[tuple[canopen.Network, hil.Served, str]]:
    channel = fresh_virtual_channel()
    with hil.serve("virtual", channel, seed=0) as served:
        network = canopen.Network()
        network.connect(interface="virtual", channel=channel)
        # the test is the master: its heartbeat keeps the axes' consumers (0x1016) fed
        hb = network.send_periodic(0x77F, b"\x05", 0.1)
        try:
            yield network, served, channel
        finally:
            network.sync.stop()
            hb.stop()
            network.disconnect()


def variables(od: canopen.ObjectDictionary) -> Iterator[ODVariable]:
    for obj in od.values():
        if isinstance(obj, (ODRecord, ODArray)):
            yield from obj.values()
        else:
            yield obj


def test_nmt_heartbeat_and_sdo(network_and_rig: tuple[canopen.Network, hil.Served, str]) -> None:
    """NMT both ways with heartbeats; every object uploads; every writable one downloads and reads
    back; refusals carry the CiA 301 abort codes; 0x1008 comes segmented."""
    network, _, _ = network_and_rig
    node = network.add_node(1, EDS)
    node.nmt.state = "OPERATIONAL"
    node.nmt.wait_for_heartbeat(TIMEOUT_S)
    assert node.nmt.wait_for_heartbeat(TIMEOUT_S) == "OPERATIONAL"
    node.nmt.state = "PRE-OPERATIONAL"
    node.nmt.wait_for_heartbeat(TIMEOUT_S)
    assert node.nmt.wait_for_heartbeat(TIMEOUT_S) == "PRE-OPERATIONAL"

    uploaded = 0
    for var in variables(node.object_dictionary):
        if not var.readable:
            continue
        data = node.sdo.upload(var.index, var.subindex)
        if var.data_type != canopen.objectdictionary.VISIBLE_STRING:
            assert len(data) == len(var.encode_raw(0)), f"0x{var.index:04X}:{var.subindex}"
        uploaded += 1
    assert uploaded >= 80

    written = 0
    for var in variables(node.object_dictionary):
        if not var.writable:
            continue
        sdo_var = node.sdo[var.index] if isinstance(var.parent, canopen.ObjectDictionary) \
            else node.sdo[var.index][var.subindex]
        value = var.default
        sdo_var.raw = value
        if var.readable:
            back = sdo_var.raw
            if isinstance(value, float):
                assert back == pytest.approx(value, rel=1e-6)
            else:
                assert back == value, f"0x{var.index:04X}:{var.subindex}"
        written += 1
    assert written >= 20

    with pytest.raises(canopen.SdoAbortedError) as exc:
        node.sdo.download(0x1000, 0, struct.pack("<I", 5))
    assert exc.value.code == 0x06010002  # read only
    with pytest.raises(canopen.SdoAbortedError) as exc:
        node.sdo.download(0x6060, 0, struct.pack("<b", 5))
    assert exc.value.code == 0x06090030  # not a mode
    with pytest.raises(canopen.SdoAbortedError) as exc:
        node.sdo.upload(0x1234, 0)
    assert exc.value.code == 0x06020000
    with pytest.raises(canopen.SdoAbortedError) as exc:
        node.sdo.upload(0x1018, 9)
    assert exc.value.code == 0x06090011
    name = node.sdo[0x1008].raw
    assert name == node.object_dictionary[0x1008].default
    assert len(name) > 4  # so the upload was segmented


def test_pdos_with_sync(network_and_rig: tuple[canopen.Network, hil.Served, str]) -> None:
    """The TPDO mapping read from the node itself, then TPDOs received for SYNCs."""
    network, _, _ = network_and_rig
    node = network.add_node(2, EDS)
    node.tpdo.read()
    node.rpdo.read()
    assert node.tpdo[1].enabled and node.tpdo[1].cob_id == 0x182
    assert [v.index for v in node.tpdo[1]] == [0x6041, 0x6064, 0x2010, 0x2011]
    assert node.rpdo[1].cob_id == 0x202
    node.nmt.state = "OPERATIONAL"
    node.nmt.wait_for_heartbeat(TIMEOUT_S)
    received = 0
    for _ in range(5):
        network.sync.transmit()
        if node.tpdo[1].wait_for_reception(TIMEOUT_S) is not None:
            received += 1
    assert received == 5
    assert node.tpdo[1]["Statusword"].raw & 0x4F == 0x40  # switch on disabled


def test_emcy_for_a_provoked_fault(network_and_rig: tuple[canopen.Network, hil.Served, str]) -> None:
    """Asserting the external shutdown input of axis 1 gives EMCY 0x9000."""
    network, served, _ = network_and_rig
    node = network.add_node(1, EDS)

    def shutdown(rig: hil.serve.Rig) -> None:  # type: ignore[name-defined]
        rig.firmwares[0].board.external_shutdown = True

    served.call(shutdown)
    deadline = time.monotonic() + TIMEOUT_S
    while not any(e.code == 0x9000 for e in node.emcy.log) and time.monotonic() < deadline:
        node.emcy.wait(0x9000, 0.1)
    codes = [e.code for e in node.emcy.log]
    assert 0x9000 in codes
    assert node.emcy.active and node.emcy.active[-1].code == 0x9000


def test_base_node_402(network_and_rig: tuple[canopen.Network, hil.Served, str]) -> None:
    """BaseNode402 to OPERATION ENABLED and back to SWITCH ON DISABLED; then a fault and its reset."""
    network, served, _ = network_and_rig
    node = canopen.BaseNode402(1, EDS)
    network.add_node(node)
    node.nmt.state = "PRE-OPERATIONAL"
    node.setup_402_state_machine()
    node.nmt.state = "OPERATIONAL"
    network.sync.start(0.01)
    node.tpdo[1].wait_for_reception(TIMEOUT_S)
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    node.state = "SWITCH ON DISABLED"
    assert node.state == "SWITCH ON DISABLED"

    def set_input(value: bool):  # type: ignore[no-untyped-def]
        def fn(rig):  # type: ignore[no-untyped-def]
            rig.firmwares[0].board.external_shutdown = value
        return fn

    served.call(set_input(True))
    for _ in range(50):
        node.check_statusword()
        if node.state == "FAULT":
            break
    assert node.state == "FAULT"
    served.call(set_input(False))
    node.state = "SWITCH ON DISABLED"  # CiA 402 T15: fault reset (controlword bit 7)
    assert node.state == "SWITCH ON DISABLED"


def test_block_transfer_against_the_served_node(
        network_and_rig: tuple[canopen.Network, hil.Served, str]) -> None:
    """python-canopen's block upload of 0x1008 and block download + upload of 1 KiB into 0x2040,
    against the whole firmware served on the wall clock (its mailboxes, its paced segments)."""
    network, served, _ = network_and_rig
    node = network.add_node(1, EDS)
    node.sdo.RESPONSE_TIMEOUT = TIMEOUT_S
    with node.sdo.open(0x1008, 0, "rb", block_transfer=True) as fp:
        assert fp.read() == DEVICE_NAME.encode("ascii")
    value = bytes((k * 7 + 3) % 26 + 0x61 for k in range(1024))
    with node.sdo.open(0x2040, 0, "wb", size=len(value), block_transfer=True) as fp:
        fp.write(value)
    with node.sdo.open(0x2040, 0, "rb", block_transfer=True) as fp:
        assert fp.read() == value
    assert node.sdo.upload(0x2040, 0) == value  # segmented agrees
    stats = served.call(lambda rig: rig.firmwares[0].sdo.stats)
    assert stats.block_downloads == 1 and stats.block_uploads >= 1
