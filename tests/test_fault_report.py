"""An axis in FAULT whose EMCY was lost on the bus is reported as such, not as "fault 0"."""

from __future__ import annotations

import dataclasses

from hil import scenario
from protocol.errors import AxisFaultError
from protocol.faults import FaultCode


def test_fault_with_and_without_its_emcy() -> None:
    assert "fault 7" in str(AxisFaultError(1, int(FaultCode.DEMAND_TIMEOUT)))
    assert "code not known" in str(AxisFaultError(2, None))


def test_a_lost_emcy_is_not_reported_as_no_fault() -> None:
    """Seed 15 of the 5 % loss scenario: axis 1 faults and its EMCY is among the frames lost."""
    sc = dataclasses.replace(scenario.load("hil/scenarios/02-frame-loss-5pct.toml"), seed=15)
    fig = scenario.run(sc)
    assert fig["completes"] is False and fig["axis_faults"] == ""  # no fault EMCY on the bus
    assert "axis 1: in FAULT, code not known" in fig["abort"]
