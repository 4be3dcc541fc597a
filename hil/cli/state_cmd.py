"""``state``: what a running ``hil rig --control`` has had injected, as JSON."""

from __future__ import annotations

import argparse
import json
from typing import Any

from hil.cli.commands import help_of
from hil.cli.common import add_control_client_args, add_debug


def register(sub: Any) -> None:
    p = sub.add_parser(
        "state", help=help_of("state"),
        description="Print, as JSON, a running `python -m hil rig --control`'s virtual time, the "
        "injected faults still active (with their windows) and every injection and clear so far, "
        "each with its virtual time.")
    add_control_client_args(p)
    add_debug(p)
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    from hil.live_faults import ControlError, send_request

    answer = send_request({"cmd": "state"}, args.host, args.port)
    if not answer.get("ok"):
        raise ControlError(str(answer.get("error")))
    answer.pop("ok")
    print(json.dumps(answer, indent=2))
    return 0
