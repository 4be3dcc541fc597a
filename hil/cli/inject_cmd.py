"""``inject``: one fault into a running ``hil rig --control``, as a scenario file's ``[[fault]]``."""

from __future__ import annotations

import argparse
from typing import Any

from hil.cli.commands import help_of
from hil.cli.common import add_control_client_args, add_debug
from hil.faults import KINDS, PARAM_RANGES, RIG_KINDS


def _number(text: str) -> int | float:
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"a number expected, got {text!r}") from None


def register(sub: Any) -> None:
    p = sub.add_parser(
        "inject", help=help_of("inject"),
        description="Inject one fault into a running `python -m hil rig --control`: the kinds and "
        "parameters of the scenario files' [[fault]] tables (hil/faults.py), checked by the same "
        f"rules; a live rig takes {', '.join(RIG_KINDS)}. The window (--from, --until) counts from "
        "the virtual time the rig applies it at (a tick boundary); the rig logs it with that time.")
    p.add_argument("kind", choices=list(KINDS), metavar="KIND",
                   help=f"the fault kind, one of: {', '.join(KINDS)} (no default)")
    p.add_argument("--node", dest="nodes", type=int, action="append", default=None, metavar="N",
                   help="an axis it acts on (1 or 2; repeat for both; default both)")
    p.add_argument("--from", dest="from_s", type=_number, default=None, metavar="S",
                   help="start this long after it is applied [s of virtual time] (default 0)")
    p.add_argument("--until", dest="until_s", type=_number, default=None, metavar="S",
                   help="end this long after it is applied [s of virtual time] (default: until "
                   "`hil clear`)")
    for name in sorted({k for params in KINDS.values() for k in params}):
        lo, hi = PARAM_RANGES[name]
        kinds = [k for k, params in KINDS.items() if name in params]
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=_number, default=None,
                       metavar="X", help=f"{', '.join(kinds)}: in [{lo:g}, {hi:g}] (default "
                       f"{KINDS[kinds[0]][name]:g}, as in a scenario file)")
    add_control_client_args(p)
    add_debug(p)
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    from hil.live_faults import ControlError, send_request

    fault: dict[str, Any] = {"kind": args.kind}
    if args.nodes is not None:
        fault["nodes"] = args.nodes
    for key in ("from_s", "until_s", *sorted({k for params in KINDS.values() for k in params})):
        value = getattr(args, key)
        if value is not None:
            fault[key] = value
    answer = send_request({"cmd": "inject", "fault": fault}, args.host, args.port)
    if not answer.get("ok"):
        raise ControlError(str(answer.get("error")))
    lo, hi = answer["window_s"]
    print(f"injected {args.kind} at t={answer['time_s']:.6f} s (tick {answer['tick']}); "
          f"window {lo:.6f} .. {hi:.6f} s")
    return 0
