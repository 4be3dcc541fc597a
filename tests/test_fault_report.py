"""An axis in FAULT whose EMCY was lost on the bus is reported as such, not as "fault 0"."""

from __future__ import annotations

from hil import scenario
from protocol.errors import AxisFaultError
from protocol.faults import FaultCode


def test_fault_with_and_without_its_emcy() -> None:
    assert "fault 7" in str(AxisFaultError(1, int(FaultCode.DEMAND_TIMEOUT)))
    assert "code not known" in str(AxisFaultError(2, None))


def test_a_lost_emcy_is_not_reported_as_no_fault() -> None:
    """Axis 1's DEMANDs (0x201) and its EMCYs (0x081) are lost from 0.3 s of FDC movement I: it
    faults (DEMAND_TIMEOUT) and its EMCY is among the frames lost: reported as a fault whose code
    is not known, never as "fault 0"."""
    sc = scenario.parse({
        "name": "lost-emcy", "run": {"job": "fdc", "movement": "I", "after_s": 0.1},
        "fault": [{"kind": "drop", "nodes": ["master"], "ids": [0x201], "from_s": 0.3},
                  {"kind": "drop", "nodes": [1], "ids": [0x081], "from_s": 0.3}]})
    fig = scenario.run(sc)
    assert fig["completes"] is False and fig["axis_faults"] == ""  # no fault EMCY on the bus
    assert "axis 1: in FAULT, code not known" in fig["abort"]
