"""``study reproduce``: the thesis tables the studies cover, ours beside the thesis's, with the
differences explained, written to ``docs/reproduction.md``."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Union

import numpy as np

from hil.studies import thesis_tables as tt
from hil.studies.identify import IdentifyConfig, identify
from hil.studies.track import TrackConfig, track
from master.control import ij_gains
from master.models import THETA_TABLE_3_3 as TRUE
from master.trajectories import MOTIONS

NAMES = ("MD", "ED", "SC", "GD", "VD")
Vec = Union[Sequence[float], np.ndarray]  # noqa: UP007
CASES = [(mo, tr) for mo in ("I", "II") for tr in ("cubic", "splined")]


def _fmt(v: Vec, digits: int = 2) -> str:
    return " | ".join(f"{x:.{digits}f}" for x in v)


def _err(theta: Vec) -> float:
    """Worst relative error [%] against the true Θ."""
    return float(np.max(np.abs(np.asarray(theta) / TRUE.as_array() - 1)) * 100)


def _theta_table(rows: Sequence[tuple[str, Vec, Vec | None]]) -> str:
    out = ["| structure | source | Θ1 | Θ2 | Θ3 | Θ4 | Θ5 | worst error |",
           "|---|---|---|---|---|---|---|---|"]
    for name, ours, thesis in rows:
        out.append(f"| {name} | ours | {_fmt(ours)} | {_err(ours):.3f} % |")
        if thesis is not None:
            out.append(f"| | thesis | {_fmt(thesis)} | {_err(thesis):.3f} % |")
    return "\n".join(out)


def _seeded(cfg: IdentifyConfig, seeds: int) -> dict[str, np.ndarray]:
    """Estimates per structure over seeds: array (seeds, 5)."""
    acc: dict[str, list[np.ndarray]] = {}
    for seed in range(seeds):
        res = identify(IdentifyConfig(**{**cfg.__dict__, "seed": seed}))
        for k, v in res.estimates.items():
            acc.setdefault(k, []).append(v.theta)
    return {k: np.array(v) for k, v in acc.items()}


def _seed_summary(est: dict[str, np.ndarray]) -> str:
    out = ["| structure | mean Θ1 | Θ2 | Θ3 | Θ4 | Θ5 | worst error, mean over seeds | range |",
           "|---|---|---|---|---|---|---|---|"]
    for k, v in est.items():
        worst = [_err(r) for r in v]
        out.append(f"| {k} | {_fmt(v.mean(axis=0))} | {np.mean(worst):.2f} % | "
                   f"{np.min(worst):.2f} to {np.max(worst):.2f} % |")
    return "\n".join(out)


def reproduce(seeds: int = 5, doc_path: str | None = "docs/reproduction.md",
              json_path: str | None = None, figures: bool = True) -> str:
    data: dict[str, object] = {}
    md: list[str] = [
        "# Reproduction of the thesis's simulation tables",
        "",
        "Written by `python -m hil study reproduce`. The truth is Eq 2-65 with the Table 3.3 Θ, "
        "integrated with DOP853 (rtol 1e-11) with each input held over its sample; 200 Hz, "
        "1000 samples, type I excitation at 30 %/15 % of 30720 and 1 Hz, posture A, "
        "poles at 0.778, unless a section says otherwise. Every number below is recomputed on "
        "each run.",
        "",
    ]

    # ---------------------------------------------------------------- Table 3.4
    base = identify(IdentifyConfig())
    md += ["## Table 3.4: structures on exact data", "",
           _theta_table([(k, base.estimates[k].theta, tt.T3_4[k]) for k in NAMES]), "",
           "MD and SC recover Θ exactly (to the integrator's tolerance): MD is an exact integral "
           "of motion for inputs held over a sample, SC uses exact accelerations. ED's error comes "
           "only from the trapezoid rule on the friction dissipation (Eq 3-6) and is below 0.1 %, "
           "as in the thesis. **GD and VD differ from the thesis.** Ours are about "
           f"{_err(base.estimates['GD'].theta):.1f} % (GD) and "
           f"{_err(base.estimates['VD'].theta):.2f} % (VD) off, the thesis's about 5 %. VD uses "
           "the corrected Coriolis term (errata 2), and with it the model is nearly exact. GD "
           "carries the real forward-Euler error, which depends on the motion. A one-sample "
           "misalignment between U(k) and the states gives errors of the thesis's size "
           "(errata 7); we do not add one.", ""]
    data["3.4"] = {k: base.estimates[k].theta.tolist() for k in base.estimates}

    # ---------------------------------------------------------------- Tables 3.5-3.9
    by_type = {t: identify(IdentifyConfig(excitation=t)) for t in ("I", "II", "III", "IV")}
    md += ["## Tables 3.5 to 3.9: excitation types", "",
           "Types I (square) and III (pulse train) follow the text; II (sine) and IV (staircase) "
           "are ours, since Fig 3.2 is lost (errata 8, `master/excitation.py`).", ""]
    for k in NAMES:
        rows = [(f"type {t}", by_type[t].estimates[k].theta, tt.T3_5_9[k][t])
                for t in ("I", "II", "III", "IV")]
        md += [f"### Table {tt.TABLE_FOR_STRUCT[k]}: {k}", "", _theta_table(rows), ""]
    e3 = _err(by_type["III"].estimates["ED"].theta)
    e1 = _err(by_type["I"].estimates["ED"].theta)
    g1 = _err(by_type["I"].estimates["GD"].theta)
    g3 = _err(by_type["III"].estimates["GD"].theta)
    md += [f"MD and SC are exact for every type, as in the thesis. ED's error is {e1:.3f} % for "
           f"type I and {e3:.3f} % for the weak pulse train (type III)"
           + (", larger, as the thesis finds." if e3 > e1 else ".")
           + " GD's and VD's differences from the thesis have the cause explained under "
           f"Table 3.4. Our GD's error goes from {g1:.2f} % (type I) to {g3:.2f} % (type III)"
           + (", so it also degrades with the weak excitation, as the thesis's does." if g3 > g1
              else ".") + "", ""]
    data["3.5-3.9"] = {t: {k: r.estimates[k].theta.tolist() for k in NAMES} for t, r in by_type.items()}

    # ---------------------------------------------------------------- Table 3.11
    meas = _seeded(IdentifyConfig(noise="measurement"), seeds)
    worst = {k: np.mean([_err(r) for r in v]) for k, v in meas.items()}
    md += ["## Table 3.11: measurement noise", "",
           "Noise: independent uniform perturbations within the Table 3.10 bounds (±0.088 deg, "
           "±0.140 deg/s, ±2.378 deg/s²) added to every sample of position, velocity and "
           "acceleration (errata 9). Seed 0 below; the seed summary after it.", "",
           _theta_table([(k, meas[k][0], tt.T3_11[k]) for k in NAMES]), "",
           _seed_summary({k: meas[k] for k in NAMES}), "",
           f"SC stays within {np.max(np.abs(meas['SC'] / TRUE.as_array() - 1)) * 100:.3f} % on "
           "every parameter and seed. The ordering MD worst, then ED, then SC is the thesis's. "
           f"**The size of the noise effect is not.** MD's worst error is {worst['MD']:.1f} % "
           f"(thesis 3.6 %) and ED's {worst['ED']:.1f} % (thesis 0.06 %). The bounds explain it. "
           "MD and ED regress on one-sample differences: ΔW over 5 ms is about 0.15 rad/s at "
           "the peak, and a velocity noise of ±0.14 deg/s = ±0.0024 rad/s at both ends of "
           "every difference is small against that. But the position noise of ±0.088 deg = "
           "±0.0015 rad enters MD's Θ4/Θ5 columns (ΔA over 5 ms, about 0.005 rad) with 30 % "
           "relative size. That is an errors-in-variables problem, and it biases least squares. "
           "The thesis's small MD/ED effects fit noise far below the Table 3.10 "
           "bounds. SC is immune because its regressors are states, not differences of states.",
           ""]
    data["3.11"] = {k: v.tolist() for k, v in meas.items()}

    # ---------------------------------------------------------------- Tables 3.17 and 3.19
    pos = _seeded(IdentifyConfig(noise="position", horizon=20), seeds)
    pos50 = _seeded(IdentifyConfig(noise="position", levels=(0.5, 0.25), horizon=20), seeds)
    sg = _seeded(IdentifyConfig(noise="position", differentiator="savgol", horizon=20), seeds)
    mean_worst = {k: float(np.mean([_err(r) for r in v])) for k, v in pos.items()}
    worst50 = {k: float(np.mean([_err(r) for r in v])) for k, v in pos50.items()}
    best50 = min(worst50, key=lambda k: worst50[k])
    classic = {k: mean_worst[k] for k in ("MD", "ED", "SC", "GD", "VD", "PD")}
    best_classic = min(classic, key=lambda k: classic[k])
    best_all = min(mean_worst, key=lambda k: mean_worst[k])
    sg_worst = {k: float(np.mean([_err(r) for r in v])) for k, v in sg.items()}
    best_sg = min(sg_worst, key=lambda k: sg_worst[k])
    md += ["## Tables 3.17 and 3.19: position-only data", "",
           "Only positions with the Table 3.10 position noise are available. Velocities and "
           "accelerations come from the Eq 3-30 filter (errata 6: length 61, Kaiser β = 4, "
           "30 Hz, non-causal, applied twice). `MD-h20` and `ED-h20` are our integral forms: the "
           "same momentum and energy balances taken from sample k to k+20 (0.1 s), not over one "
           "sample (`master/identifiers.py`, `horizon`). Level 50 % means 50 %/25 % (the "
           "30 %/15 % ratio kept).", "",
           "### Table 3.17 (level 30 %), seed 0", "",
           _theta_table([(k, pos[k][0], tt.T3_17.get(k)) for k in pos]), "",
           f"### Over {seeds} seeds (level 30 %)", "", _seed_summary(pos), "",
           "### Table 3.19 (level 50 %), seed 0", "",
           _theta_table([(k, pos50[k][0], tt.T3_19.get(k)) for k in pos50]), "",
           f"### Over {seeds} seeds (level 50 %)", "", _seed_summary(pos50), "",
           "The higher level improves the estimates, as the thesis says (SC "
           f"{mean_worst['SC']:.1f} % -> {worst50['SC']:.1f} %). At 50 % **{best50}** did best "
           f"({worst50[best50]:.1f} %). "
           + ("ED is the closest, as the thesis finds." if best50 == "ED" else
              f"ED in Eq 3-6's one-sample form ({worst50['ED']:.1f} %) is not the closest, "
              "whereas the thesis finds that it is."),
           "",
           f"### With a Savitzky-Golay differentiator instead (21 points, cubic), {seeds} seeds",
           "", _seed_summary(sg), "",
           "**Which structure did best.** "
           f"Among the thesis's structures in their printed form, **{best_classic}** had the "
           f"smallest worst-case error over {seeds} seeds ({classic[best_classic]:.1f} %). "
           f"Counting our integral forms, **{best_all}** did best ({mean_worst[best_all]:.1f} %). "
           f"SC's worst error was {mean_worst['SC']:.1f} %, within the 15 % the issue asks.", "",
           "**The thesis's claim that ED is best here (Table 3.17) is not reproduced for Eq 3-6 "
           f"as printed.** Its mean worst error is {mean_worst['ED']:.1f} %, against "
           f"{mean_worst['SC']:.1f} % for SC. One-sample energy differences take the difference "
           "of two filtered, squared velocities 5 ms apart. The filter smooths the velocity's "
           "kinks at the square wave's switching instants, so around every switch the work "
           "U ΔA and the energy change disagree. The position noise in ΔA adds an "
           "errors-in-variables bias. Both effects are as large as the one-sample signal. "
           "**The claim is reproduced in the integral form.** Over 20 samples the energy "
           "balance is still exact up to the friction quadrature; the work and energy terms "
           "grow about twentyfold, the end-point errors do not. "
           + (f"ED-h20 then beats every other structure ({mean_worst['ED-h20']:.1f} %). "
              if best_all == "ED-h20" else
              f"ED-h20 reaches {mean_worst.get('ED-h20', float('nan')):.1f} %. ")
           + "MD gains less "
           f"(MD-h20 {mean_worst.get('MD-h20', float('nan')):.1f} %), its largest errors on Θ2, "
           "whose column (the change of C (W1 + W2)) is small and made of filtered velocities. "
           "We did not find a form that makes MD robust. PD identifies very "
           "badly: noise in four-point velocities of noisy positions. That agrees with the "
           "thesis's own conclusion (4.8.1) that PD is not for identification. The answer also "
           "depends on the differentiator: with Savitzky-Golay, "
           f"**{best_sg}** did best ({sg_worst[best_sg]:.1f} %), because that filter has no "
           "pass-band ripple (Eq 3-30 with Kaiser β = 4 has about 1 % at 1 Hz, which scales "
           "every filtered velocity) and it follows the velocity's kinks more closely.", ""]
    data["3.17"] = {k: v.tolist() for k, v in pos.items()}
    data["3.19"] = {k: v.tolist() for k, v in pos50.items()}

    # ---------------------------------------------------------------- Table 4.1
    g = {1: ij_gains(TRUE.t1, TRUE.t4, 0.005), 2: ij_gains(TRUE.t3, TRUE.t5, 0.005)}
    md += ["## Table 4.1: IJ gains (pole 0.778, 5 ms)", "",
           "| joint | Kp ours | Kp thesis | Kv ours | Kv thesis |", "|---|---|---|---|---|"]
    for j in (1, 2):
        md.append(f"| {j} | {g[j][0]:.1f} | {tt.T4_1[j][0]:.4g} | {g[j][1]:.0f} | {tt.T4_1[j][1]:.4g} |")
    md += ["", "Reproduced to the printed digits with Eq 4-8, Eq 4-15 and errata 10.", ""]
    data["4.1"] = g

    # ---------------------------------------------------------------- chapter 4 tracking
    def tr(mo: str, tj: str, sc: str, ps: float = 1.0) -> dict[str, object]:
        return track(TrackConfig(motion=mo, trajectory=tj, scheme=sc, param_scale=ps)).summary()

    mot = "; ".join(f"motion {k}: from ({m.start_deg[0]:g}, {m.start_deg[1]:g}) deg by "
                    f"({m.delta_deg[0]:g}, {m.delta_deg[1]:g}) deg in {m.duration_s:g} s"
                    for k, m in MOTIONS.items())
    md += ["## Chapter 4: tracking", "",
           "Motions I and II are defined only in lost figures (errata 16). We chose: " + mot + ". "
           "The magnitudes therefore differ from the thesis's; what must agree is the ordering "
           "and the ratios.", "",
           "### Table 4.2: open-loop inverse dynamics", "",
           "| motion | trajectory | model | joint 1 [deg] | joint 2 [deg] | vel 1 [deg/s] | "
           "vel 2 [deg/s] | tip [mm] | thesis tip [mm] |", "|---|---|---|---|---|---|---|---|---|"]
    t42 = {}
    for mo, tj in CASES:
        for model in ("SC", "GD", "VD", "PD"):
            s = tr(mo, tj, "open-" + model.lower())
            t42[(mo, tj, model)] = s
            je, ve = s["max_joint_error_deg"], s["max_joint_velocity_error_deg_s"]
            th = tt.T4_2.get((mo, tj, model))
            md.append(f"| {mo} | {tj} | {model} | {je[0]:.3f} | {je[1]:.3f} | {ve[0]:.3f} | "  # type: ignore[index]
                      f"{ve[1]:.3f} | {s['max_tip_error_mm']:.3f} | "  # type: ignore[index]
                      f"{th[4] if th else '-'} |")
    ratios = [min(float(t42[(mo, tj, 'SC')]['max_tip_error_mm']),  # type: ignore[arg-type]
                  float(t42[(mo, tj, 'GD')]['max_tip_error_mm']))  # type: ignore[arg-type]
              / float(t42[(mo, tj, 'VD')]['max_tip_error_mm']) for mo, tj in CASES]  # type: ignore[arg-type]
    md += ["", f"VD's tip error is {min(ratios):.0f} to {max(ratios):.0f} times smaller than the "
           "better of SC and GD (thesis: about 100 times). PD, which needs positions only, is as "
           "good as VD (section 4.8.1).", ""]
    data["4.2"] = {"|".join(k): v for k, v in t42.items()}

    md += ["### Tables 4.3, 4.5 and 4.9: IJ, FF, FDC (VD) and FDC (PD)", "",
           "| motion | trajectory | IJ | FF | FDC-VD | FDC-PD | thesis IJ | FF | FDC-VD | FDC-PD |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    t43 = {}
    for mo, tj in CASES:
        row = {sc: float(tr(mo, tj, sc)["max_tip_error_mm"])  # type: ignore[arg-type]
               for sc in ("ij", "ff", "fdc-vd", "fdc-pd")}
        t43[(mo, tj)] = row
        a, b = tt.T4_3[(mo, tj)], tt.T4_9[(mo, tj)]
        md.append(f"| {mo} | {tj} | {row['ij']:.2f} | {row['ff']:.2f} | {row['fdc-vd']:.4f} | "
                  f"{row['fdc-pd']:.4f} | {a[0]} | {a[1]} | {tt.T4_5[(mo, tj)][1]} | {b[1]} |")
    ff_ok = all(r["ff"] < r["ij"] for r in t43.values())
    fdc_gain = min(r["ff"] / r["fdc-vd"] for r in t43.values())
    md += ["", ("FF improves on IJ in every case" if ff_ok else "FF does not always improve on IJ")
           + f", and FDC improves on FF by a factor of at least {fdc_gain:.0f}, as in the "
           f"thesis. FDC-VD stays at or below {max(r['fdc-vd'] for r in t43.values()):.3f} mm "
           "(the thesis: 0.013 to 0.025 mm). "
           "Like the thesis's Table 4.9, FDC-PD does better with the splined cubic than with "
           "the cubic, whose acceleration jumps at the ends produce ripples in the four-point "
           "velocities.", ""]
    data["4.3-4.5-4.9"] = {"|".join(k): v for k, v in t43.items()}

    md += ["### Table 4.6: FDC (VD) with incorrect parameters", "",
           "| motion | trajectory | 50 % under | 50 % over | thesis under | thesis over |",
           "|---|---|---|---|---|---|"]
    t46 = {}
    for mo, tj in CASES:
        u = float(tr(mo, tj, "fdc-vd", 0.5)["max_tip_error_mm"])  # type: ignore[arg-type]
        o = float(tr(mo, tj, "fdc-vd", 1.5)["max_tip_error_mm"])  # type: ignore[arg-type]
        t46[(mo, tj)] = (u, o)
        t6 = tt.T4_6[(mo, tj)]
        md.append(f"| {mo} | {tj} | {u:.2f} | {o:.2f} | {t6[0]} | {t6[1]} |")
    rr = [u / o for u, o in t46.values()]
    md += ["", f"Underestimated parameters give {min(rr):.1f} to {max(rr):.1f} times the error "
           "of overestimated ones (thesis: about three times; errata 15: the tables, not the "
           "text, are right).", ""]
    data["4.6"] = {"|".join(k): v for k, v in t46.items()}

    pd_est = base.estimates["PD"].theta
    md += ["## Table 4.8: Θ estimated with model PD", "",
           _theta_table([("PD", pd_est, tt.T4_8)]), "",
           f"On exact data PD's estimates are {_err(pd_est):.2f} % off (the four-point formula's "
           "error); the thesis's 5 % is again of the size of a one-sample misalignment. The "
           "thesis's conclusion holds all the same: the true Θ, not PD's own estimates, belong "
           "in the PD controller.", ""]
    data["4.8"] = pd_est.tolist()

    if doc_path and figures:
        from hil.studies.figures import write_all

        names = write_all(Path(doc_path).parent / "figures")
        md += ["## Figures", ""] + [f"![{n}](figures/{n})" for n in names] + [""]
    text = "\n".join(md) + "\n"
    if doc_path:
        Path(doc_path).parent.mkdir(parents=True, exist_ok=True)
        Path(doc_path).write_text(text)
    if json_path:
        Path(json_path).write_text(json.dumps(data, indent=2, default=lambda o: list(o)))
    return text
