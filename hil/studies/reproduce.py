"""``study reproduce``: the thesis tables the studies cover, ours beside the thesis's.

:func:`compute` runs every study into :class:`Results`; :func:`hil.studies.report.build_report`
turns them into the text of ``reproduction.md`` (every statement computed from the numbers);
:func:`reproduce` does both and writes the document, its figures and optionally JSON.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hil.studies import noise_models
from hil.studies.identify import NOISE_BOUNDS_DEG, IdentifyConfig, identify, make_samples
from hil.studies.report import CASES, build_report
from hil.studies.track import TrackConfig, track
from master.control import ij_gains
from master.filters import differentiator_taps, frequency_response
from master.models import THETA_TABLE_3_3 as TRUE
from master.trajectories import MOTIONS

#: Samples of the integral forms MD-hN and ED-hN in the position-only study.
HORIZON = 20


@dataclass
class Results:
    """Everything the report states, ours only (the thesis's are in thesis_tables)."""

    seeds: int
    config: IdentifyConfig  #: the identification defaults
    pole: float
    horizon: int
    t3_4: dict[str, np.ndarray]  #: structure -> Θ on exact data (incl. PD)
    by_type: dict[str, dict[str, np.ndarray]]  #: excitation type -> structure -> Θ
    meas: dict[str, np.ndarray]  #: measurement noise: structure -> (seeds, 5)
    pos: dict[str, np.ndarray]  #: position only, level 30 %
    pos50: dict[str, np.ndarray]  #: position only, level 50 %
    savgol: dict[str, np.ndarray]  #: position only, Savitzky-Golay differentiator
    data_scale: dict[str, float]  #: largest one-sample |ΔW|, |ΔA| of the exact run; noise bounds
    ripple_1hz: float  #: |H(1 Hz)| / (2π · 1 Hz) - 1 of Eq 3-30 at 200 Hz
    noise_models: dict[str, dict[str, dict[str, np.ndarray]]]  #: model -> type -> structure -> (seeds, 5)
    gains: dict[int, tuple[float, float]]  #: Table 4.1 (Kp, Kv) per joint
    motions: dict[str, tuple[tuple[float, float], tuple[float, float], float]]  #: start, delta, T
    t4_2: dict[tuple[str, str, str], dict[str, object]]  #: (motion, trajectory, model) -> summary
    t4_3: dict[tuple[str, str], dict[str, float]]  #: (motion, trajectory) -> scheme -> tip [mm]
    t4_6: dict[tuple[str, str], tuple[float, float]]  #: (motion, trajectory) -> (under, over)

    def as_json(self) -> dict[str, object]:
        def conv(o: object) -> object:
            if isinstance(o, dict):
                return {"|".join(k) if isinstance(k, tuple) else str(k): conv(v) for k, v in o.items()}
            if isinstance(o, (np.ndarray, tuple, list)):
                return [conv(x) for x in o]
            if isinstance(o, np.generic):
                return o.item()
            return o
        return conv(asdict(self))  # type: ignore[return-value]


def _seeded(cfg: IdentifyConfig, seeds: int) -> dict[str, np.ndarray]:
    """Estimates per structure over seeds: array (seeds, 5)."""
    acc: dict[str, list[np.ndarray]] = {}
    for seed in range(seeds):
        res = identify(IdentifyConfig(**{**cfg.__dict__, "seed": seed}))
        for k, v in res.estimates.items():
            acc.setdefault(k, []).append(v.theta)
    return {k: np.array(v) for k, v in acc.items()}


def compute(seeds: int = 5) -> Results:
    """Run every study the report covers."""
    if seeds < 1:
        raise ValueError(f"seeds: need at least 1, got {seeds}")
    base_cfg = IdentifyConfig()
    base = identify(base_cfg)
    by_type = {t: {k: v.theta for k, v in identify(IdentifyConfig(excitation=t)).estimates.items()}
               for t in ("I", "II", "III", "IV")}
    s, _, _ = make_samples(base_cfg)
    assert s.W is not None
    data_scale = {"max_dW_rad_s": float(np.max(np.abs(np.diff(s.W, axis=0)))),
                  "max_dA_rad": float(np.max(np.abs(np.diff(s.A, axis=0)))),
                  "bound_A_rad": math.radians(NOISE_BOUNDS_DEG[0]),
                  "bound_W_rad_s": math.radians(NOISE_BOUNDS_DEG[1])}
    H1 = frequency_response(differentiator_taps(base_cfg.rate_hz), base_cfg.rate_hz, np.array([1.0]))
    pos_cfg = IdentifyConfig(noise="position", horizon=HORIZON)
    track_cache: dict[tuple[str, str, str, float], dict[str, object]] = {}

    def tr(mo: str, tj: str, sc: str, ps: float = 1.0) -> dict[str, object]:
        key = (mo, tj, sc, ps)
        if key not in track_cache:
            track_cache[key] = track(TrackConfig(motion=mo, trajectory=tj, scheme=sc,
                                                 param_scale=ps)).summary()
        return track_cache[key]

    def tip(mo: str, tj: str, sc: str, ps: float = 1.0) -> float:
        return float(tr(mo, tj, sc, ps)["max_tip_error_mm"])  # type: ignore[arg-type]

    return Results(
        seeds=seeds,
        config=base_cfg,
        pole=TrackConfig().pole, horizon=HORIZON,
        t3_4={k: v.theta for k, v in base.estimates.items()},
        by_type=by_type,
        meas=_seeded(IdentifyConfig(noise="measurement"), seeds),
        pos=_seeded(pos_cfg, seeds),
        pos50=_seeded(IdentifyConfig(**{**pos_cfg.__dict__, "levels": (0.5, 0.25)}), seeds),
        savgol=_seeded(IdentifyConfig(**{**pos_cfg.__dict__, "differentiator": "savgol"}), seeds),
        data_scale=data_scale,
        ripple_1hz=float(abs(H1[0]) / (2 * math.pi) - 1),
        noise_models={name: {t: noise_models.estimates(m, t, seeds) for t in ("I", "III")}
                      for name, m in noise_models.MODELS.items()},
        gains={1: ij_gains(TRUE.t1, TRUE.t4, 0.005), 2: ij_gains(TRUE.t3, TRUE.t5, 0.005)},
        motions={k: (m.start_deg, m.delta_deg, m.duration_s) for k, m in MOTIONS.items()},
        t4_2={(mo, tj, model): tr(mo, tj, "open-" + model.lower())
              for mo, tj in CASES for model in ("SC", "GD", "VD", "PD")},
        t4_3={(mo, tj): {sc: tip(mo, tj, sc) for sc in ("ij", "ff", "fdc-vd", "fdc-pd")}
              for mo, tj in CASES},
        t4_6={(mo, tj): (tip(mo, tj, "fdc-vd", 0.5), tip(mo, tj, "fdc-vd", 1.5)) for mo, tj in CASES},
    )


def reproduce(seeds: int = 5, out_dir: str | Path | None = None, json_path: str | None = None,
              figures: bool = True, progress: Callable[[str], None] | None = None) -> str:
    """Compute, build the report and write ``out_dir/reproduction.md`` (+ figures/);
    ``progress(step)`` is told each step as it starts."""
    tell = progress if progress is not None else (lambda step: None)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)  # before the run: a bad folder fails at once
    tell(f"computing the tables ({seeds} seeds)")
    results = compute(seeds)
    text = build_report(results)
    if out is not None:
        if figures:
            tell("drawing the figures")
            from hil.studies.figures import write_all

            names = write_all(out / "figures")
            text += "\n".join(["## Figures", ""] + [f"![{n}](figures/{n})" for n in names] + [""])
        (out / "reproduction.md").write_text(text)
    if json_path:
        Path(json_path).write_text(json.dumps(results.as_json(), indent=2))
    return text
