"""``clear``: end every fault injected into a running ``hil rig --control``."""

from __future__ import annotations

import argparse
from typing import Any

from hil.cli.commands import help_of
from hil.cli.common import add_control_client_args, add_debug


def register(sub: Any) -> None:
    p = sub.add_parser(
        "clear", help=help_of("clear"),
        description="End every fault injected with `hil inject` into a running `python -m hil rig "
        "--control`: healthy resolvers, nominal supply, clocks on time, no stall (an axis reset "
        "cannot be undone). The rig logs it with its virtual time.")
    add_control_client_args(p)
    add_debug(p)
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    from hil.live_faults import ControlError, send_request

    answer = send_request({"cmd": "clear"}, args.host, args.port)
    if not answer.get("ok"):
        raise ControlError(str(answer.get("error")))
    print(f"cleared at t={answer['time_s']:.6f} s (tick {answer['tick']})")
    return 0
