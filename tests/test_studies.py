"""The chapter 3 and 4 studies through the CLI, with the issue's acceptance numbers."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.studies import thesis_tables as tt
from hil.studies.identify import IdentifyConfig
from hil.studies.report import WORDS, build_report
from hil.studies.reproduce import Results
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
    """SC within the issue's 15 %; the integral form improves ED; the JSON intervals are the
    t-based 95 % half-widths recomputed here from lstsq's residuals (a second method)."""
    from scipy import stats

    from hil.studies.identify import IdentifyConfig, make_samples
    from master.identifiers import sc

    doc = _identify(tmp_path, "--noise", "position", "--horizon", "20")
    assert np.all(_err(doc, "SC") < 0.15)
    assert np.max(_err(doc, "ED-h20")) < np.max(_err(doc, "ED"))
    s, _, _ = make_samples(IdentifyConfig(noise="position", horizon=20))
    reg = sc(s)
    theta, res, *_ = np.linalg.lstsq(reg.Psi, reg.y, rcond=None)
    dof = len(reg.y) - 5
    half = stats.t.ppf(0.975, dof) * np.sqrt(res[0] / dof * np.diag(np.linalg.inv(reg.Psi.T @ reg.Psi)))
    assert np.allclose(doc["estimates"]["SC"], theta, rtol=1e-9)
    assert np.allclose([hi - lo for lo, hi in doc["intervals"]["SC"]], 2 * half, rtol=1e-6)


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


def test_reproduce_writes_the_document(tmp_path: Path) -> None:
    """--out gets reproduction.md; the numbers in it are those of the JSON results."""
    out = tmp_path / "docs"
    js = tmp_path / "rep.json"
    assert main(["study", "reproduce", "--out", str(out), "--json", str(js), "--seeds", "1",
                 "--no-figures"]) == 0
    text = (out / "reproduction.md").read_text()
    data = json.loads(js.read_text())
    for k in ("MD", "ED", "SC", "GD", "VD"):
        row = " | ".join(f"{x:.2f}" for x in data["t3_4"][k])
        assert row in text, k
    kp = data["gains"]["1"][0]
    assert f"{kp:.1f}" in text
    assert not (out / "figures").exists()


# ------------------------------------------------------------------ the report builder
# Results made from the thesis's own tables (so "ours" is known), then perturbed: the statements
# must follow the numbers. The comparison words are looked up in report.WORDS, never repeated.

def _fake_results() -> Results:
    types = ("I", "II", "III", "IV")
    names = ("MD", "ED", "SC", "GD", "VD")
    a = lambda x: np.array(x, dtype=float)  # noqa: E731
    seeds2 = lambda x: np.array([x, x], dtype=float)  # noqa: E731
    pos = {k: seeds2(tt.T3_17[k]) for k in names}
    pos.update({"PD": seeds2(tt.T4_8), "MD-h20": seeds2(tt.T3_19["MD"]),
                "ED-h20": seeds2(tt.T3_19["ED"])})
    pos50 = {k: seeds2(tt.T3_19[k]) for k in names}
    pos50.update({"PD": seeds2(tt.T4_8), "MD-h20": seeds2(tt.T3_19["MD"]),
                  "ED-h20": seeds2(tt.T3_19["ED"])})
    meas = {k: seeds2(tt.T3_11[k]) for k in names}
    cases = [(mo, tj) for mo in ("I", "II") for tj in ("cubic", "splined")]
    t42: dict[tuple[str, str, str], dict[str, object]] = {}
    for mo, tj in cases:
        for m in ("SC", "GD", "VD", "PD"):
            row = tt.T4_2[(mo, tj, "VD" if m == "PD" else m)]
            t42[(mo, tj, m)] = {"max_tip_error_mm": row[4], "max_joint_error_deg": list(row[:2]),
                                "max_joint_velocity_error_deg_s": list(row[2:4])}
    return Results(
        seeds=2, config=IdentifyConfig(),
        pole=0.778, horizon=20,
        t3_4={**{k: a(tt.T3_4[k]) for k in names}, "PD": a(tt.T4_8)},
        by_type={t: {k: a(tt.T3_5_9[k][t]) for k in names} for t in types},
        meas=meas, pos=pos, pos50=pos50, savgol=pos,
        data_scale={"max_dW_rad_s": 0.38, "max_dA_rad": 0.035, "bound_A_rad": 0.0015,
                    "bound_W_rad_s": 0.0024},
        ripple_1hz=0.009,
        noise_models={"baseline": {"I": meas, "III": {k: seeds2(tt.T3_12[k]) for k in names}}},
        gains={1: (1060.6, 17171.0), 2: (498.4, 7631.0)},
        motions={"I": ((0.0, 45.0), (60.0, -60.0), 0.45)},
        t4_2=t42,
        t4_3={c: {"ij": tt.T4_3[c][0], "ff": tt.T4_3[c][1], "fdc-vd": tt.T4_5[c][1],
                  "fdc-pd": tt.T4_9[c][1]} for c in cases},
        t4_6={c: tt.T4_6[c] for c in cases})


def _sentence(text: str, *needles: str) -> str:
    """The one sentence of the report that contains every needle."""
    found = [s for line in text.splitlines() for s in re.split(r"(?<=[.;])\s+(?=[A-Z*(])", line)
             if all(n in s for n in needles)]
    assert len(found) == 1, (needles, found)
    return found[0]


def _worst(theta: object) -> float:
    """Worst relative error [%], computed here independently of the report."""
    return float(np.max(np.abs(np.asarray(theta) / TRUE - 1)) * 100)


def test_report_comparison_follows_the_numbers() -> None:
    """ED on exact data: 0.050 % is below the thesis's, 0.200 % above; the printed numbers are
    those of the results and of Table 3.4."""
    thesis = f"{_worst(tt.T3_4['ED']):.3f} %"
    words = []
    for e in (0.0005, 0.002):
        r = _fake_results()
        r.t3_4["ED"] = TRUE * (1 + np.array([e, 0, 0, 0, 0]))
        s = _sentence(build_report(r), f"{100 * e:.3f} %", thesis)
        words.append([w for w in (WORDS["lt"], WORDS["gt"]) if f" {w} " in s])
    assert words == [[WORDS["lt"]], [WORDS["gt"]]]


def test_report_bound_and_ordering_statements_flip() -> None:
    """SC's position-only error inside or outside the issue's 15 %; the noise-case orderings
    agree when ours are the thesis's numbers and differ once MD becomes exact."""
    for worst, word in ((10.0, "within"), (20.0, "outside")):
        r = _fake_results()
        r.pos["SC"] = np.array([TRUE * (1 + np.array([worst / 100, 0, 0, 0, 0]))] * 2)
        s = _sentence(build_report(r), f"SC's was {worst:.1f} %")
        assert f" {WORDS[word]} " in s and f" {WORDS['outside' if word == 'within' else 'within']} " not in s
    r = _fake_results()
    s = _sentence(build_report(r), " < MD", "the orderings")
    assert s.rstrip(".").endswith(WORDS["agree"])
    r.meas["MD"] = np.array([TRUE, TRUE])
    s = _sentence(build_report(r), "MD < ", "the orderings")
    assert s.rstrip(".").endswith(WORDS["differ"])


def test_report_prints_the_thesis_ratios_of_table_4_2() -> None:
    """The open-loop SC/GD-to-VD ratios quoted for the thesis are Table 4.2's (36 to 103 as
    computed here), and ours are those of the results."""
    r = _fake_results()
    for k in r.t4_2:
        if k[2] == "VD":
            r.t4_2[k] = {**r.t4_2[k], "max_tip_error_mm": 2 * float(r.t4_2[k]["max_tip_error_mm"])}  # type: ignore[arg-type]
    th = [min(tt.T4_2[(mo, tj, "SC")][4], tt.T4_2[(mo, tj, "GD")][4]) / tt.T4_2[(mo, tj, "VD")][4]
          for mo in ("I", "II") for tj in ("cubic", "splined")]
    s = _sentence(build_report(r), f"{min(th):.0f} ", f"{max(th):.0f} ")
    assert round(min(th)) == 36 and round(max(th)) == 103
    assert f"{min(th) / 2:.0f} " in s and f"{max(th) / 2:.0f} " in s
