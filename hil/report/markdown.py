"""``report.md`` of ``python -m hil run``, built from the ``results.json`` document.

Every statement of a result is formatted from the numbers of the document (ours) or of
:mod:`hil.report.thesis` (the thesis's), and every comparison word is chosen by code from them
(:data:`WORDS`). Text that is not computed describes the method, or is attributed (to the thesis or
the issue); it never states a result.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hil.report import thesis as th
from master import identify_over_can as ic
from master import ij_tuning as ijt
from master.models import THETA_TABLE_3_3

#: The comparison words of the report; tests look them up here.
WORDS = {"within": "within", "outside": "outside", "all": "all", "not_all": "not all",
         "edge": "at the edge of the grid", "inside": "inside the grid"}
#: The report's bounds: selected Θ within 10 % of the rig's (the thesis's simulations, Table 3.19,
#: identify within 1.7 %; its experiment, section 5.2, has no truth to compare with); FDC tip error
#: <= 5 mm (Table 5.6: 3.78 to 4.25 mm) and <= IJ / 5 (Table 5.6: IJ 10.9 to 32.4 times FDC).
THETA_BOUND_PCT = 10.0
FDC_TIP_BOUND_MM = 5.0
RATIO_BOUND = 5.0
DESIGN = tuple(THETA_TABLE_3_3.as_array().tolist())
#: The FDC models, as the report names them.
FDC_MODELS = {"pd": "model PD (Eq 5-2, positions only)", "vd": "model VD (Eq 4-28)"}
#: Largest deviation of an inertial ratio from the design data's still called plausible [1].
PLAUSIBLE_RATIO = 0.05


def _f(v: Sequence[float], d: int = 1) -> str:
    return " | ".join(f"{x:.{d}f}" for x in v)


def worst_pct(theta: Sequence[float], truth: Sequence[float]) -> tuple[float, int]:
    """(largest |relative error| [%], its index)."""
    e = np.abs(np.asarray(theta) / np.asarray(truth) - 1) * 100
    i = int(np.argmax(e))
    return float(e[i]), i


def ratio_str(t: Sequence[float]) -> str:
    return f"1 : {t[1] / t[0]:.2f} : {t[2] / t[0]:.2f} and 1 : {t[4] / t[3]:.2f}"


def within(x: float, bound: float) -> str:
    return WORDS["within"] if x <= bound else WORDS["outside"]


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _header(d: dict[str, Any]) -> list[str]:
    return [
        "# Chapter 5 over CAN: identification, IJ tuning, FDC against IJ", "",
        f"Written by `python -m hil run` (robot: {d.get('robot')}, seed {d.get('seed')}, FDC model "
        f"{d.get('fdc_model')}): {d['virtual_time_s']:.1f} s of robot time in "
        f"{d['wall_time_s']:.1f} s of wall time. Every number and every comparison below is "
        "computed from `results.json` by `hil/report/markdown.py`; the thesis's values are its "
        "Tables 5.3, 5.4 and 5.6.", ""]


def _robot(d: dict[str, Any]) -> list[str]:
    tt = d.get("true_theta")
    out = ["## The robot", ""]
    if tt is None:
        out += ["The axes were outside this process (`--external-rig`): their Θ is unknown here.", ""]
        return out
    out += [f"The rig emulates the {d.get('robot')} robot (`hil/physical.py`). The lumped Θ its "
            "physics implies (`true_theta`), which the master never sees, beside the design data:",
            "", "| | Θ1 | Θ2 | Θ3 | Θ4 | Θ5 | Θ1:Θ2:Θ3 and Θ4:Θ5 |", "|---|---|---|---|---|---|---|",
            f"| rig (true) | {_f(tt)} | {ratio_str(tt)} |",
            f"| design data (Table 3.3) | {_f(DESIGN)} | {ratio_str(DESIGN)} |", ""]
    n = d.get("hard_stop_contacts")
    if n is not None:
        out += [f"The rig counted {_plural(int(n), 'hard-stop contact')} over the whole run.", ""]
    return out


def _estimates_table(d: dict[str, Any], level: float) -> list[str]:
    tt = d.get("true_theta")
    rows = [e for e in d["identification"] if e["level"] == level]
    thesis = th.BY_LEVEL.get(level, {})
    out = ["| structure | source | Θ1 | Θ2 | Θ3 | Θ4 | Θ5 | ratios | worst error vs rig |",
           "|---|---|---|---|---|---|---|---|---|"]
    for e in sorted(rows, key=lambda e: th.STRUCTURE_ORDER.index(e["structure"])):
        t = e["theta"]
        w = f"{worst_pct(t, tt)[0]:.1f} %" if tt else "-"
        out.append(f"| {e['structure']} | ours | {_f(t)} | {ratio_str(t)} | {w} |")
        out.append(f"| | ± 95 % | {_f(e['ci95'])} | | |")
        if e["structure"] in thesis:
            out.append(f"| | thesis | {_f(thesis[e['structure']], 2)} | "
                       f"{ratio_str(thesis[e['structure']])} | |")
    return out + [""]


def _plausibility(d: dict[str, Any]) -> list[str]:
    """The thesis's test (section 5.2): the ratios Θ2/Θ1, Θ3/Θ1 against the design data's."""
    lv = max(x["level"] for x in d["excitation"])
    des = np.array(DESIGN)
    close: list[str] = []
    far: list[str] = []
    for e in d["identification"]:
        if e["level"] != lv:
            continue
        t = np.asarray(e["theta"])
        dev = max(abs((t[1] / t[0]) / (des[1] / des[0]) - 1), abs((t[2] / t[0]) / (des[2] / des[0]) - 1))
        (close if dev <= PLAUSIBLE_RATIO else far).append(f"{e['structure']} ({100 * dev:.1f} %)")
    text = (f"The thesis's plausibility test compares the ratios Θ1:Θ2:Θ3 with the design data's "
            f"({ratio_str(DESIGN).split(' and ')[0]}). At level {lv:g}, the inertial ratios of "
            + (", ".join(close) if close else "no structure")
            + f" are within {100 * PLAUSIBLE_RATIO:g} % of the design's"
            + (f"; those of {', '.join(far)} are not" if far else "") + ".")
    return [text, ""]


def _identification(d: dict[str, Any], figs: dict[str, str]) -> list[str]:
    out = ["## Identification over CAN (section 5.2)", "",
           f"Square waves ({ic.FREQS_HZ[0]:g} Hz on joint 1, {ic.FREQS_HZ[1]:g} Hz on joint 2, one "
           "level for both joints) are sent as "
           f"DEMANDs at {d['excitation'][0]['rate_hz']:g} Hz in mode -1; the master records the "
           "resolver positions from FEEDBACK and differentiates them with the Eq 3-30 filter "
           f"(length 61, Kaiser β = 4, {ic.CUTOFF_HZ:g} Hz), once and twice. Each run's phase shift "
           f"is the one of {len(ic.PHASE_CANDIDATES)} candidates with the largest distance to the "
           "hard stops predicted by the master's model at that time (the design data for the "
           "first run, the first run's ED estimate for the second; `master/identify_over_can.py`). "
           f"Structure PD is given the positions through the matching {ic.CUTOFF_HZ:g} Hz low-pass.", "",
           "| level | samples | phase shift of joint 2 [deg of its period] | predicted stop margin "
           "[deg] | measured stop margin [deg] | guard tripped |", "|---|---|---|---|---|---|"]
    for x in d["excitation"]:
        out.append(f"| {x['level']:g} | {x['samples']} | {x['phase_shift_deg_of_joint2_period']:.0f} | "
                   f"{x['predicted_stop_margin_deg']:.1f} | {x['measured_stop_margin_deg']:.1f} | "
                   f"{'yes' if x['guard_tripped'] else 'no'} |")
    out.append("")
    for x in d["excitation"]:
        lv = x["level"]
        name = th.TABLE_NAME.get(lv)
        out += [f"### {'Table ' + name + ' analogue' if name else 'Estimates'}: level {lv:g}, "
                f"{x['samples']} samples", ""]
        out += _estimates_table(d, lv)
    out += _plausibility(d)
    for key in ("excitation_0", "excitation_1", "stepwise"):
        if key in figs:
            out += [f"![{key}]({figs[key]})", ""]
    return out


def _selection(d: dict[str, Any]) -> list[str]:
    s = d.get("selected")
    if s is None:
        return []
    tt = d.get("true_theta")
    out = ["## The Θ for control", "",
           f"Rule (`master/chapter5.py`): {s['rule']}. FDC inverts model VD or PD, VD's "
           "positions-only form (model PD: model VD with the four-point velocities of Eq 4-32, which is "
           "Eq 4-33 of the thesis), so the Θ is judged by the demands the controller's model "
           "computes for a motion that was measured but not used for fitting. The thesis took ED's "
           "level-6000 row, by its simulation results (Table 3.19).", "",
           "| structure | VD demand error on the other run [counts RMS] | free-run angle error "
           "[deg RMS] | worst error vs rig |", "|---|---|---|---|"]
    ests = {e["structure"]: e for e in d["identification"] if e["level"] == s["level"]}
    for name in th.STRUCTURE_ORDER:
        if name in s["prediction_rms_counts"]:
            w = f"{worst_pct(ests[name]['theta'], tt)[0]:.1f} %" if tt else "-"
            out.append(f"| {name} | {s['prediction_rms_counts'][name]:.1f} | "
                       f"{s['output_error_deg'][name]:.2f} | {w} |")
    out.append("")
    by_oe = min(s["output_error_deg"], key=lambda k: s["output_error_deg"][k])
    theta = ", ".join(f"{v:.1f}" for v in s["theta"])
    text = (f"The rule selects {s['structure']} (level {s['level']:g}): Θ = ({theta}). "
            f"The free-run angle error, reported only, is smallest for {by_oe}.")
    if tt:
        ws, i = worst_pct(s["theta"], tt)
        text += (f" The selected Θ's worst error against the rig's is {ws:.1f} % (Θ{i + 1}), "
                 f"{within(ws, THETA_BOUND_PCT)} this report's bound of {THETA_BOUND_PCT:g} % (the "
                 "thesis's simulations identify within 1.7 %, Table 3.19).")
        name, lv = th.THESIS_CHOICE
        ed = next((e for e in d["identification"]
                   if e["structure"] == name and e["level"] == lv), None)
        if ed is not None:
            we, ie = worst_pct(ed["theta"], tt)
            text += (f" The thesis's choice, {name} at level {lv:g}, would have been {we:.1f} % "
                     f"off (Θ{ie + 1}), {within(we, THETA_BOUND_PCT)} that bound; its ratios are "
                     f"{ratio_str(ed['theta'])} against the thesis's {ratio_str(th.T5_4[name])}.")
    return out + [text, ""]


def _ij(d: dict[str, Any], figs: dict[str, str]) -> list[str]:
    rows = d.get("ij_coefficients", [])
    trials = d.get("ij_trials", [])
    out = ["## IJ tuning (section 5.3)", "",
           "Each joint is tuned with the other locked (held by its own IJ in profile position). The "
           "candidates place the poles of Eq 5-4's loop around the identified joint model: a pair "
           "of natural frequency f_n and damping ζ, a real pole at f_n and one at z = 0. The grid "
           "keeps section 4.3's rules for this controller: critically damped or overdamped "
           f"(ζ >= {min(ijt.DAMPING):g}) and f_n at most {max(ijt.NATURAL_HZ):g} Hz, half the first "
           "structural resonance. Each candidate is written by SDO (0x2004) and scored by the "
           f"largest tracking error of a {ijt.TRIAL_DEG:g}° cycloid in {ijt.TRIAL_S:g} s, out and "
           f"back, each with {ijt.SETTLE_S:g} s after it, at the SYNCs (`master/ij_tuning.py`). "
           "The thesis does not print its coefficients.", "",
           "| joint | f_n [Hz] | ζ | b1 | a1 | a2 | a3 | trial error [deg] | locked joint moved "
           "[deg] |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        fn = f"{r['natural_hz']:g}" if "natural_hz" in r else "-"
        z = f"{r['damping']:g}" if "damping" in r else "-"
        te = f"{r['trial_max_error_deg']:.2f}" if "trial_max_error_deg" in r else "-"
        lk = next((f"{t['locked_excursion_deg']:.2f}" for t in trials
                   if t["joint"] == r["joint"] and t["coefficients"] == [r["b1"], r["a1"], r["a2"],
                                                                          r["a3"]]), "-")
        out.append(f"| {r['joint']} | {fn} | {z} | {r['b1']:.5f} | {r['a1']:.3f} | {r['a2']:.3f} "
                   f"| {r['a3']:.3f} | {te} | {lk} |")
    out.append("")
    if trials:
        fns = sorted({t["natural_hz"] for t in trials})
        zs = sorted({t["damping"] for t in trials})
        where = []
        for r in rows:
            if "natural_hz" not in r:
                continue
            bounds = []
            if r["natural_hz"] == fns[-1]:
                bounds.append(f"the highest f_n ({fns[-1]:g} Hz)")
            if r["damping"] == zs[0]:
                bounds.append(f"the lowest ζ ({zs[0]:g})")
            where.append(f"joint {r['joint']}'s is " + (" and ".join(bounds) if bounds
                                                        else WORDS["inside"]))
        out += [f"{_plural(len(trials), 'candidate')} were tried ({len(fns)} natural frequencies × "
                f"{len(zs)} damping ratios per joint). Of the choices, " + "; ".join(where) + ".", ""]
    if "ij_search" in figs:
        out += [f"![IJ search]({figs['ij_search']})", ""]
    return out


def _movements(d: dict[str, Any], figs: dict[str, str]) -> list[str]:
    mv = d["movements"]
    by = {(r["name"], r["scheme"].split("-")[0]): r for r in mv}
    out = ["## Test movements (Tables 5.5 and 5.6)", "",
           f"FDC on {FDC_MODELS.get(str(d.get('fdc_model')), str(d.get('fdc_model')))} at "
           f"{d.get('rate_hz', 0):g} Hz, poles at z = {d.get('fdc_pole', 0):g}, with the selected Θ, "
           f"against the tuned IJ at {ijt.IJ_RATE_HZ / 1000:g} kHz in the axes. Maximum errors (joint "
           "errors signed, as in Table 5.6):", "",
           "| movement | source | FDC j1 [deg] | FDC j2 [deg] | IJ j1 [deg] | IJ j2 [deg] | FDC tip "
           "[mm] | IJ tip [mm] | IJ / FDC |", "|---|---|---|---|---|---|---|---|---|"]
    ratios, fdc_tips = [], []
    for name in ("I", "II", "III", "IV"):
        f, i = by.get((name, "fdc")), by.get((name, "ij"))
        if f is None or i is None:
            continue
        q = i["max_tip_error_mm"] / f["max_tip_error_mm"]
        ratios.append((q, name))
        fdc_tips.append((f["max_tip_error_mm"], name))
        out.append(f"| {name} | ours | {_f(f['max_joint_error_deg'], 2)} | "
                   f"{_f(i['max_joint_error_deg'], 2)} | {f['max_tip_error_mm']:.2f} | "
                   f"{i['max_tip_error_mm']:.2f} | {q:.1f} |")
        t = th.T5_6[name]
        out.append(f"| | thesis | {_f(t[:4], 2)} | {t[4]:.2f} | {t[5]:.2f} | {t[5] / t[4]:.1f} |")
    out.append("")
    if ratios:
        tip, tname = max(fdc_tips)
        qlo, qname = min(ratios)
        qhi = max(ratios)[0]
        tq = [t[5] / t[4] for t in th.T5_6.values()]
        ok = WORDS["all"] if qlo >= RATIO_BOUND else WORDS["not_all"]
        out += [f"FDC's largest tip error is {tip:.2f} mm (movement {tname}), "
                f"{within(tip, FDC_TIP_BOUND_MM)} this report's bound of {FDC_TIP_BOUND_MM:g} mm "
                f"(the thesis's FDC: {min(t[4] for t in th.T5_6.values()):.2f} to "
                f"{max(t[4] for t in th.T5_6.values()):.2f} mm, Table 5.6). The tuned IJ's "
                f"tip error is {qlo:.1f} (movement {qname}) to {qhi:.1f} times FDC's: {ok} movements "
                f"reach this report's factor {RATIO_BOUND:g}. In the thesis the factor is "
                f"{min(tq):.1f} to {max(tq):.1f}.", ""]
    for k in ("I", "II", "III", "IV"):
        if f"movement_{k}" in figs:
            out += [f"![movement {k}]({figs[f'movement_{k}']})", ""]
    return out


def _logs(d: dict[str, Any]) -> list[str]:
    logs = d.get("can_logs", [])
    if not logs:
        return []
    frames = d.get("frames")
    n = f"{frames} frames" if frames is not None else "the frames"
    return ["## CAN log", "", f"Every frame on the bus ({n}, stamped with virtual time): "
            + ", ".join(f"[`{p}`]({p})" for p in logs)
            + " (candump and Vector ASC; `can.LogReader` reads both).", ""]


def build(d: dict[str, Any], figs: dict[str, str]) -> str:
    parts = (_header(d) + _robot(d) + _identification(d, figs) + _selection(d) + _ij(d, figs)
             + _movements(d, figs) + _logs(d))
    return "\n".join(parts)
