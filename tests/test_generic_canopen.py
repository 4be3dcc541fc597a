"""python-canopen, the independent client, against the generic profile (``hil.serve(...,
profile="generic")``): its own EDS, PDO read-back and remapping with ``Map.save()``, BaseNode402's
state machine and modes, all on the wall clock. Waits are generous and only outcomes are asserted.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import canopen
import pytest

import hil
from hil.buses import fresh_virtual_channel

EDS = str(Path(__file__).resolve().parents[1] / "protocol" / "generic_axis.eds")
TIMEOUT_S = 10.0
#: the first enable finds the commutation offset (about 5 s of protocol time): BaseNode402 waits
ENABLE_TIMEOUT_S = 120.0


@pytest.fixture
def network() -> Iterator[canopen.Network]:
    channel = fresh_virtual_channel()
    with hil.serve("virtual", channel, seed=0, profile="generic"):
        net = canopen.Network()
        net.connect(interface="virtual", channel=channel)
        hb = net.send_periodic(0x77F, b"\x05", 0.1)  # the master's heartbeat (0x1016)
        try:
            yield net
        finally:
            net.sync.stop()
            hb.stop()
            net.disconnect()


def _wait(cond, timeout_s: float = TIMEOUT_S) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return False


def test_remap_with_map_save_then_cst_with_basenode402(network: canopen.Network) -> None:
    """Boot-up heard; the EDS's default mapping is what ``tpdo.read()``/``rpdo.read()`` find;
    ``save()`` remaps TPDO1 to statusword + position and RPDO1 to controlword + target torque,
    which read back; a non-mappable object is refused (0x06040041); BaseNode402 enables in cst
    (the first enable finds the commutation offset) and a target torque moves the axis."""
    node = canopen.BaseNode402(1, EDS)
    network.add_node(node)
    assert node.nmt.wait_for_heartbeat(TIMEOUT_S) == "PRE-OPERATIONAL"
    assert node.sdo[0x1018][1].raw == 0x4943_4444
    node.tpdo.read()
    node.rpdo.read()
    assert [v.index for v in node.tpdo[1].map] == [0x6041] and node.tpdo[1].enabled
    assert [v.index for v in node.rpdo[1].map] == [0x6040] and node.rpdo[1].enabled
    assert [v.index for v in node.tpdo[3].map] == [0x6041, 0x6064] and not node.tpdo[3].enabled

    with pytest.raises(canopen.SdoAbortedError) as refused:
        node.tpdo[2].clear()
        node.tpdo[2].add_variable(0x6065)  # following error window: not PDO-mappable
        node.tpdo[2].save()
    assert refused.value.code == 0x0604_0041

    node.tpdo[1].clear()
    node.tpdo[1].add_variable(0x6041)
    node.tpdo[1].add_variable(0x6064)
    node.tpdo[1].trans_type = 1
    node.tpdo[1].enabled = True
    node.tpdo[1].save()
    node.rpdo[1].clear()
    node.rpdo[1].add_variable(0x6040)
    node.rpdo[1].add_variable(0x6071)
    node.rpdo[1].trans_type = 255
    node.rpdo[1].enabled = True
    node.rpdo[1].save()
    fresh = canopen.BaseNode402(1, EDS)  # a second reader: what the node holds now
    network.add_node(fresh)
    fresh.tpdo.read()
    fresh.rpdo.read()
    assert [v.index for v in fresh.tpdo[1].map] == [0x6041, 0x6064]
    assert [v.index for v in fresh.rpdo[1].map] == [0x6040, 0x6071]
    network.add_node(node)

    network.sync.start(0.01)
    node.TIMEOUT_SWITCH_STATE_FINAL = ENABLE_TIMEOUT_S
    node.TIMEOUT_SWITCH_STATE_SINGLE = ENABLE_TIMEOUT_S
    node.TIMEOUT_SWITCH_OP_MODE = TIMEOUT_S
    node.TIMEOUT_CHECK_TPDO = TIMEOUT_S
    node.setup_402_state_machine()
    node.nmt.state = "OPERATIONAL"
    node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
    assert node.sdo[0x6061].raw == 10
    node.rpdo[1]["Target torque"].raw = 0
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    start = node.tpdo[1]["Position actual value"].raw
    node.rpdo[1]["Target torque"].raw = 120
    node.rpdo[1]["Controlword"].raw = 0x0F
    node.rpdo[1].transmit()
    assert _wait(lambda: node.tpdo[1]["Position actual value"].raw - start > 300)
    assert node.sdo[0x6077].raw == 120
    node.rpdo[1]["Target torque"].raw = 0
    node.rpdo[1].transmit()
    node.state = "SWITCH ON DISABLED"
    assert node.state == "SWITCH ON DISABLED"
