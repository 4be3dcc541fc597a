"""``run``: rig and master. The default job is chapter 5 over CAN: commission, identify the arm from
resolver positions (Tables 5.3, 5.4), tune the IJ, then Table 5.5 with IJ and FDC (Table 5.6), with a
report in ``--out`` (``hil/report``). ``--job movements`` is the shorter job (commission, then the
movements, on the design data's Θ), which is what a rig in another process runs by default.

The rig is in this process (lockstep by default, ``--realtime`` paced to the wall clock), or in
another one (``--external-rig``: ``python -m hil rig``, or real boards), in real time (optionally
slowed by ``--time-scale``) or in lockstep (``--lockstep``, through time grants on the bus).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can

from hil.atomic import atomic_file, check_new_dir, finished_or_removed, partial_path, staged_dir
from hil.cli.commands import help_of
from hil.cli.common import (
    add_bus_args,
    add_debug,
    add_rig_args,
    add_time_scale,
    add_view_args,
    log_file,
    session_bus_options,
)
from hil.cli.validate import bounded_float, bounded_int, output_dir, output_file, refuse_given
from hil.physical import ROBOTS, RigParams
from hil.report.status import StatusLine
from hil.rig import Rig
from hil.session import SessionConfig, chain, run_session
from master import drives
from master.experiment import Experiment, ExperimentConfig, MovementResult
from master.master import Master
from master.rtstats import RtStats
from master.trajectories import MOVEMENTS
from protocol.timing import FEEDBACK_WINDOW_US

if TYPE_CHECKING:
    from master.chapter5 import Chapter5Config

FDC_CHOICES = ("pd", "vd")
JOBS = ("chapter5", "movements")
PROFILES = ("icddr", "generic")
#: ``--rate`` range [Hz]. 0x1006 takes 1000..1000000 us (1 Hz..1 kHz), but the cycle must hold the
#: feedback window (1 ms) plus the axis's application of the DEMAND (up to 1.8 ms after SYNC), so
#: at most 500 Hz; below 10 Hz a 1 s movement has under 10 samples and the FDC loop designed for
#: chapter 5's 100 Hz (poles at z = 0.6) no longer tracks (the IJ errors jump too).
RATE_RANGE_HZ = (10.0, 500.0)
#: ``--feedback-window`` range [ms]: above the axes' answer (0.42 ms + 0.125 ms receive latency).
WINDOW_RANGE_MS = (0.6, 50.0)
_NAMES = tuple(mv.name for mv in MOVEMENTS)


def _movements(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    bad = [n for n in names if n not in _NAMES]
    if bad or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"must be distinct names from {', '.join(_NAMES)} separated by commas, got {text!r}")
    return tuple(n for n in _NAMES if n in names)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "run", help=help_of("run"),
        description="Commission both axes, then drive the Table 5.5 movements with the axis-local "
        "IJ controller and with full dynamic compensation in the master; print Table 5.6. The rig "
        "runs in this process (lockstep, or --realtime), or elsewhere (--external-rig: `python -m "
        "hil rig`, or real boards).")
    add_bus_args(p)
    add_rig_args(p)
    p.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="write the results (and the real-time measurements) as JSON to FILE "
                   "(default none)")
    p.add_argument("--log", dest="log_path", type=log_file, default=None, metavar="FILE",
                   help="write the CAN traffic (.log candump, .asc, .blf), embedded rig only "
                   "(default none)")
    p.add_argument("--realtime", action="store_true",
                   help="embedded rig paced to the wall clock (default: lockstep)")
    p.add_argument("--external-rig", action="store_true",
                   help="no rig here: face `python -m hil rig` (or real boards) on the bus, in real "
                   "time (default off)")
    p.add_argument("--lockstep", action="store_true",
                   help="with --external-rig: lockstep with `python -m hil rig --lockstep` through "
                   "time grants on the bus (default off: real time)")
    add_time_scale(p)
    p.add_argument("--fdc", default="pd", choices=FDC_CHOICES, help="FDC model (default pd)")
    lo, hi = RATE_RANGE_HZ
    p.add_argument("--rate", type=bounded_float(lo, hi, "Hz"), default=100.0,
                   help=f"master SYNC rate [Hz], in [{lo:g}, {hi:g}] (default 100, chapter 5's)")
    wlo, whi = WINDOW_RANGE_MS
    p.add_argument("--feedback-window", type=bounded_float(wlo, whi, "ms"),
                   default=None, metavar="MS",
                   help=f"how long the master waits after SYNC for the FEEDBACKs [ms], in "
                   f"[{wlo:g}, {whi:g}] and at most half the period (default: the description's "
                   f"feedback_window_ms; {FEEDBACK_WINDOW_US / 1000:g} for the icddr, SPEC.md)")
    p.add_argument("--movements", type=_movements, default=None, metavar="LIST",
                   help=f"movements job: the Table 5.5 movements to run, from {','.join(_NAMES)} "
                   "(default all)")
    p.add_argument("--repeat", type=bounded_int(1, 100), default=None,
                   help="movements job: run the movements this many times, in [1, 100] (default "
                   "1; 3 makes a 71 s real-time run)")
    p.add_argument("--job", choices=JOBS, default=None,
                   help="chapter5: identify, tune, then the movements, with a report (default with "
                   "the rig in this process); movements: commission, then the movements on the "
                   "design data's Θ (default with --external-rig)")
    p.add_argument("--robot", choices=tuple(ROBOTS), default="as-built",
                   help="the emulated robot in this process: as-built (chapter 5's, default) or "
                   "design (Table 3.3)")
    p.add_argument("--out", type=output_dir, default=None,
                   help="chapter5 job: a new folder for results.json, report.md, figures and CAN "
                   "logs, written whole at the end of the run (default runs/<UTC timestamp>/)")
    p.add_argument("--force", action="store_true",
                   help="with --out: replace an existing folder, once this run completes "
                   "(default off: an existing --out is refused)")
    p.add_argument("--quiet", action="store_true", help="no status line (default: one on a terminal)")
    p.add_argument("--profile", choices=PROFILES, default="icddr",
                   help="the emulated drive profile: icddr (SPEC.md's axis, default) or generic (a "
                   "CiA 402 drive as vendors ship them); the master uses protocol/buses/"
                   "PROFILE.toml unless --drives is given")
    p.add_argument("--drives", default=None, metavar="FILE",
                   help="the bus description (TOML, SPEC.md \"Driving other drives\") the master "
                   "starts the drives from (default protocol/buses/PROFILE.toml)")
    p.add_argument("--scenario", default=None, metavar="PATH",
                   help="run a fault scenario (hil/scenarios/*.toml) instead; exit 0 only if its "
                   "expected outcome holds (default none)")
    p.add_argument("--view", action="store_true",
                   help="serve the live web view of the run (`hil view`) while it runs, and after "
                   "it until Ctrl-C; embedded rig only (default off)")
    add_view_args(p)
    add_debug(p)
    # --seed: 0 unless given; with --scenario, the scenario file's unless given
    p.set_defaults(func=run, parser=p, seed=None)


def finish_defaults(args: argparse.Namespace) -> None:
    """What ``run`` fills in after parsing, outside a scenario: the seed (0; a scenario file names
    its own), the cross-option checks and the drive description's defaults (``_check``)."""
    if args.seed is None:
        args.seed = 0
    _check(args)


def _check(args: argparse.Namespace) -> None:
    """Cross-option checks, as usage errors (exit code 2)."""
    err = args.parser.error
    if args.lockstep and not args.external_rig:
        err("argument --lockstep: only with --external-rig (the embedded rig is in lockstep "
            "unless --realtime)")
    if args.realtime and args.external_rig:
        err("argument --realtime: not with --external-rig (which is real time unless --lockstep)")
    if args.time_scale != 1.0 and not (args.external_rig and not args.lockstep):
        err("argument --time-scale: only with --external-rig in real time (without --lockstep)")
    if args.log_path is not None and args.external_rig:
        err("argument --log: only with the embedded rig (give it to `hil rig`, or use candump)")
    if args.external_rig and args.job == "chapter5":
        err("argument --job: chapter5 needs the rig in this process (its report holds the rig's "
            "truth); with --external-rig use --job movements")
    args.bus = drives.load(args.drives or drives.builtin(args.profile))
    if args.feedback_window is None:
        args.feedback_window = args.bus.feedback_window_s * 1000.0
    if args.view and args.external_rig:
        err("argument --view: only with the rig in this process (give `hil rig` the --view)")
    if args.feedback_window > 500.0 / args.rate:
        err(f"argument --feedback-window: must be at most half the period ({500.0 / args.rate:g} "
            f"ms at {args.rate:g} Hz), got {args.feedback_window:g}")


#: options that --scenario does not use (the scenario file names its own job, robot and rate)
NOT_WITH_SCENARIO = ("--rate", "--robot", "--out", "--force", "--job", "--movements", "--repeat",
                     "--fdc", "--feedback-window", "--realtime", "--external-rig", "--lockstep",
                     "--time-scale", "--noise-bits", "--inductance", "--profile", "--drives")


def _check_job(args: argparse.Namespace, job: str) -> None:
    """Options the job would ignore, and the output folder, before the work starts."""
    if args.scenario is not None:
        refuse_given(args, args.parser, NOT_WITH_SCENARIO,
                     "not with --scenario (the scenario file names its own job, robot and rate)")
        if args.interface != "virtual" or args.channel is not None or args.bus_options:
            args.parser.error("argument --interface: not with --scenario (a scenario runs on the "
                              "in-process bus model, hil/canbus)")
        return
    if job == "chapter5":
        refuse_given(args, args.parser, ("--movements", "--repeat"),
                     "only with --job movements (the chapter5 job runs all four movements once)")
        check_new_dir(chapter5_out(args), args.force, "--out")
    else:
        refuse_given(args, args.parser, ("--out", "--force"),
                     "only with the chapter5 job (--job movements writes --json and --log)")


def chapter5_out(args: argparse.Namespace) -> Path:
    """The chapter-5 job's folder: ``--out``, else ``runs/<UTC timestamp>/`` (fixed once)."""
    if args.out is None:
        args.out = Path("runs") / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    out: Path = args.out
    return out


def run(args: argparse.Namespace) -> int:
    job = args.job or ("movements" if args.external_rig else "chapter5")
    _check_job(args, job)
    if args.scenario is not None:
        if args.view:
            args.parser.error("argument --view: not with --scenario")
        from hil.cli.scenarios_cmd import run_one
        return run_one(args.scenario, args.log_path, args.json_path, seed=args.seed)
    finish_defaults(args)
    params = robot_params(args)
    run_job = run_chapter5 if job == "chapter5" else run_movements
    if not args.view:
        args.tap = None
        return run_job(args, params)
    from hil.view.live import serving
    from hil.view.sampler import sleep_until_interrupted
    with serving(f"hil run --job {job} --robot {args.robot} --seed {args.seed}", args.view_host,
                 args.view_port, rate_hz=args.view_rate) as view:
        args.tap = view.tap
        code = run_job(args, params)
        view.finish()
        print(f"view: run finished; still serving {view.url} (Ctrl-C stops)", file=sys.stderr,
              flush=True)
        try:
            sleep_until_interrupted()
        except KeyboardInterrupt:
            print("view: stopped", file=sys.stderr)
        return code


def robot_params(args: argparse.Namespace) -> RigParams:
    """The robot the options name (``--robot``, ``--noise-bits``, ``--inductance``)."""
    base = ROBOTS[args.robot]()
    return dataclasses.replace(base, resolver_noise_bits=args.noise_bits,
                               inductance=base.inductance or args.inductance)


def chapter5_config(args: argparse.Namespace, params: RigParams,
                    log_path: str) -> tuple[SessionConfig, Chapter5Config]:
    """The chapter-5 job's session and configuration for these options (``hil bench`` times the
    same job: ``realtime_factor_main``)."""
    from master.chapter5 import Chapter5Config

    cfg = SessionConfig(interface=args.interface, channel=args.channel, seed=args.seed,
                        realtime=args.realtime, period_s=1.0 / args.rate, log_path=log_path,
                        params=params, feedback_window_s=args.feedback_window / 1000.0,
                        # hil bench's options have no profile, description or view: the defaults
                        profile=getattr(args, "profile", "icddr"), drives=getattr(args, "bus", None),
                        tap=getattr(args, "tap", None), **session_bus_options(args))
    return cfg, Chapter5Config(experiment=ExperimentConfig(fdc=args.fdc))


def run_chapter5(args: argparse.Namespace, params: RigParams) -> int:
    """The chapter-5 job in this process, with its report."""
    # here, not at the top: the report and the identification (SciPy's statistics) cost a
    # second to import, which the movements job (a master in the CI's VM) need not pay
    from hil.chapter5_session import run_chapter5_session
    from hil.report import output, results

    rate = args.rate
    out_dir = chapter5_out(args)
    started = datetime.now()
    # the run writes into a hidden folder beside --out, moved into place whole at the end
    # (hil.atomic): killed or failed at any point, --out is as it was, or absent
    with staged_dir(out_dir, args.force) as tmp:
        log_path = str(tmp / output.LOG_NAME)  # candump in the folder, copied to --log after
        cfg, ch5 = chapter5_config(args, params, log_path)
        # every frame the log gets, kept: the ASC copy and --log are written from them, not
        # from the candump log read back
        frames: list[can.Message] = []
        cfg = dataclasses.replace(cfg, tap=chain(cfg.tap, frames.append))
        status = StatusLine(sys.stderr, enabled=not args.quiet)
        outcome = run_chapter5_session(cfg, ch5, status)
        meta = {"robot": args.robot, "seed": args.seed, "fdc_model": args.fdc, "rate_hz": rate,
                "fdc_pole": ch5.experiment.fdc_pole}
        status.update(f"writing {out_dir}", 1.0, outcome.virtual_s, outcome.frames, force=True)
        doc = output.write(tmp, outcome, meta, started, frames)
        status.finish()
    if args.log_path:
        output.write_log(frames, Path(args.log_path), started)
    if args.json_path:
        with atomic_file(args.json_path) as part:
            results.write(part, doc)
    print_table(outcome.result.movements)
    sel = outcome.result.selection
    if sel is not None:
        print(f"\nselected {sel.structure} (level {sel.level:g}): Θ = "
              + ", ".join(f"{v:.1f}" for v in sel.theta))
    if outcome.true_theta is not None:
        print("rig's true Θ:            " + ", ".join(f"{v:.1f}" for v in outcome.true_theta)
              + f"; hard-stop contacts: {outcome.hard_stop_contacts}")
    v, w = outcome.virtual_s, outcome.wall_s
    print(f"{v:.1f} s of robot time in {w:.1f} s ({v / w:.1f}x real time); report: "
          f"{out_dir / 'report.md'}")
    return 0


#: said on stderr by ``--job movements`` on the as-built robot in this process
AS_BUILT_NOTE = ("note: --job movements drives the as-built robot (Θ1..Θ3 about twice the design "
                 "data's) with the design data's Θ, so FDC's tip errors are tens of mm; "
                 "--robot design matches the model, the chapter5 job identifies it")


def run_movements(args: argparse.Namespace, params: RigParams) -> int:
    """Commission, then the Table 5.5 movements with IJ and FDC on the design data's Θ."""
    rate = args.rate
    log_part = Path(args.log_path) if args.log_path else None
    cfg = SessionConfig(interface=args.interface, channel=args.channel, seed=args.seed,
                        realtime=args.realtime, period_s=1.0 / rate,
                        log_path=str(partial_path(log_part)) if log_part else None,
                        external_rig=args.external_rig, lockstep=args.lockstep,
                        time_scale=args.time_scale, params=params,
                        feedback_window_s=args.feedback_window / 1000.0,
                        profile=args.profile, drives=args.bus, tap=args.tap,
                        **session_bus_options(args))
    if not args.external_rig and args.robot == "as-built":
        print(AS_BUILT_NOTE, file=sys.stderr)
    names = args.movements or _NAMES
    movements = tuple(mv for mv in MOVEMENTS if mv.name in names) * (args.repeat or 1)
    exp_cfg = ExperimentConfig(fdc=args.fdc, movements=movements)
    wall0 = time.perf_counter()
    held: dict[str, Master] = {}

    status = StatusLine(sys.stderr, enabled=not args.quiet)

    async def job(mst: Master, rig: Rig | None) -> tuple[list[MovementResult], float]:
        results = await Experiment(mst, exp_cfg).run_all(
            progress=lambda k, n: status.update(
                "commissioning" if k == 0 else f"movement {min(k, n - 1)}/{n - 1}", k / n,
                mst.clock.now(), None, force=True))
        return results, mst.clock.now()

    try:
        with finished_or_removed(log_part):  # the log is complete at --log, or absent
            results, virtual_s = run_session(cfg, job, started=lambda mst: held.update(m=mst))
    finally:
        status.finish()
        rt = _rt_stats(held.get("m"))
        if rt is not None:
            print(rt.describe("master"), file=sys.stderr)
    wall = time.perf_counter() - wall0
    print_table(results)
    print(f"\n{virtual_s:.1f} s of robot time in {wall:.1f} s ({virtual_s / wall:.1f}x real time)")
    if args.json_path:
        doc: dict[str, Any] = {"seed": args.seed, "fdc_model": args.fdc, "rate_hz": rate,
                               "virtual_time_s": virtual_s,
                               "movements": [r.summary() for r in results]}
        if rt is not None:
            doc.update(rt.summary("rt_"))
        with atomic_file(args.json_path) as part:
            part.write_text(json.dumps(doc, indent=2))
    return 0


def _rt_stats(mst: Master | None) -> RtStats | None:
    """The master's measurements, with the embedded rig's (lag, missed deadlines) merged in."""
    if mst is None or mst.rt is None:
        return None
    rt = mst.rt
    rig_stats = getattr(mst.clock, "stats", None)
    if isinstance(rig_stats, RtStats):
        rt = RtStats(missed_deadlines=rt.missed_deadlines + rig_stats.missed_deadlines,
                     missed_host=rt.missed_host + rig_stats.missed_host,
                     missed_work=rt.missed_work + rig_stats.missed_work,
                     latency_s=rt.latency_s, jitter_s=rt.jitter_s, lag_s=rt.lag_s + rig_stats.lag_s,
                     max_lag_s=max(rt.max_lag_s, rig_stats.max_lag_s))
    return rt


def print_table(results: list[MovementResult]) -> None:
    """A table like Table 5.6; with repetitions, one row per movement and repetition, numbered."""
    reps: dict[tuple[str, str], list[MovementResult]] = {}
    for r in results:
        reps.setdefault((r.name, r.scheme.split("-")[0]), []).append(r)
    print("Test       Max joint angle error [deg]          Max tip error [mm]")
    print("movement   FDC j1   FDC j2    IJ j1    IJ j2       FDC       IJ")
    for name in sorted({r.name for r in results}, key=["I", "II", "III", "IV"].index):
        fs, is_ = reps.get((name, "fdc"), []), reps.get((name, "ij"), [])
        for k, (f, i) in enumerate(zip(fs, is_)):
            label = name if len(fs) == 1 else f"{name} ({k + 1})"
            print(f"{label:<8} {f.max_joint_error_deg[0]:8.2f} {f.max_joint_error_deg[1]:8.2f} "
                  f"{i.max_joint_error_deg[0]:8.2f} {i.max_joint_error_deg[1]:8.2f} "
                  f"{f.max_tip_error_mm:9.2f} {i.max_tip_error_mm:8.2f}")
