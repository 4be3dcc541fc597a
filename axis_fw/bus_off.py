"""The axis's reaction to its own bus-off (CiA 301 0x1029:01, CiA 402 0x605E).

A controller that is bus-off takes part in no frame: it neither sends nor receives, and the
master's DEMANDs, SYNCs and heartbeats no longer reach the axis. Whatever the axis was doing is
therefore no longer supervised, so bus-off is a latching fault (BUS_OFF, 0x8140): the drive goes
to FAULT, which brakes the arm (0x605E 1, 2; 0 floats it). The EMCY is queued at once; like every
frame of a bus-off node it leaves when the controller has recovered (128 x 11 recessive bits). The
NMT state follows 0x1029:01 (0 PRE-OPERATIONAL if OPERATIONAL, CiA 301's default; 1 no change;
2 STOPPED); leaving OPERATIONAL is a quick stop as always, but the fault comes first.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from axis_fw import reactions
from protocol.dictionary import Ix
from protocol.faults import FaultCode
from protocol.states import NmtState

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware


def on_bus_off(fw: AxisFirmware) -> None:
    """The controller went bus-off: fault (braking), then the NMT state 0x1029:01 says."""
    fw.bus_off = True
    fw.bus_offs += 1
    reactions.fault(fw, FaultCode.BUS_OFF, fw.bus_offs)
    behaviour = int(fw.store.get(Ix.ERROR_BEHAVIOUR, 1))
    if behaviour == 0 and fw.nmt.operational:
        fw.nmt.state = NmtState.PRE_OPERATIONAL
    elif behaviour == 2:
        fw.nmt.state = NmtState.STOPPED


def on_recovered(fw: AxisFirmware) -> None:
    """The controller is error active again: the queued frames (the EMCY first) go out."""
    fw.bus_off = False
