"""``rig``: the rig alone, so a master in another process (or real hardware) can face it."""

from __future__ import annotations

import argparse
import time
from typing import Any

from hil.buses import node_buses
from hil.physical import RigParams
from hil.rig import Rig
from protocol.timing import TICK_HZ


def register(sub: Any) -> None:
    p = sub.add_parser("rig", help="run the emulated axes + plant alone, paced to the wall clock")
    p.add_argument("--interface", default="socketcan", help="python-can interface (default socketcan)")
    p.add_argument("--channel", default="vcan0", help="channel (default vcan0)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many seconds (default: run until Ctrl-C)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.cli.common import check_interface

    check_interface(args.interface)
    with node_buses(args.interface, args.channel, 2) as buses:
        rig = Rig(buses, RigParams(), seed=args.seed)
        print(f"rig: axes {rig.node_ids} on {args.interface}:{args.channel}; Ctrl-C stops")
        t0 = time.monotonic()
        while args.duration <= 0 or rig.time_s < args.duration:
            target = int((time.monotonic() - t0) * TICK_HZ)
            if target > rig.now:
                rig.advance_to(target)
            else:
                time.sleep(0.0005)
    return 0
