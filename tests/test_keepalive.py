"""A lost SDO frame never faults another axis (issue 16): under 5 % frame loss, seed 1234 of
scenario 02 loses the write of 0x6060 = -1 to axis 2 while axis 1 is already in mode -1; the
master's keep-alive (master/keepalive.py) keeps SYNC and DEMAND flowing while it waits, so the
run completes (on the master without it, axis 1 trips DEMAND_TIMEOUT: issue 16)."""

from __future__ import annotations

import dataclasses

from hil import scenario


def test_lost_mode_write_costs_a_retry_not_a_fault() -> None:
    """Seed 1234: completes with every expectation of the scenario holding, no DEMAND_TIMEOUT."""
    sc = dataclasses.replace(scenario.load(scenario.library_dir() / "02-frame-loss-5pct.toml"),
                             seed=1234)
    fig, failed = scenario.evaluate(sc)
    assert fig["completes"] and not failed, (fig["abort"], failed)
    assert "DEMAND_TIMEOUT" not in fig["axis_faults"]
