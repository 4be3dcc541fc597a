"""``rig``: the rig alone, so a master in another process (or real hardware) can face it."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import can

from axis_fw.generic import DEFAULT_BOOT_MS, DEFAULT_TRANSITION_MS
from hil.buses import can_log, node_buses
from hil.cli.commands import help_of
from hil.cli.common import (
    add_bus_args,
    add_debug,
    add_rig_args,
    add_time_scale,
    add_view_args,
    log_file,
)
from hil.cli.validate import bounded_float, bounded_int, output_file
from hil.physical import RigParams
from hil.rig import Rig
from hil.rig_server import (
    DEFAULT_CONTROL_HOST,
    DEFAULT_CONTROL_PORT,
    DEFAULT_IDLE_TIMEOUT_S,
    DEFAULT_MAX_LAG_S,
    LatencyTap,
    RealTimeServer,
    serve_lockstep,
)
from hil.session import log_listeners
from master.rtstats import RtStats
from protocol.dictionary import PROFILES
from protocol.errors import IcddrError
from protocol.timing import FEEDBACK_WINDOW_US, TICK_HZ

if TYPE_CHECKING:
    from hil.live_faults import Injection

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
    p.add_argument("--profile", default="icddr", choices=PROFILES, metavar="NAME",
                   help=f"the emulated axes' profile, one of: {', '.join(PROFILES)} (default icddr; "
                   "generic: a CiA 402 drive as vendors ship them, protocol/generic_axis.eds)")
    p.add_argument("--boot-ms", type=bounded_int(0, 60_000), default=None, metavar="MS",
                   help="generic profile: power-on or reset to the boot-up message [ms], in "
                   f"[0, 60000] (default {DEFAULT_BOOT_MS})")
    p.add_argument("--transition-ms", type=bounded_int(0, 10_000), default=None, metavar="MS",
                   help="generic profile: a controlword acts this long after it arrives [ms], in "
                   f"[0, 10000] (default {DEFAULT_TRANSITION_MS})")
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
                   help="write the rig's measurements (real time) and the faults injected through "
                   "--control, each with its virtual time, as JSON to FILE (default none)")
    p.add_argument("--control", type=bounded_int(0, 65535), nargs="?", const=DEFAULT_CONTROL_PORT,
                   default=None, metavar="PORT",
                   help="open the control interface on this TCP port for `hil inject`, `hil clear` "
                   f"and `hil state`, in [0, 65535] (0: any free port; without PORT "
                   f"{DEFAULT_CONTROL_PORT}; default off)")
    p.add_argument("--control-host", default=DEFAULT_CONTROL_HOST, metavar="ADDR",
                   help=f"address the control interface binds to (default {DEFAULT_CONTROL_HOST}, "
                   "loopback only: anything else lets other machines inject faults)")
    p.add_argument("--view", action="store_true",
                   help="serve the live web view of the rig's bus (`hil view`) while it runs "
                   "(default off)")
    add_view_args(p)
    add_debug(p)
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    if args.lockstep and args.time_scale != 1.0:
        args.parser.error("argument --time-scale: not with --lockstep (lockstep has no wall clock)")
    if args.profile != "generic":
        for flag, value in (("--boot-ms", args.boot_ms), ("--transition-ms", args.transition_ms)):
            if value is not None:
                args.parser.error(f"argument {flag}: only with --profile generic")
    if not args.view:
        return _run(args, None)
    from hil.view.live import serving
    with serving(f"hil rig on {args.interface}:{args.channel}", args.view_host, args.view_port,
                 rate_hz=args.view_rate) as view:
        code = _run(args, view.tap, view.injected)
        view.finish()
        return code


def _run(args: argparse.Namespace, tap: Callable[[can.Message], None] | None,
         on_injection: Callable[[Injection], None] | None = None) -> int:
    """The rig served; ``tap`` gets its CAN frames and ``on_injection`` each
    :class:`hil.live_faults.Injection` made through --control (the live view's)."""
    params = RigParams(resolver_noise_bits=args.noise_bits, inductance=args.inductance)
    stats = RtStats()
    opts = args.bus_options
    with can_log(args.log_path) as log, node_buses(args.interface, args.channel, 2, **opts) as buses:
        forward = log_listeners(log, tap)
        if args.lockstep:
            rig = Rig(buses, params, seed=args.seed, log=forward, profile=args.profile,
                      boot_ms=args.boot_ms, transition_ms=args.transition_ms)
        else:
            rig = Rig(buses, params, seed=args.seed,
                      log=LatencyTap(forward, stats, (1, 2), args.time_scale,
                                     args.feedback_window / 1000.0), profile=args.profile,
                      boot_ms=args.boot_ms, transition_ms=args.transition_ms)
        mode = "lockstep" if args.lockstep else f"real time x{args.time_scale:g}"
        live, control = _open_control(args, rig, on_injection)
        print(f"rig: axes {rig.node_ids} ({args.profile} profile) on {args.interface}:"
              f"{args.channel}, {mode}; Ctrl-C stops",
              file=sys.stderr, flush=True)
        try:
            if args.lockstep:
                end = None if args.duration is None else int(round(args.duration * TICK_HZ))
                grants = serve_lockstep(rig, args.idle_timeout, end, live)
                print(f"rig: {grants} time grants served, {rig.time_s:.3f} s of virtual time",
                      file=sys.stderr)
                if args.json_path:
                    _write_json(args.json_path, {"virtual_time_s": rig.time_s,
                                                 "time_grants": grants}, live)
                return 0
            server = RealTimeServer(rig, stats, args.time_scale, args.max_lag / 1000.0, live)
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
                    _write_json(args.json_path, {"time_scale": args.time_scale,
                                                 "virtual_time_s": rig.time_s,
                                                 **stats.summary("rt_")}, live)
        finally:
            if control is not None:
                control.stop()
    return 0


def _open_control(args: argparse.Namespace, rig: Rig,
                  on_injection: Callable[[Injection], None] | None = None) -> tuple[Any, Any]:
    """With --control: the live faults of the rig and its control interface, serving; each
    injection printed and given to ``on_injection`` (the live view's, with --view)."""
    if args.control is None:
        return None, None
    from hil.live_faults import ControlServer, LiveFaults

    live = LiveFaults(rig, seed=args.seed)
    live.listeners.append(lambda ev: print(ev.describe(), file=sys.stderr, flush=True))
    if on_injection is not None:
        live.listeners.append(on_injection)
    try:
        control = ControlServer(live, args.control_host, args.control).start()
    except OSError as exc:
        raise IcddrError(f"--control: cannot listen on {args.control_host}:{args.control}: "
                         f"{exc.strerror or exc}") from None
    host, port = control.address
    print(f"rig: control interface on {host}:{port} (hil inject / clear / state --port {port})",
          file=sys.stderr, flush=True)
    return live, control


def _write_json(path: str, doc: dict[str, Any], live: Any) -> None:
    if live is not None:
        from dataclasses import asdict

        doc["injections"] = [asdict(e) for e in live.events]
    with open(path, "w") as f:
        json.dump(doc, f, indent=2)
