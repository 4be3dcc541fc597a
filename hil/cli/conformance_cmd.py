"""``conformance``: the protocol conformance suite against one node (``hil.conformance``).

With ``--interface virtual`` and no ``--channel`` the node is our own emulated axis, in a rig in
this process driven in lockstep (every time measured is virtual and exact to the tick). Otherwise
the suite faces the node on that bus in real time, with wider limits and without the test port.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from hil.cli.commands import help_of
from hil.cli.common import add_bus_args, add_debug
from hil.cli.validate import output_file
from hil.conformance import Report, all_names, run_embedded, run_on_bus
from hil.conformance.profile import for_profile
from hil.conformance.suite import progress_to
from hil.report.status import StatusLine
from protocol.dictionary import PROFILES


def register(sub: Any) -> None:
    p = sub.add_parser(
        "conformance", help=help_of("conformance"),
        description="Run the named conformance checks against one node and print what each "
        "measured and the limit it was held to. With --interface virtual and no --channel the node "
        "is our emulated axis, in this process, in lockstep virtual time; otherwise the node on that "
        "bus, in real time. Exit code 0 only if every check passed.")
    add_bus_args(p)
    p.add_argument("--node", default="1", help="node id under test, 1..127 (default 1)")
    p.add_argument("--json", dest="json_path", default=None, metavar="PATH",
                   help="also write the results as JSON to PATH (default none)")
    p.add_argument("--check", dest="patterns", action="append", default=None, metavar="PATTERN",
                   help="run only the checks whose name matches (fnmatch, e.g. 'sdo.*'); "
                   "repeatable (default all)")
    p.add_argument("--no-test-port", action="store_true",
                   help="embedded node: skip the checks that need the emulated node's test port, "
                   "as against a real board (default off)")
    p.add_argument("--lockstep", action="store_true",
                   help="with --channel: lockstep with `python -m hil rig --lockstep` in another "
                   "process, through time grants on the bus (default off: real time)")
    p.add_argument("--profile", default="icddr", choices=PROFILES, metavar="NAME",
                   help=f"the node's profile, one of: {', '.join(PROFILES)}: its EDS picks the "
                   "checks that apply (the others are skipped, naming the objects the EDS lacks); "
                   "the embedded rig emulates it (default icddr)")
    p.add_argument("--list", action="store_true", help="list the check names and exit (default off)")
    p.add_argument("--quiet", action="store_true",
                   help="no status line (default: one on stderr, on a terminal)")
    add_debug(p)
    p.set_defaults(func=run)


def _node(text: str) -> int:
    try:
        node = int(text)
    except ValueError:
        node = 0
    if not 1 <= node <= 127:
        raise ValueError(f"--node: must be an integer in 1..127, got {text!r}")
    return node


def run(args: argparse.Namespace) -> int:
    if args.list:
        for name in all_names():
            print(name)
        return 0
    node = _node(args.node)
    if args.json_path is not None:
        try:
            output_file(args.json_path)
        except argparse.ArgumentTypeError as exc:
            raise ValueError(f"--json: {exc}") from None
    embedded = args.interface == "virtual" and args.channel is None
    if embedded and args.lockstep:
        raise ValueError("--lockstep: faces a rig in another process, so it needs a bus shared "
                         "between processes: give --interface and --channel (e.g. socketcan vcan0)")
    wall0 = time.perf_counter()
    status = StatusLine(sys.stderr, enabled=not args.quiet)
    try:
        with progress_to(lambda k, n, name: status.show(f"check {k + 1}/{n}: {name}")):
            if embedded:
                report = run_embedded(node, args.patterns, test_port=not args.no_test_port,
                                      profile=args.profile)
            else:
                report = run_on_bus(args.interface, args.channel, node, args.patterns,
                                    lockstep=args.lockstep, profile=args.profile,
                                    bus_options=args.bus_options)
    finally:
        status.finish()
    wall = time.perf_counter() - wall0
    print_table(report)
    print(f"\n{picked(report, for_profile(args.profile, node).eds.name)}")
    where = "virtual (lockstep)" if embedded or args.lockstep else "wall-clock"
    print(f"\n{summary(report)}; {report.clock_time_s:.1f} s of {where} time in {wall:.1f} s")
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump(report.to_json(), f, indent=2)
    if report.lost:  # on stderr too: the table may go to a file
        print(f"error: conformance cut short, {summary(report)}: {report.lost}", file=sys.stderr)
    return 0 if report.passed else 1


def picked(report: Report, eds: str) -> str:
    """Which checks the EDS picked: how many ran, and the objects whose absence skipped the rest."""
    mark = f"skipped: the EDS ({eds}) has no "
    lacking = sorted({c.detail[len(mark):] for c in report.checks if c.detail.startswith(mark)})
    skipped = sum(1 for c in report.checks if c.detail.startswith(mark))
    return (f"checks picked from {eds}: {len(report.checks) - skipped} apply, {skipped} skipped "
            f"(the EDS has no {'; '.join(lacking)})" if skipped else
            f"checks picked from {eds}: all {len(report.checks)} apply")


def summary(report: Report) -> str:
    skipped = sum(c.skipped for c in report.checks)
    failed = len(report.failed)
    return (f"node {report.node}: {len(report.checks)} checks, {len(report.checks) - failed - skipped} "
            f"passed, {failed} failed, {skipped} skipped" + (", cut short" if report.lost else ""))


def _cell(value: object) -> str:
    return "-" if value is None else str(value)


def print_table(report: Report) -> None:
    rows = [(c.name, "skip" if c.skipped else ("pass" if c.passed else "FAIL"), _cell(c.measured),
             c.limit, c.unit) for c in report.checks]
    widths = [max([len(h), *(len(r[k]) for r in rows)]) for k, h in
              enumerate(("check", "result", "measured", "limit", "unit"))]
    widths = [min(w, cap) for w, cap in zip(widths, (50, 6, 40, 40, 6))]
    header = ("check", "result", "measured", "limit", "unit")
    for row in (header, *rows):
        print("  ".join(cell[:w].ljust(w) for cell, w in zip(row, widths)).rstrip())
    for c in report.failed:
        print(f"FAIL {c.name}: {c.detail}")
