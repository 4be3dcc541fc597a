"""``rig``: the rig alone, so a master in another process (or real hardware) can face it."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any

from hil.buses import can_log, node_buses
from hil.cli.commands import help_of
from hil.cli.common import add_bus_args, add_debug, add_rig_args, add_time_scale, log_file
from hil.cli.validate import bounded_float, output_file
from hil.physical import RigParams
from hil.rig import Rig
from hil.rig_server import (
    DEFAULT_IDLE_TIMEOUT_S,
    DEFAULT_MAX_LAG_S,
    LatencyTap,
    RealTimeServer,
    serve_lockstep,
)
from master.rtstats import RtStats
from protocol.timing import FEEDBACK_WINDOW_US, TICK_HZ

#: ``--duration`` upper bound [s] (11.6 days of protocol time).
MAX_DURATION_S = 1e6


def register(sub: Any) -> None:
    p = sub.add_parser(
        "rig", help=help_of("rig"),
        description="Serve the two emulated axes and the plant on a CAN bus, each axis on its own "
        "python-can bus, for `python -m hil run --external-rig` in another process (or any CANopen "
        "master). In real time (optionally slowed by --time-scale) the rig answers frames as they "
        "arrive and stops with an error when it falls behind the wall clock; with --lockstep it "
        "runs only as far as the master's time grants.")
    add_bus_args(p, interface="socketcan", channel="vcan0")
    add_rig_args(p)
    p.add_argument("--duration", type=bounded_float(0, MAX_DURATION_S, "s", lo_open=True),
                   default=None, metavar="S",
                   help="stop after this much protocol time [s], in (0, 1e6] (default: until "
                   "Ctrl-C, or in lockstep until the master ends the session)")
    p.add_argument("--lockstep", action="store_true",
                   help="run only as far as the time grants of `hil run --external-rig --lockstep` "
                   "(default off: real time)")
    add_time_scale(p)
    p.add_argument("--max-lag", type=bounded_float(1, 1000, "ms"), default=DEFAULT_MAX_LAG_S * 1000,
                   metavar="MS",
                   help="real time: stop with an error when further behind the wall clock than this "
                   f"[ms of protocol time], in [1, 1000] (default {DEFAULT_MAX_LAG_S * 1000:g})")
    p.add_argument("--feedback-window", type=bounded_float(0.6, 50, "ms"),
                   default=FEEDBACK_WINDOW_US / 1000, metavar="MS",
                   help="real time: a FEEDBACK sent later than this after its SYNC arrived is a "
                   "missed deadline [ms of protocol time], in [0.6, 50]; give the master's "
                   f"(default {FEEDBACK_WINDOW_US / 1000:g}, SPEC.md)")
    p.add_argument("--idle-timeout", type=bounded_float(1, 3600, "s"), default=DEFAULT_IDLE_TIMEOUT_S,
                   metavar="S",
                   help="lockstep: stop with an error after this much wall time without a time "
                   f"grant [s], in [1, 3600] (default {DEFAULT_IDLE_TIMEOUT_S:g})")
    p.add_argument("--log", dest="log_path", type=log_file, default=None, metavar="FILE",
                   help="write the CAN traffic stamped with virtual time (.log candump, .asc, .blf; "
                   "default none)")
    p.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="real time: write the rig's measurements as JSON to FILE (default none)")
    add_debug(p)
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    if args.lockstep and args.time_scale != 1.0:
        args.parser.error("argument --time-scale: not with --lockstep (lockstep has no wall clock)")
    params = RigParams(resolver_noise_bits=args.noise_bits, inductance=args.inductance)
    stats = RtStats()
    opts = args.bus_options
    with can_log(args.log_path) as log, node_buses(args.interface, args.channel, 2, **opts) as buses:
        forward = log.on_message_received if log else None
        if args.lockstep:
            rig = Rig(buses, params, seed=args.seed, log=forward)
        else:
            rig = Rig(buses, params, seed=args.seed,
                      log=LatencyTap(forward, stats, (1, 2), args.time_scale,
                                     args.feedback_window / 1000.0))
        mode = "lockstep" if args.lockstep else f"real time x{args.time_scale:g}"
        print(f"rig: axes {rig.node_ids} on {args.interface}:{args.channel}, {mode}; Ctrl-C stops",
              file=sys.stderr, flush=True)
        if args.lockstep:
            end = None if args.duration is None else int(round(args.duration * TICK_HZ))
            grants = serve_lockstep(rig, args.idle_timeout, end)
            print(f"rig: {grants} time grants served, {rig.time_s:.3f} s of virtual time",
                  file=sys.stderr)
            return 0
        server = RealTimeServer(rig, stats, args.time_scale, args.max_lag / 1000.0)
        stop = threading.Event()
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, lambda *_: stop.set())  # `kill` ends it as Ctrl-C does
        try:
            server.run(args.duration, stop.is_set)
        except KeyboardInterrupt:
            pass
        finally:
            print(stats.describe("rig"), file=sys.stderr, flush=True)
            if args.json_path:
                with open(args.json_path, "w") as f:
                    json.dump({"time_scale": args.time_scale, "virtual_time_s": rig.time_s,
                               **stats.summary("rt_")}, f, indent=2)
    return 0
