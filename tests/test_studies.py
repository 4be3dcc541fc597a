"""The chapter 3 and 4 studies through the CLI, with the issue's acceptance numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from master.models import THETA_TABLE_3_3

TRUE = THETA_TABLE_3_3.as_array()


def _identify(tmp_path: Path, *args: str) -> dict:
    out = tmp_path / "id.json"
    assert main(["study", "identify", *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def _err(doc: dict, name: str) -> np.ndarray:
    return np.abs(np.array(doc["estimates"][name]) / TRUE - 1)


def test_identify_exact_data(tmp_path: Path) -> None:
    doc = _identify(tmp_path, "--noise", "none")
    assert set(doc["estimates"]) >= {"MD", "ED", "SC", "GD", "VD", "PD"}
    assert np.all(_err(doc, "MD") < 1e-4) and np.all(_err(doc, "SC") < 1e-4)
    assert np.all(_err(doc, "ED") < 2e-3) and np.all(_err(doc, "VD") < 2e-3)


def test_identify_stepwise_ends_at_the_batch_estimate(tmp_path: Path) -> None:
    doc = _identify(tmp_path, "--noise", "measurement", "--stepwise")
    for name in ("MD", "SC", "ED"):
        hist = np.array(doc["stepwise"][name])
        assert hist.shape[1] == 5 and len(hist) >= 999
        assert np.allclose(hist[-1], doc["estimates"][name], rtol=1e-4)


def test_identify_measurement_noise(tmp_path: Path) -> None:
    doc = _identify(tmp_path, "--noise", "measurement", "--seed", "3")
    assert np.all(_err(doc, "SC") < 1e-3)
    worst = {k: float(np.max(_err(doc, k))) for k in ("MD", "ED", "SC")}
    assert worst["MD"] == max(worst.values())


def test_identify_position_only(tmp_path: Path) -> None:
    doc = _identify(tmp_path, "--noise", "position", "--horizon", "20")
    for name in ("MD", "ED", "SC", "GD", "VD", "PD"):
        est, ci = doc["estimates"][name], doc["intervals"][name]
        assert len(est) == 5 and len(ci) == 5
        assert all(lo < t < hi for t, (lo, hi) in zip(est, ci))
    assert np.all(_err(doc, "SC") < 0.15)
    assert np.max(_err(doc, "ED-h20")) < np.max(_err(doc, "ED"))


def _track(tmp_path: Path, **kw: object) -> float:
    out = tmp_path / "tr.json"
    args = ["study", "track"]
    for k, v in kw.items():
        args += [f"--{k.replace('_', '-')}", str(v)]
    assert main([*args, "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert len(doc["max_joint_error_deg"]) == 2 and len(doc["max_joint_velocity_error_deg_s"]) == 2
    return float(doc["max_tip_error_mm"])


@pytest.mark.parametrize("motion", ["I", "II"])
@pytest.mark.parametrize("trajectory", ["cubic", "splined"])
def test_track_orderings(tmp_path: Path, motion: str, trajectory: str) -> None:
    e = {s: _track(tmp_path, motion=motion, trajectory=trajectory, scheme=s)
         for s in ("open-sc", "open-gd", "open-vd", "ij", "ff", "fdc-vd")}
    assert e["open-vd"] * 20 <= e["open-sc"] and e["open-vd"] * 20 <= e["open-gd"]
    assert e["fdc-vd"] <= 0.1 and e["fdc-vd"] * 50 <= e["ff"]
    assert e["ff"] < e["ij"]


def test_underestimated_parameters_hurt_more(tmp_path: Path) -> None:
    under = _track(tmp_path, motion="II", trajectory="splined", scheme="fdc-vd", param_scale=0.5)
    over = _track(tmp_path, motion="II", trajectory="splined", scheme="fdc-vd", param_scale=1.5)
    assert under > over


def test_study_arguments_are_checked(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "track", "--scheme", "pid"]) == 1
    assert "--scheme: got 'pid'; accepted: open-sc" in capsys.readouterr().err
    assert main(["study", "identify", "--level", "a,b"]) == 1
    assert "--level: expected one or two numbers" in capsys.readouterr().err
    assert main(["study", "identify", "--excitation", "V"]) == 1
    assert "--excitation: got 'V'; accepted: I, II, III, IV" in capsys.readouterr().err


def test_reproduce_writes_the_document(tmp_path: Path) -> None:
    doc = tmp_path / "reproduction.md"
    out = tmp_path / "rep.json"
    assert main(["study", "reproduce", "--doc", str(doc), "--json", str(out), "--seeds", "2"]) == 0
    text = doc.read_text()
    for table in ("3.4", "3.5", "3.9", "3.11", "3.17", "3.19", "4.1", "4.2", "4.3", "4.5", "4.6",
                  "4.8", "4.9"):
        assert f"Table {table}" in text or f"Tables {table}" in text or f", {table}" in text, table
    assert "did best" in text and "ED is best here" in text
    assert json.loads(out.read_text())["4.1"]
