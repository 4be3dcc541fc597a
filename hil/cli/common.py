"""Arguments shared by the subcommands (checked by argparse before anything runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

import can

from hil.buses import LOG_EXTENSIONS
from hil.cli.validate import bounded_float, bounded_int, output_file

#: ``--time-scale`` range: slow motion down to 1/100 of real time; 1 is real time (real boards).
TIME_SCALE_RANGE = (0.01, 1.0)
#: ``--noise-bits`` range: resolver bits lost to noise.
NOISE_BITS_RANGE = (0, 8)


def interfaces() -> list[str]:
    return sorted(can.interfaces.VALID_INTERFACES)


def add_bus_args(p: argparse.ArgumentParser, interface: str = "virtual", channel: str | None = None
                 ) -> None:
    p.add_argument("--interface", default=interface, choices=interfaces(), metavar="NAME",
                   help=f"python-can interface, one of: {', '.join(interfaces())} (default "
                   f"{interface}; virtual is in-process only)")
    p.add_argument("--channel", default=channel,
                   help=f"bus channel, e.g. vcan0 for socketcan (default {channel})")


def add_rig_args(p: argparse.ArgumentParser) -> None:
    """What the emulated world needs; the rig and the master's run must agree on them."""
    p.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=0,
                   help="fixes every random source, in [0, 2**32-1] (default 0; `run --scenario`: "
                   "the scenario file's)")
    p.add_argument("--noise-bits", type=bounded_int(*NOISE_BITS_RANGE), default=3,
                   help="resolver bits lost to noise, in [0, 8] (default 3, as in chapter 5)")
    p.add_argument("--inductance", action="store_true",
                   help="model the phase inductance (the 5 ms electrical pole of Table 2.4; "
                   "default off)")


def add_time_scale(p: argparse.ArgumentParser) -> None:
    lo, hi = TIME_SCALE_RANGE
    p.add_argument("--time-scale", type=bounded_float(lo, hi), default=1.0, metavar="S",
                   help=f"real time in slow motion: protocol time runs at S x the wall clock, in "
                   f"[{lo:g}, {hi:g}] (default 1; a slow machine or a VM: e.g. 0.1); give the same S "
                   "to `hil rig` and `hil run --external-rig`")


def log_file(text: str) -> str:
    """A CAN log path: a python-can log extension, in a writable folder."""
    ext = Path(text).suffix.lower()
    if ext not in LOG_EXTENSIONS:
        raise argparse.ArgumentTypeError(
            f"unsupported extension {ext!r} in {text!r}; accepted: {', '.join(LOG_EXTENSIONS)}")
    return output_file(text)


def add_debug(p: argparse.ArgumentParser) -> None:
    """``--debug`` after the subcommand too (argparse.SUPPRESS keeps the top-level value)."""
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show tracebacks (default off)")
