"""``campaign``: a grid of seeded runs (scenarios x seeds x overrides) -> one table, one row per run."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, TextIO

from hil.atomic import atomic_file
from hil.campaign import (
    MAX_RUNS_UNCONFIRMED,
    RUN_ESTIMATE_S,
    Row,
    count_runs,
    estimate_s,
    grid,
    parse_seeds,
    parse_set,
    read_rows,
    row_line,
    rows_path,
    run_campaign,
    seed_count,
    spec_of,
    table,
)
from hil.cli.commands import help_of
from hil.cli.common import add_debug
from hil.cli.validate import bounded_int, output_file


def register(sub: Any) -> None:
    p = sub.add_parser("campaign", help=help_of("campaign"),
                       description="Run scenarios x seeds x parameter overrides, each run independent "
                       "and seeded, on a local process pool or a Dask cluster, and write one table "
                       "of results (one row per run, the same however it was scheduled).")
    p.add_argument("--seeds", default="0-7", help="seeds, e.g. 0-7 or 1,4,9 (default 0-7)")
    p.add_argument("--scenario", action="append", default=[], metavar="FILE",
                   help="a scenario file (repeatable; default: the default experiment)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1,V2",
                   help="a parameter and its values (repeatable): noise_bits, inductance, as_built, "
                        "rate, fdc, arm.FIELD, motor.FIELD (factors) (default none)")
    p.add_argument("--workers", type=bounded_int(1, 1024), default=None,
                   help="local worker processes, in [1, 1024] (default: every core; 1 = in this "
                   "process)")
    p.add_argument("--dask", dest="dask_address", default=None, metavar="ADDRESS",
                   help="run on the Dask scheduler at ADDRESS (pip install 'icddr-hil[cluster]'; "
                   "default: a local process pool)")
    p.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="write the table as JSON to FILE, and each row as its run ends to "
                   "FILE's .rows.jsonl beside it (default none)")
    p.add_argument("--resume", action="store_true",
                   help="with --json: keep the rows already in its .rows.jsonl and run only the "
                   "missing ones (default off)")
    p.add_argument("--force", action="store_true",
                   help="with --json: start over, replacing an earlier campaign's rows (default "
                   "off: they are refused, to be kept or resumed)")
    p.add_argument("--confirm-large", action="store_true",
                   help=f"allow more than {MAX_RUNS_UNCONFIRMED} runs (default off)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (default: one on stderr, on a terminal)")
    add_debug(p)
    p.set_defaults(func=run, parser=p)


class _Bar:
    """The progress bar: one line on stderr (a terminal only), redrawn in place, cleared before each
    row is printed and when the campaign ends or is interrupted (what follows starts on a clean
    line)."""

    def __init__(self, stream: TextIO, enabled: bool) -> None:
        isatty = getattr(stream, "isatty", None)
        self.stream, self.enabled, self.drawn = stream, enabled and bool(isatty and isatty()), False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        width = 30
        filled = width * done // total
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs")
        self.stream.flush()
        self.drawn = True

    def clear(self) -> None:
        if self.drawn:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.drawn = False


def _check_scenarios(paths: list[str], sets: list[tuple[str, list[Any]]]) -> None:
    """Every scenario file must load, and no --set may be one a scenario sets itself, before a
    grid of runs starts."""
    from hil import scenario
    from hil.campaign import refuse_scenario_overrides

    for path in paths:
        scenario.load(path)  # a ScenarioError names the file and what is wrong with it
    refuse_scenario_overrides([key for key, _ in sets])


def _row_text(r: Row) -> str:
    worst = max(r.tip_error_mm.values(), default=float("nan"))
    over = " ".join(f"{k}={v}" for k, v in r.overrides.items())
    return (f"{r.scenario or 'default':<12} seed {r.seed:<4} {over:<30} "
            f"max tip error {worst:8.2f} mm" + (f"  FAILED: {r.error}" if r.error else ""))


def _done_rows(args: argparse.Namespace) -> tuple[str | None, list[Row]]:
    """The rows file and the rows already in it (``--resume``); an earlier campaign's rows are
    refused unless ``--resume`` or ``--force``."""
    err = args.parser.error
    if args.json_path is None:
        if args.resume or args.force:
            err(f"argument {'--resume' if args.resume else '--force'}: only with --json (the rows "
                "are kept beside the table)")
        return None, []
    path = rows_path(args.json_path)
    if args.resume and args.force:
        err("argument --resume: not with --force (which starts over)")
    if os.path.exists(path):
        if args.resume:
            return path, read_rows(path)
        if not args.force:
            raise ValueError(f"--json: {path} holds an earlier campaign's rows; give --resume to "
                             "run only the missing ones, or --force to start over")
        os.unlink(path)
    elif args.resume:
        raise ValueError(f"--resume: no rows to resume from ({path} does not exist)")
    return path, []


def run(args: argparse.Namespace) -> int:
    sets = parse_set(args.sets)
    if args.scenario:
        _check_scenarios(args.scenario, sets)
    scenarios: list[str | None] = list(args.scenario) or [None]
    n_runs = count_runs(scenarios, range(seed_count(args.seeds)), sets)
    workers = args.workers or (1 if args.dask_address else (os.cpu_count() or 1))
    if n_runs > MAX_RUNS_UNCONFIRMED and not args.confirm_large:
        raise ValueError(f"--seeds/--set/--scenario: {n_runs} runs (about "
                         f"{_duration(estimate_s(n_runs, workers))} on {workers} workers) is over "
                         f"{MAX_RUNS_UNCONFIRMED} runs; give --confirm-large to start them")
    rows_file, done = _done_rows(args)
    specs = grid(scenarios, parse_seeds(args.seeds), sets)
    left = len(specs) - len({spec_of(r).sort_key() for r in done} & {s.sort_key() for s in specs})
    where = f"the Dask cluster at {args.dask_address}" if args.dask_address else f"{workers} workers"
    print(f"campaign: {left} runs" + (f" ({len(specs) - left} done in {rows_file})" if done else "")
          + f" on {where}, about {_duration(estimate_s(left, workers))} "
          f"({RUN_ESTIMATE_S:g} s a run here)", file=sys.stderr)
    bar = _Bar(sys.stderr, not args.quiet)
    out = open(rows_file, "a") if rows_file else None

    def on_row(row: Row) -> None:
        bar.clear()
        print(_row_text(row), flush=True)
        if out is not None:  # on disk as the run ends: a Ctrl-C or a kill loses no finished row
            out.write(row_line(row))
            out.flush()
            os.fsync(out.fileno())

    t0 = time.perf_counter()
    try:
        rows = run_campaign(specs, workers=args.workers, dask_address=args.dask_address,
                            progress=bar, on_row=on_row, done=done)
    except KeyboardInterrupt:
        bar.clear()
        kept = f"; the finished rows are in {rows_file} (--resume runs the rest)" if out else ""
        raise KeyboardInterrupt(f"interrupted{kept}") from None
    finally:
        bar.clear()
        if out is not None:
            out.close()
    wall = time.perf_counter() - t0
    print(f"{len(rows)} runs in {wall:.1f} s" + (f" ({len(done)} from {rows_file})" if done else ""))
    if args.json_path:
        with atomic_file(args.json_path) as part:
            part.write_text(json.dumps(table(rows), indent=2, sort_keys=True))
    return 0 if all(r.error is None for r in rows) else 1


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.0f} days"
