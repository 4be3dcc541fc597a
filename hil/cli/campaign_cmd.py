"""``campaign``: a grid of seeded runs (scenarios x seeds x overrides) -> one table, one row per run."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from hil.campaign import grid, parse_seeds, parse_set, run_campaign, table
from hil.cli.commands import help_of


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
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: every core; 1 = in this process)")
    p.add_argument("--dask", dest="dask_address", default=None, metavar="ADDRESS",
                   help="run on the Dask scheduler at ADDRESS (pip install 'icddr-hil[cluster]'; "
                   "default: a local process pool)")
    p.add_argument("--json", dest="json_path", default=None,
                   help="write the table as JSON (default none)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (default: one on stderr)")
    p.set_defaults(func=run)


def _bar(done: int, total: int) -> None:
    width = 30
    filled = width * done // total
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _check_scenarios(paths: list[str], sets: list[tuple[str, list[Any]]]) -> None:
    """Every scenario file must load, and no --set may be one a scenario sets itself, before a
    grid of runs starts."""
    from hil import scenario
    from hil.campaign import refuse_scenario_overrides

    for path in paths:
        scenario.load(path)  # a ScenarioError names the file and what is wrong with it
    refuse_scenario_overrides([key for key, _ in sets])


def run(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers: must be >= 1, got {args.workers}")
    sets = parse_set(args.sets)
    if args.scenario:
        _check_scenarios(args.scenario, sets)
    specs = grid(args.scenario or [None], parse_seeds(args.seeds), sets)
    t0 = time.perf_counter()
    rows = run_campaign(specs, workers=args.workers, dask_address=args.dask_address,
                        progress=None if args.quiet else _bar)
    wall = time.perf_counter() - t0
    doc = table(rows)
    for r in rows:
        worst = max(r.tip_error_mm.values(), default=float("nan"))
        over = " ".join(f"{k}={v}" for k, v in r.overrides.items())
        print(f"{r.scenario or 'default':<12} seed {r.seed:<4} {over:<30} "
              f"max tip error {worst:8.2f} mm" + (f"  FAILED: {r.error}" if r.error else ""))
    print(f"{len(rows)} runs in {wall:.1f} s")
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump(doc, f, indent=2, sort_keys=True)
    return 0 if all(r.error is None for r in rows) else 1
