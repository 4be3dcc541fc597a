"""Arguments shared by the subcommands (checked by argparse before anything runs)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from hil import bus_config
from hil.buses import LOG_EXTENSIONS
from hil.cli.validate import bounded_float, bounded_int, output_file

#: ``--time-scale`` range: slow motion down to 1/100 of real time; 1 is real time (real boards).
TIME_SCALE_RANGE = (0.01, 1.0)
#: ``--noise-bits`` range: resolver bits lost to noise.
NOISE_BITS_RANGE = (0, 8)


def interfaces() -> list[str]:
    return bus_config.interfaces()


def add_bus_args(p: argparse.ArgumentParser, interface: str = "virtual", channel: str | None = None
                 ) -> None:
    """``--interface``, ``--channel``, ``--bitrate``; resolved with python-can's configuration by
    :func:`resolve_bus_args` (``hil.cli.main`` calls it after parsing): ``args.interface``,
    ``args.channel`` and ``args.bus_options`` (for ``can.Bus``) are then what the bus opens with."""
    p.add_argument("--interface", default=None, choices=interfaces(), metavar="NAME",
                   help=f"python-can interface, one of: {', '.join(interfaces())} (default: the one "
                   f"python-can's configuration names (CAN_INTERFACE, ~/.canrc), else {interface}; "
                   "virtual is in-process only)")
    p.add_argument("--channel", default=None,
                   help=f"bus channel, e.g. vcan0 for socketcan, PCAN_USBBUS1 for pcan, 0 for "
                   f"kvaser (default: python-can's configuration, else {channel})")
    p.add_argument("--bitrate", type=bounded_int(10_000, 1_000_000, "bit/s"), default=None,
                   help="bus bitrate [bit/s] for interfaces that set it (pcan, kvaser, slcan, ...), "
                   "in [10000, 1000000] (default: python-can's configuration, else the "
                   "interface's own)")
    p.set_defaults(bus_defaults=(interface, channel), parser=p)


def resolve_bus_args(args: argparse.Namespace) -> None:
    """Fill ``args.interface``/``channel``/``bus_options`` from the options and python-can's
    configuration; a setting that cannot work is a usage error naming the option."""
    if not hasattr(args, "bus_defaults"):
        return
    default_interface, default_channel = args.bus_defaults
    try:
        args.interface, args.channel, args.bus_options = bus_config.resolve(
            args.interface, args.channel, args.bitrate, default_interface, default_channel)
    except bus_config.BusSettingError as exc:
        args.parser.error(f"argument {exc.option}: {exc.message}")


def session_bus_options(args: argparse.Namespace) -> dict[str, Any]:
    """``SessionConfig(**session_bus_options(args))``: the bus settings beyond interface/channel."""
    return {"bus_options": tuple(sorted(getattr(args, "bus_options", {}).items()))}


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


def add_control_client_args(p: argparse.ArgumentParser) -> None:
    """Where a live rig's control interface is (``hil rig --control``)."""
    from hil.rig_server import DEFAULT_CONTROL_HOST, DEFAULT_CONTROL_PORT

    p.add_argument("--host", default=DEFAULT_CONTROL_HOST, metavar="ADDR",
                   help=f"the rig's control address (default {DEFAULT_CONTROL_HOST})")
    p.add_argument("--port", type=bounded_int(1, 65535), default=DEFAULT_CONTROL_PORT,
                   help=f"the rig's control port, as `hil rig --control PORT` printed, in "
                   f"[1, 65535] (default {DEFAULT_CONTROL_PORT})")


#: ``--view-rate`` / ``--rate`` range of the view's snapshots [Hz of wall time].
VIEW_RATE_RANGE_HZ = (0.5, 30.0)


def host_address(text: str) -> str:
    """An IP address to bind to (the view's ``--host``)."""
    import ipaddress
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        if text == "localhost":
            return "127.0.0.1"
        raise argparse.ArgumentTypeError(f"must be an IP address such as 127.0.0.1, got {text!r}"
                                         ) from None


def add_view_args(p: argparse.ArgumentParser, prefix: str = "--view-") -> None:
    """Where the view listens: ``--host``/``--port`` (``hil view``) or ``--view-host``/
    ``--view-port`` (``hil run --view``, ``hil rig --view``)."""
    p.add_argument(f"{prefix}host", type=host_address, default="127.0.0.1", metavar="ADDR",
                   help="the view's address to bind to (default 127.0.0.1: this machine only)")
    p.add_argument(f"{prefix}port", type=bounded_int(0, 65535), default=8019, metavar="PORT",
                   help="the view's TCP port, in [0, 65535]; 0 picks a free one (printed) "
                   "(default 8019)")
    lo, hi = VIEW_RATE_RANGE_HZ
    p.add_argument(f"{prefix}rate", type=bounded_float(lo, hi, "Hz"), default=10.0, metavar="HZ",
                   help=f"page updates per second, in [{lo:g}, {hi:g}] (default 10)")
