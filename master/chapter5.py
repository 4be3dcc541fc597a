"""Chapter 5 over CAN, as the thesis did it: the master does not know Θ; it finds it.

1. Commission RotOffset (appendix B) and home with a first IJ designed from the design data (the
   only Θ the master has before it has identified one).
2. Identify the arm from resolver positions only (section 5.2, ``master.identify_over_can``):
   level 5000 for 400 samples (Table 5.3), then level 6000 for 1000 samples (Table 5.4), every
   structure, and select one Θ for control by :func:`select` (below).
3. Tune the axis-local IJ (Eq 5-4) one joint at a time with the other locked
   (``master.ij_tuning``).
4. Test movements I to IV (Table 5.5) with the tuned IJ at 1.5 kHz and with FDC on model PD
   (Eq 5-2, pole 0.6) at 100 Hz with the selected Θ (Table 5.6).

**Selection rule.** The thesis takes ED's level-6000 row, because ED was the best structure in its
simulations with noisy positions (Table 3.19). That is a choice made from a simulation of a robot
that is not the one on the bench. Here the choice is made from the bench's own data, by the use Θ
is put to: FDC inverts model PD, the positions-only form of model VD (errata 14). Each
structure's level-6000 Θ is put into model VD, and VD computes the demands for the motion measured
in the *other* run (level 5000, not used for that estimate); the Θ whose demands are closest (RMS)
to the demands that really moved the arm is selected. Cross-validation keeps any structure from
winning by fitting its own data's noise; judging through VD judges Θ by what the controller will do
with it. The thesis's plausibility test (the ratios Θ1:Θ2:Θ3 and Θ4:Θ5 against the design data's,
section 5.2) and a free-run output error are reported beside it, not used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from master import ij_tuning
from master.experiment import Experiment, ExperimentConfig, MovementResult
from master.identify_over_can import (
    RUNS,
    Estimate,
    ExcitationSpec,
    RunData,
    choose_phase,
    estimate_all,
    excite,
    output_errors_deg,
    prediction_error,
    stepwise,
    stop_margin_deg,
)
from master.master import Master
from master.models import THETA_TABLE_3_3, Theta

Progress = Callable[[str, float, dict[str, object]], None]


def ratios(theta: tuple[float, ...] | Theta) -> dict[str, float]:
    """The thesis's plausibility ratios (section 5.2): Θ2/Θ1, Θ3/Θ1 and Θ5/Θ4."""
    t = theta.as_array() if isinstance(theta, Theta) else np.asarray(theta)
    return {"t2/t1": float(t[1] / t[0]), "t3/t1": float(t[2] / t[0]), "t5/t4": float(t[4] / t[3])}


@dataclass(frozen=True)
class Selection:
    structure: str
    level: float
    theta: tuple[float, ...]
    #: per structure: RMS demand error of VD with its level-6000 Θ on the level-5000 run [counts]
    prediction_rms: dict[str, float]
    #: per structure: RMS free-run angle error of Eq 2-65 on the level-5000 run [deg] (reported)
    output_error_deg: dict[str, float]
    rule: str

    def as_dict(self) -> dict[str, object]:
        return {"structure": self.structure, "level": self.level, "theta": list(self.theta),
                "rule": self.rule, "prediction_rms_counts": self.prediction_rms,
                "output_error_deg": self.output_error_deg}


RULE = ("the level-{hi:g} estimate whose Θ, put into model VD, predicts the demands of the "
        "level-{lo:g} run with the smallest RMS error (cross-validated, through the FDC's model)")


def select(estimates: list[Estimate], runs: list[RunData]) -> Selection:
    """The selection rule of the module docstring. Estimates with a non-positive Θ are no
    candidates (Θ1..Θ5 are inertias and frictions)."""
    fit, held = runs[-1], runs[0]
    cands = [e for e in estimates if e.level == fit.spec.level and min(e.theta) > 0]
    if not cands:
        raise ValueError("no structure gave a positive Θ at the last level")
    pred = {e.structure: prediction_error(Theta(*e.theta), held) for e in cands}
    oe = dict(zip((e.structure for e in cands),
                  output_errors_deg([Theta(*e.theta) for e in cands], held)))
    best = min(cands, key=lambda e: pred[e.structure])
    return Selection(best.structure, best.level, best.theta, pred, oe,
                     RULE.format(hi=fit.spec.level, lo=held.spec.level))


@dataclass(frozen=True)
class Chapter5Config:
    runs: tuple[ExcitationSpec, ...] = RUNS
    experiment: ExperimentConfig = ExperimentConfig()
    tune_ij: bool = True  #: False: the IJ is designed from the selected Θ (8 Hz triple pole)


@dataclass
class Chapter5Result:
    rot_offsets: dict[int, int] = field(default_factory=dict)
    runs: list[RunData] = field(default_factory=list)
    identification: list[Estimate] = field(default_factory=list)
    selection: Selection | None = None
    stepwise: dict[str, np.ndarray] = field(default_factory=dict)  #: per structure (Fig 5.7)
    ij_coefficients: tuple[tuple[float, ...], ...] = ()
    ij_trials: list[ij_tuning.Trial] = field(default_factory=list)
    movements: list[MovementResult] = field(default_factory=list)
    phase_times_s: dict[str, float] = field(default_factory=dict)  #: virtual time at each phase end


async def run_chapter5(mst: Master, cfg: Chapter5Config | None = None,
                       progress: Progress | None = None) -> Chapter5Result:
    """The whole chapter-5 job on a started master whose axes are 1 and 2."""
    cfg = cfg if cfg is not None else Chapter5Config()
    say: Progress = progress if progress is not None else (lambda *_: None)
    res = Chapter5Result()
    ecfg = replace(cfg.experiment, theta=THETA_TABLE_3_3, ij_coefficients=None)
    exp = Experiment(mst, ecfg)
    mst.sync_phase_s = ecfg.sync_phase_s
    await exp.configure()
    say("commissioning", 0.0, {})
    res.rot_offsets = await exp.commission()
    await exp.move_home()
    res.phase_times_s["commissioning"] = mst.clock.now()

    # ---- identification (section 5.2)
    model = THETA_TABLE_3_3
    for n, spec in enumerate(cfg.runs):
        phase, margin, margins = choose_phase(model, spec, mst.period_s)
        if n > 0:
            await exp.move_home()
        label = f"identification, level {spec.level:g}"
        U, A, tripped = await excite(mst, exp.nodes, spec, phase, exp.mode, say, label)
        run = RunData(spec, phase, margin, mst.period_s, U, A, tripped,
                      float(stop_margin_deg(A)), margins)
        res.runs.append(run)
        ests = estimate_all(run)
        res.identification.extend(ests)
        ed = next(e for e in ests if e.structure == "ED")
        if min(ed.theta) > 0:
            model = Theta(*ed.theta)  # the next run's phase is chosen with it
        say(label, 1.0, {"estimate": ed.theta})
    await exp.move_home()
    sel = select(res.identification, res.runs)
    res.selection = sel
    for name in sorted({"ED", sel.structure}):
        res.stepwise[name] = stepwise(res.runs[-1], name)
    res.phase_times_s["identification"] = mst.clock.now()
    theta = Theta(*sel.theta)
    say("selected", 1.0, {"estimate": sel.theta, "structure": sel.structure})

    # ---- IJ tuning (section 5.3)
    #: a drive without the IJ tuning writes (0x2004) runs profile position on its own loop
    tunable = all(mst.axes[n].drive is None or mst.axes[n].drive.has("tuning")  # type: ignore[union-attr]
                  for n in exp.nodes)
    if cfg.tune_ij and tunable:
        coeffs, trials = await ij_tuning.tune(mst, exp.nodes, theta, exp.mode, say)
        res.ij_trials = trials
    else:
        coeffs = ij_tuning.hold_coefficients(theta)
    res.ij_coefficients = coeffs
    res.phase_times_s["ij_tuning"] = mst.clock.now()

    # ---- test movements (Table 5.5, Table 5.6)
    mcfg = replace(cfg.experiment, theta=theta, ij_coefficients=coeffs)
    exp = Experiment(mst, mcfg)
    await exp.configure()
    await exp.move_home()
    mvs = mcfg.movements
    for i, mv in enumerate(mvs):
        say(f"movement {mv.name}, IJ", i / (2 * len(mvs)), {})
        res.movements.append(await exp.run_ij(mv))
    for i, mv in enumerate(mvs):
        say(f"movement {mv.name}, FDC", (len(mvs) + i) / (2 * len(mvs)), {})
        res.movements.append(await exp.run_fdc(mv))
    res.phase_times_s["movements"] = mst.clock.now()
    say("done", 1.0, {})
    return res

