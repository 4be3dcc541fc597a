"""``python -m hil bench`` writes every figure the issue asks for (its values are measured, never
asserted: tests never time things)."""

from __future__ import annotations

import json

import pytest

from hil.cli import main

FIELDS = ("realtime_factor_full", "realtime_factor_reduced", "axis_cycle_us", "plant_cycle_us",
          "master_step_us", "frame_us")


def test_bench_writes_the_figures(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A short bench (movement I, one repeat): every field present, finite and positive, the
    machine noted, the tip errors of both fidelities recorded."""
    out = tmp_path / "b.json"
    assert main(["bench", "--repeats", "1", "--micro-repeats", "1", "--movements", "I",
                 "--seeds", "1", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    for k in FIELDS:
        assert isinstance(doc[k], float) and 0 < doc[k] < float("inf"), k
    assert doc["machine"]["cores"] >= 1 and len(doc["machine"]["load_average"]) == 3
    assert set(doc["tip_error_mm"]["full"]) == {"I/ij", "I/fdc-pd"}
    assert set(doc["tip_error_mm"]["reduced"]) == {"I/ij", "I/fdc-pd"}
    assert doc["control_steps"] > 100
    for k in ("tip_error_max_relative_difference", "tip_error_max_relative_difference_1ppm",
              "tip_error_seed_mean_max_relative_difference"):
        assert 0 <= doc[k] < 1, k
    # one seed (seed 0): its mean is seed 0's run, which the timed runs also were
    assert doc["tip_error_seed_mean_mm"] == doc["tip_error_mm"]


@pytest.mark.parametrize(("argv", "option"), [
    (["--repeats", "0"], "--repeats"), (["--movements", "V"], "--movements"),
    (["--movements", "I+II"], "--movements"), (["--seeds", "0"], "--seeds")])
def test_bench_rejects_bad_arguments(argv: list[str], option: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A usage error naming the option (exit 2) before any run; --movements as `hil run` takes
    it (commas)."""
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith(f"error: argument {option}")
