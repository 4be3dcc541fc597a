"""``scenarios``: the fault-scenario library (``hil/scenarios/*.toml``), one line each."""

from __future__ import annotations

import argparse
import os
from typing import Any

from hil import scenario
from hil.cli.commands import help_of


def register(sub: Any) -> None:
    p = sub.add_parser("scenarios", help=help_of("scenarios"),
                       description="List the seeded fault scenarios of hil/scenarios/, one line each: "
                       "file, name and what it checks. Run one with `python -m hil run --scenario "
                       "PATH`; it exits 0 only if the scenario's expected outcome holds.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    for sc in scenario.library():
        kinds = ",".join(dict.fromkeys(f.kind for f in sc.faults)) or "none"
        path = os.path.relpath(sc.path) if not os.path.relpath(sc.path).startswith("..") else sc.path
        print(f"{path}  seed {sc.seed}  {sc.job}/{sc.movement}  faults {kinds}: {sc.summary}")
    return 0


def run_one(path: str, log_path: str | None, json_path: str | None, seed: int | None = None) -> int:
    """``run --scenario PATH``: run it, print its figures and checks; 0 only if every one holds.
    ``seed``: instead of the file's (``run --seed``)."""
    import dataclasses
    import json
    import math

    sc = scenario.load(path)
    if seed is not None:
        sc = dataclasses.replace(sc, seed=seed)
    fig, failed = scenario.evaluate(sc, log_path)
    print(f"scenario {sc.name} (seed {sc.seed}): {sc.summary}")
    print("measured:")
    print("\n".join(scenario.format_figures(fig)))
    print("expected:")
    bad = {f.split(" ", 1)[0] for f in failed}
    for key, want in sc.expect:
        print(f"  {'FAIL' if key in bad else 'ok  '} {key} = {want!r}")
    for f in failed:
        print(f"  failed: {f}")
    print("outcome: " + ("holds" if not failed else "DOES NOT HOLD"))
    if json_path:
        doc = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in fig.items()}
        with open(json_path, "w") as fh:
            json.dump({"scenario": sc.name, "seed": sc.seed, "figures": doc, "failed": failed}, fh, indent=2)
    return 0 if not failed else 1
