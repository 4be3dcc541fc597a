"""``view``: the live web view of a CAN log replayed (``--log``). A run in this process is shown
with ``hil run --view`` and ``hil rig --view`` (``hil.view``)."""

from __future__ import annotations

import argparse
import sys
import threading
from typing import Any

from hil.cli.commands import help_of
from hil.cli.common import add_debug, add_view_args
from hil.cli.validate import bounded_float

#: ``--speed`` range: replay at this many times the log's own pace.
SPEED_RANGE = (0.01, 100.0)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "view", help=help_of("view"),
        description="Serve a web page (on 127.0.0.1 unless --host says otherwise) that shows a CAN "
        "log replayed at its own pace: the arm, joint angles and demands, each node's NMT and CiA "
        "402 state, EMCYs, bus load, the timing figures and the trace decoded against the EDS and "
        "the DBC. A run in this process: `hil run --view` or `hil rig --view`.")
    p.add_argument("--log", dest="log_path", required=True, metavar="FILE",
                   help="the CAN log to replay (.log candump as `hil run --log` writes it, or .asc); "
                   "required, no default")
    lo, hi = SPEED_RANGE
    p.add_argument("--speed", type=bounded_float(lo, hi), default=1.0,
                   help=f"replay at this many times the log's pace, in [{lo:g}, {hi:g}] (default 1)")
    add_view_args(p, prefix="--")
    add_debug(p)
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    from hil.view.live import serving
    from hil.view.replay import check_log, replay
    from hil.view.sampler import sleep_until_interrupted

    check_log(args.log_path)
    with serving(f"replay of {args.log_path}", args.host, args.port, rate_hz=args.rate,
                 budget=None) as view:
        stop = threading.Event()
        try:
            n = replay(args.log_path, view.tap, args.speed, stop)
            view.finish()
            print(f"view: {n} frames replayed; still serving {view.url} (Ctrl-C stops)",
                  file=sys.stderr, flush=True)
            sleep_until_interrupted()
        except KeyboardInterrupt:
            print("view: stopped", file=sys.stderr)
        finally:
            stop.set()
    return 0
