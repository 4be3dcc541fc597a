"""The ``results.json`` document of ``python -m hil run``.

Top-level keys: ``true_theta`` (the rig's five Θ), ``hard_stop_contacts`` (counted by the rig),
``identification`` (one entry per run and structure: ``level``, ``structure``, ``theta``,
``ci95``, ...), ``excitation`` (the runs: level, samples, phase shift, margins), ``selected`` (the
structure, its Θ, the rule and its scores), ``ij_coefficients`` (per joint: b1, a1, a2, a3 of Eq
5-4 and the search's choice), ``ij_trials``, ``movements`` (Table 5.6 rows, as before), and run
metadata.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hil.chapter5_session import RunOutcome



def theta_error_pct(theta: Any, truth: Any) -> list[float]:
    """Relative error of each Θi against the truth [%]."""
    return [float(100.0 * (a / b - 1.0)) for a, b in zip(theta, truth)]


def build(out: RunOutcome, meta: dict[str, Any]) -> dict[str, Any]:
    r = out.result
    sel = r.selection
    doc: dict[str, Any] = dict(meta)
    doc["virtual_time_s"] = out.virtual_s
    doc["wall_time_s"] = out.wall_s
    doc["frames"] = out.frames
    doc["true_theta"] = list(out.true_theta) if out.true_theta is not None else None
    doc["hard_stop_contacts"] = out.hard_stop_contacts
    doc["rot_offsets"] = {str(k): v for k, v in r.rot_offsets.items()}
    doc["excitation"] = [
        {"level": run.spec.level, "samples": run.spec.samples, "rate_hz": 1.0 / run.dt,
         "phase_shift": run.phase, "phase_shift_deg_of_joint2_period": 360.0 * run.phase,
         "predicted_stop_margin_deg": run.predicted_margin_deg,
         "measured_stop_margin_deg": run.measured_margin_deg, "guard_tripped": run.guard_tripped}
        for run in r.runs]
    doc["identification"] = [e.as_dict() for e in r.identification]
    if sel is not None:
        s = sel.as_dict()
        if out.true_theta is not None:
            s["error_pct_vs_true"] = theta_error_pct(sel.theta, out.true_theta)
        doc["selected"] = s
    doc["ij_coefficients"] = []
    for j, c in enumerate(r.ij_coefficients):
        entry: dict[str, Any] = {"joint": j + 1, "b1": c[0], "a1": c[1], "a2": c[2], "a3": c[3]}
        mine = [t for t in r.ij_trials if t.joint == j]
        if mine:
            best = min(mine, key=lambda t: t.max_error_deg)
            entry.update(natural_hz=best.natural_hz, damping=best.damping,
                         trial_max_error_deg=best.max_error_deg)
        doc["ij_coefficients"].append(entry)
    doc["ij_trials"] = [t.as_dict() for t in r.ij_trials]
    doc["phase_end_times_s"] = r.phase_times_s
    doc["movements"] = [m.summary() for m in r.movements]
    return doc


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def write(path: Path, doc: dict[str, Any]) -> None:
    path.write_text(json.dumps(_plain(doc), indent=2) + "\n")
