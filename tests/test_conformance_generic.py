"""``hil conformance --profile generic``: the suite picks its checks from generic_axis.eds, runs
them against the emulated generic drive, and says, for each one it skips, which object the EDS
lacks. The icddr profile's run is tests/test_conformance.py's (unchanged)."""

from __future__ import annotations

import pytest

from hil.cli import main
from hil.conformance import Report, run_embedded

#: A subset across the suite's families (the full run takes about two minutes of virtual time).
ONLY = ["identity.*", "nmt.start.*", "sdo.abort.*", "cia402.T4*", "cia402.T11*", "cia402.refuse.*",
        "cia402.mode_display", "cia402.statusword.*", "timing.*", "commissioning.*", "fault.emcy",
        "rpdo.fresh_demand_applied"]


@pytest.fixture(scope="module")
def report() -> Report:
    return run_embedded(only=ONLY, profile="generic")


def test_generic_passes_what_its_eds_offers(report: Report) -> None:
    """Every check that applies passes; the CiA 301/402 ones run (identity with the EDS's revision,
    the SDO aborts, the transitions through RPDO1 with the drive's own commutation search, the
    mode display with cst); those needing icddr objects are skipped naming them."""
    assert report.passed, [(c.name, c.measured, c.detail) for c in report.failed]
    by = report.by_name()
    ran = {"identity.protocol_major", "nmt.start.operational", "sdo.abort.device_state",
           "cia402.T4.enable_operation", "cia402.T11.quick_stop", "cia402.refuse.enable_in_preop",
           "cia402.mode_display", "cia402.statusword.masks", "fault.emcy"}
    for name in ran:
        assert not by[name].skipped, name
    assert by["cia402.mode_display"].measured == "1, 6, 0"
    assert by["nmt.start.operational"].limit == "heartbeat 0x05, TPDOs 1"
    for name, lacks in (("timing.counter_echo", "0x2010"), ("commissioning.completes", "0x2000"),
                        ("rpdo.fresh_demand_applied", "0x2020"),
                        ("cia402.statusword.calibrated", "0x2000")):
        c = by[name]
        assert c.skipped and "generic_axis.eds" in c.detail and lacks in c.detail, (name, c.detail)


def test_cli_says_which_checks_the_eds_picked(capsys: pytest.CaptureFixture[str]) -> None:
    """The CLI's summary names the EDS, how many checks apply and the objects it lacks."""
    assert main(["conformance", "--profile", "generic", "--check", "identity.*",
                 "--check", "timing.counter_echo_own_count"]) == 0
    out = capsys.readouterr().out
    assert "checks picked from generic_axis.eds: 3 apply, 1 skipped (the EDS has no 0x2010)" in out


@pytest.mark.slow
def test_generic_passes_the_whole_suite() -> None:
    """Every check the generic EDS offers passes, and each one that needs an IC DDR extension
    (mode -1's 0x2020/0x2021, 0x200A, the counters) is skipped rather than failed."""
    whole = run_embedded(profile="generic")
    assert whole.passed, [(c.name, c.measured, c.detail) for c in whole.failed]
    assert any(c.name.startswith("stop.") and c.skipped for c in whole.checks)
