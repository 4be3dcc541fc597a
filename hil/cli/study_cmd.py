"""``study``: the simulation studies of chapters 3 and 4 (identify, track, reproduce)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from hil.studies.identify import IdentifyConfig, identify
from hil.studies.track import SCHEMES, TrackConfig, track


def _pair(name: str, text: str) -> tuple[float, float]:
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"{name}: expected one or two numbers like 0.30,0.15, got {text!r}") from None
    if len(parts) == 1:
        return parts[0], parts[0]
    if len(parts) != 2:
        raise ValueError(f"{name}: expected one or two numbers like 0.30,0.15, got {text!r}")
    return parts[0], parts[1]


def register(sub: Any) -> None:
    p = sub.add_parser("study", help="simulation studies of chapters 3 and 4")
    ss = p.add_subparsers(dest="study", required=True, metavar="STUDY")

    i = ss.add_parser("identify", help="identify Θ with the six structures (chapter 3)")
    i.add_argument("--excitation", default="I", help="I, II, III or IV (default I)")
    i.add_argument("--level", default="0.30,0.15", help="fractions of 30720, per joint (default 0.30,0.15)")
    i.add_argument("--freq", default="1", help="excitation frequency [Hz], per joint (default 1)")
    i.add_argument("--phase", default="0", help="phase [fraction of a period], per joint (default 0)")
    i.add_argument("--rate", type=float, default=200.0, help="sampling rate [Hz] (default 200)")
    i.add_argument("--samples", type=int, default=1000, help="number of samples (default 1000)")
    i.add_argument("--noise", default="none", help="none, measurement or position (default none)")
    i.add_argument("--posture", default="A", help="initial posture of Table 3.13: A, B or C (default A)")
    i.add_argument("--differentiator", default="kaiser",
                   help="for --noise position: kaiser (Eq 3-30) or savgol (default kaiser)")
    i.add_argument("--horizon", type=int, default=1,
                   help="also fit MD and ED over this many samples (integral form; default 1: off)")
    i.add_argument("--seed", type=int, default=0)
    i.add_argument("--json", dest="json_path", default=None)
    i.add_argument("--stepwise", action="store_true",
                   help="also write the RLS estimate after every sample (Figs 3.1, 3.3, 3.8)")
    i.set_defaults(func=run_identify)

    t = ss.add_parser("track", help="track a test motion with one control scheme (chapter 4)")
    t.add_argument("--motion", default="II", help="I or II (default II)")
    t.add_argument("--trajectory", default="splined", help="cubic or splined (default splined)")
    t.add_argument("--scheme", default="fdc-vd", help=", ".join(SCHEMES) + " (default fdc-vd)")
    t.add_argument("--rate", type=float, default=200.0, help="control rate [Hz] (default 200)")
    t.add_argument("--param-scale", type=float, default=1.0,
                   help="multiplies every parameter the controller uses (default 1)")
    t.add_argument("--pole", type=float, default=0.778, help="closed-loop pole (default 0.778)")
    t.add_argument("--json", dest="json_path", default=None)
    t.set_defaults(func=run_track)

    r = ss.add_parser("reproduce", help="run the thesis tables the studies cover; write the document")
    r.add_argument("--json", dest="json_path", default=None)
    r.add_argument("--doc", default="docs/reproduction.md", help="where to write the comparison")
    r.add_argument("--seeds", type=int, default=5, help="seeds for the noisy cases (default 5)")
    r.set_defaults(func=run_reproduce)


def run_identify(args: argparse.Namespace) -> int:
    cfg = IdentifyConfig(
        excitation=args.excitation, levels=_pair("--level", args.level),
        freqs=_pair("--freq", args.freq), phases=_pair("--phase", args.phase), rate_hz=args.rate,
        samples=args.samples, noise=args.noise, posture=args.posture, seed=args.seed,
        differentiator=args.differentiator, horizon=args.horizon)
    from master.excitation import TYPES

    if cfg.excitation not in TYPES:
        raise ValueError(f"--excitation: got {cfg.excitation!r}; accepted: {', '.join(TYPES)}")
    res = identify(cfg)
    true = cfg.theta.as_array()
    print(f"{'':8}" + "".join(f"{'Θ' + str(i + 1):>12}" for i in range(5)))
    print(f"{'true':8}" + "".join(f"{v:12.2f}" for v in true))
    for name, est in res.estimates.items():
        print(f"{name:8}" + "".join(f"{v:12.2f}" for v in est.theta))
        print(f"{'  ±95%':8}" + "".join(f"{v:12.2f}" for v in est.ci95))
    if args.json_path:
        doc = res.as_dict()
        if args.stepwise:
            doc["stepwise"] = {k: v.tolist() for k, v in res.stepwise.items()}
        with open(args.json_path, "w") as f:
            json.dump(doc, f, indent=2)
    return 0


def run_track(args: argparse.Namespace) -> int:
    cfg = TrackConfig(motion=args.motion, trajectory=args.trajectory, scheme=args.scheme,
                      rate_hz=args.rate, param_scale=args.param_scale, pole=args.pole)
    s = track(cfg).summary()
    print(f"motion {cfg.motion}, {cfg.trajectory}, {cfg.scheme} at {cfg.rate_hz:g} Hz, "
          f"parameters x{cfg.param_scale:g}")
    print(f"  max tip error        {s['max_tip_error_mm']:.4f} mm")
    je, ve = s["max_joint_error_deg"], s["max_joint_velocity_error_deg_s"]
    print(f"  max joint error      {je[0]:+.4f} {je[1]:+.4f} deg")  # type: ignore[index]
    print(f"  max velocity error   {ve[0]:+.4f} {ve[1]:+.4f} deg/s")  # type: ignore[index]
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump(s, f, indent=2)
    return 0


def run_reproduce(args: argparse.Namespace) -> int:
    from hil.studies.reproduce import reproduce

    doc = reproduce(seeds=args.seeds, doc_path=args.doc, json_path=args.json_path)
    print(doc)
    return 0
