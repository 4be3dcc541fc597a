"""``study``: the simulation studies of chapters 3 and 4 (identify, track, reproduce)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from hil.cli.commands import help_of
from hil.cli.validate import (
    OneLineErrorParser,
    bounded_float,
    bounded_int,
    float_pair,
    output_dir,
    output_file,
)
from hil.studies.identify import DIFFERENTIATORS, NOISES, POSTURES, IdentifyConfig, identify
from hil.studies.track import SCHEMES, TrackConfig, track
from master.excitation import TYPES
from master.trajectories import MOTIONS

_FMT = argparse.ArgumentDefaultsHelpFormatter
#: Where ``study reproduce`` writes by default: the docs/ folder of this source checkout.
_CHECKOUT = Path(__file__).resolve().parents[2]
DEFAULT_OUT = _CHECKOUT / "docs" if (_CHECKOUT / "pyproject.toml").is_file() else None


def register(sub: Any) -> None:
    p = sub.add_parser("study", help=help_of("study"),
                       description="Simulation studies of the thesis's chapters 3 (identification) "
                       "and 4 (control), on the continuous model Eq 2-65 with the Table 3.3 Θ.")
    ss = p.add_subparsers(dest="study", required=True, metavar="STUDY",
                          parser_class=OneLineErrorParser)

    i = ss.add_parser(
        "identify", help="identify Θ with the six structures (chapter 3)", formatter_class=_FMT,
        description="Excite the simulated arm, sample it (optionally with noise), and estimate "
        "Θ1..Θ5 with every identifier structure (MD, ED, SC, GD, VD, PD) by batch least squares "
        "with 95 % intervals. Prints the estimates; --json writes them with diagnostics.")
    i.add_argument("--excitation", default="I", choices=TYPES,
                   help="excitation type: I square, II sine, III pulse train, IV staircase")
    i.add_argument("--level", type=float_pair(0, 1, lo_open=True), default="0.30,0.15",
                   help="input level per joint, fractions of 30720 counts, in (0, 1]")
    i.add_argument("--freq", type=float_pair(0, 100, "Hz", lo_open=True), default="1",
                   help="excitation frequency per joint [Hz], in (0, 100] and at most half "
                   "the rate")
    i.add_argument("--phase", type=float_pair(-1, 1), default="0",
                   help="phase per joint [fraction of a period], in [-1, 1]")
    i.add_argument("--rate", type=bounded_float(10, 1000, "Hz"), default=200.0,
                   help="sampling rate [Hz], in [10, 1000]")
    i.add_argument("--samples", type=bounded_int(50, 100_000), default=1000,
                   help="number of samples, in [50, 100000]; they must span one excitation period")
    i.add_argument("--noise", default="none", choices=NOISES,
                   help="none: exact states; measurement: Table 3.10 noise on position, velocity "
                   "and acceleration; position: noisy positions only, differentiated")
    i.add_argument("--posture", default="A", choices=tuple(POSTURES),
                   help="initial posture of Table 3.13")
    i.add_argument("--differentiator", default="kaiser", choices=DIFFERENTIATORS,
                   help="for --noise position: kaiser (Eq 3-30) or savgol (Savitzky-Golay)")
    i.add_argument("--horizon", type=bounded_int(1, 1000, "samples"), default=1,
                   help="also fit MD and ED over this many samples (integral form), in [1, 1000] "
                   "and below the samples minus 5; 1 = off")
    i.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=0,
                   help="seed of the noise generator")
    i.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="also write the results as JSON to FILE")
    i.add_argument("--stepwise", action="store_true",
                   help="with --json: also write the RLS estimate after every sample "
                   "(Figs 3.1, 3.3, 3.8)")
    i.set_defaults(func=run_identify, parser=i)

    t = ss.add_parser(
        "track", help="track a test motion with one control scheme (chapter 4)",
        formatter_class=_FMT,
        description="Drive the simulated arm along motion I or II with one control scheme and "
        "print the largest tip, joint and velocity errors over the motion and 0.1 s after it.")
    t.add_argument("--motion", default="II", choices=tuple(MOTIONS), help="test motion")
    t.add_argument("--trajectory", default="splined", choices=("cubic", "splined"),
                   help="desired trajectory: cubic or splined cubic (Eqs 4-2 to 4-6)")
    t.add_argument("--scheme", default="fdc-vd", choices=SCHEMES, help="control scheme")
    t.add_argument("--rate", type=bounded_float(20, 1000, "Hz"), default=200.0,
                   help="control rate [Hz], in [20, 1000]")
    t.add_argument("--param-scale", type=bounded_float(0.1, 3), default=1.0,
                   help="multiplies every parameter the controller uses, in [0.1, 3] (the "
                   "thesis uses 0.5 and 1.5)")
    t.add_argument("--pole", type=bounded_float(0, 1, hi_open=True), default=0.778,
                   help="closed-loop double pole, in [0, 1)")
    t.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="also write the summary as JSON to FILE")
    t.set_defaults(func=run_track, parser=t)

    r = ss.add_parser(
        "reproduce", help="run the thesis tables the studies cover; write the document",
        formatter_class=_FMT,
        description="Run every study behind the thesis's simulation tables (3.4 to 3.19, 4.1 "
        "to 4.9), and write OUT/reproduction.md (ours beside the thesis's, every statement "
        "computed from the numbers) and its figures in OUT/figures/. Takes a few minutes.")
    r.add_argument("--out", type=output_dir, default=DEFAULT_OUT, metavar="DIR",
                   help="folder for reproduction.md and figures/; the default is this source "
                   "checkout's docs/ (required when not run from a checkout)")
    r.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="also write every number as JSON to FILE")
    r.add_argument("--seeds", type=bounded_int(1, 100), default=5,
                   help="noise seeds for the noisy cases, in [1, 100]")
    r.add_argument("--no-figures", dest="figures", action="store_false",
                   default=argparse.SUPPRESS, help="do not draw the figures")
    r.set_defaults(func=run_reproduce, parser=r)


def _checked(args: argparse.Namespace, cfg: IdentifyConfig | TrackConfig) -> None:
    """Cross-option checks end as usage errors too (exit code 2)."""
    try:
        cfg.validate()
    except ValueError as exc:
        args.parser.error(str(exc))


def run_identify(args: argparse.Namespace) -> int:
    cfg = IdentifyConfig(
        excitation=args.excitation, levels=args.level, freqs=args.freq, phases=args.phase,
        rate_hz=args.rate, samples=args.samples, noise=args.noise, posture=args.posture,
        seed=args.seed, differentiator=args.differentiator, horizon=args.horizon)
    _checked(args, cfg)
    if args.stepwise and not args.json_path:
        args.parser.error("argument --stepwise: only with --json (the estimates after every "
                          "sample are written there)")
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
    _checked(args, cfg)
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

    if args.out is None:
        args.parser.error("argument --out: not run from a source checkout; give --out DIR")
    try:
        Path(args.out).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        args.parser.error(f"argument --out: cannot create {str(args.out)!r}: {exc.strerror}")
    from hil.report.status import StatusLine

    status = StatusLine(sys.stderr)
    try:
        doc = reproduce(seeds=args.seeds, out_dir=args.out, json_path=args.json_path,
                        figures=getattr(args, "figures", True),
                        progress=lambda step: status.show(f"study reproduce: {step}", force=True))
    finally:
        status.finish()
    print(doc)
    return 0
