"""``python -m hil bench`` writes every figure the issue asks for (its values are measured, never
asserted: tests never time things)."""

from __future__ import annotations

import json

import pytest

from hil.cli import main

FIELDS = ("realtime_factor_main", "realtime_factor_full", "axis_cycle_us", "plant_cycle_us",
          "master_step_us", "frame_us")


@pytest.mark.slow
def test_bench_writes_the_figures(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A short bench (movement I, one repeat): every field present, finite and positive, the
    machine noted, the run's tip errors recorded, the main job (`hil run`'s) timed."""
    out = tmp_path / "b.json"
    assert main(["bench", "--repeats", "1", "--micro-repeats", "1", "--movements", "I",
                 "--main-repeats", "1", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    for k in FIELDS:
        assert isinstance(doc[k], float) and 0 < doc[k] < float("inf"), k
    assert doc["machine"]["cores"] >= 1 and len(doc["machine"]["load_average"]) == 3
    assert set(doc["tip_error_mm"]) == {"I/ij", "I/fdc-pd"}
    assert doc["control_steps"] > 100
    assert not any("reduced" in k for k in doc), "the reduced-fidelity mode is gone"


@pytest.mark.parametrize(("argv", "option"), [
    (["--repeats", "0"], "--repeats"), (["--movements", "V"], "--movements"),
    (["--movements", "I+II"], "--movements"), (["--micro-repeats", "0"], "--micro-repeats"),
    (["--main-repeats", "-1"], "--main-repeats")])
def test_bench_rejects_bad_arguments(argv: list[str], option: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """A usage error naming the option (exit 2) before any run; --movements as `hil run` takes
    it (commas)."""
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith(f"error: argument {option}")
