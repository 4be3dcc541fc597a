"""Bus-off as a fault (issue 16): the embedded bus hands a bus-off node nothing, and the axis
reacts to its own bus-off: fault BUS_OFF (latched, the drive brakes), EMCY 0x8140 once the
controller has recovered, NMT PRE-OPERATIONAL (0x1029:01 = 0)."""

from __future__ import annotations

import struct

import can

from hil.embedded_bus import EmbeddedBus
from hil.physical import RigParams
from hil.rig import Rig
from protocol.faults import FaultCode
from protocol.states import NmtState

READ_STATUSWORD = bytes([0x40, 0x41, 0x60, 0, 0, 0, 0, 0])


def _run(bus_off: bool) -> tuple[Rig, list[can.Message]]:
    log: list[can.Message] = []
    bus = EmbeddedBus(log=log.append)
    try:
        rig = Rig(bus.axis_buses(), RigParams(), bus_model=bus)
        bus.master_bus.send(can.Message(arbitration_id=0x000, data=b"\x01\x00",
                                        is_extended_id=False))  # NMT START
        rig.run_for(0.05)
        assert rig.firmwares[1].nmt.state is NmtState.OPERATIONAL
        log.clear()
        if bus_off:  # the model's clock to the rig's first (it keeps the time of its last event)
            bus.model.run_until(bus.model.timebase.tick_to_bits_floor(rig.now))
            bus.model.force_bus_off(2)
        bus.master_bus.send(can.Message(arbitration_id=0x602, data=READ_STATUSWORD,
                                        is_extended_id=False))
        rig.run_for(0.05)
        return rig, log
    finally:
        bus.shutdown()


def test_bus_off_node_receives_nothing_and_faults() -> None:
    """Control run: axis 2 answers an SDO read (0x582). Bus-off run: the same request never
    reaches it (no 0x582), it latches BUS_OFF (0x2006 = 11, drive FAULT: braking) and NMT
    PRE-OPERATIONAL, and its EMCY (0x8140, fault 11) reaches the bus after it recovered; axis 1
    is untouched."""
    rig, log = _run(bus_off=False)
    assert any(m.arbitration_id == 0x582 for m in log)
    assert rig.firmwares[1].fault is FaultCode.NONE
    rig, log = _run(bus_off=True)
    fw1, fw2 = rig.firmwares
    assert not any(m.arbitration_id == 0x582 for m in log)
    assert fw2.fault is FaultCode.BUS_OFF and not fw2.bus_off
    assert fw2.nmt.state is NmtState.PRE_OPERATIONAL
    emcy = [m for m in log if m.arbitration_id == 0x82]
    assert emcy and struct.unpack_from("<HBB", bytes(emcy[0].data)) == (0x8140, 0x11, 11)
    assert fw1.fault is FaultCode.NONE
