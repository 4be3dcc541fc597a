"""The fault-scenario library (hil/scenarios/*.toml): each scenario's expected outcome holds, the
CLI lists and runs them, and the same scenario and seed give byte-identical CAN logs."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil import scenario
from hil.canbus.bits import IFS_BITS, frame_bits
from hil.cli import main
from protocol.timing import BITRATE

LIBRARY = scenario.library()


def test_library_has_the_required_scenarios() -> None:
    names = {sc.name for sc in LIBRARY}
    assert len(LIBRARY) >= 12
    for need in ("heartbeat-loss", "frame-loss-5pct", "sync-burst", "bus-off-axis", "babbling-node",
                 "duplicate-reorder", "stuck-resolver", "supply-sag", "task-stall", "axis-reset"):
        assert need in names
    assert all(sc.expect for sc in LIBRARY), "every scenario states its expected outcome"


@pytest.mark.parametrize("sc", LIBRARY, ids=[sc.name for sc in LIBRARY])
def test_scenario_outcome_holds(sc: scenario.Scenario) -> None:
    fig, failed = scenario.evaluate(sc)
    assert not failed, failed


def test_same_scenario_and_seed_byte_identical_and_no_overlap(tmp_path: Path) -> None:
    sc = next(s for s in LIBRARY if s.name == "error-frames")
    logs = []
    for i in range(2):
        p = tmp_path / f"{i}.log"
        scenario.run(sc, str(p))
        logs.append(p.read_bytes())
    assert logs[0] == logs[1]
    prev = None
    for line in logs[0].decode().splitlines():
        ts, _, frame = line.split()[:3]
        cid, data = frame.split("#")
        end = round(float(ts.strip("()")) * BITRATE)
        start = end - frame_bits(int(cid, 16), bytes.fromhex(data))
        assert prev is None or start >= prev + IFS_BITS
        prev = end


def test_a_failed_expectation_is_reported() -> None:
    """The checker is not a rubber stamp: an impossible expectation fails."""
    sc = next(s for s in LIBRARY if s.name == "baseline")
    fig = {"completes": True, "tip_error_mm": 5.0}
    bad = scenario.parse({"name": "x", "expect": {"tip_error_mm_max": 1.0, "completes": True}})
    assert scenario.check(bad, fig) == ["tip_error_mm_max = 1.0: measured 5.0"]
    assert sc.expect


def test_cli_lists_and_runs(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(LIBRARY) >= 12
    path = next(s.path for s in LIBRARY if s.name == "task-stall")
    assert main(["run", "--scenario", path]) == 0
    out = capsys.readouterr().out
    assert "outcome: holds" in out and "axis_faults" in out


@pytest.mark.parametrize("doc,needle", [
    ({"name": "x", "fault": [{"kind": "nope"}]}, "kind 'nope'; accepted: drop"),
    ({"name": "x", "expect": {"speed_max": 1}}, "'speed_max' names no figure"),
    ({"name": "x", "run": {"job": "dance"}}, "job 'dance'; accepted: fdc, ij"),
    ({"name": "x", "fault": [{"kind": "drop", "probability": 1.5}]},
     r"\[\[fault\]\] 1: probability 1.5 out of range; accepted: 0 .. 1"),
    ({"name": "x", "fault": [{"kind": "stall", "from_s": -1}]}, "from_s must be a number of seconds"),
])
def test_bad_scenarios_are_one_line_errors(doc: dict, needle: str) -> None:
    with pytest.raises(scenario.ScenarioError, match=needle):
        scenario.parse(doc)


def test_missing_scenario_file_names_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--scenario", "/nonexistent.toml"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: --scenario") and "\n" == err[-1] and err.count("\n") == 1
