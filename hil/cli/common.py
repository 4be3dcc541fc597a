"""Arguments shared by the subcommands."""

from __future__ import annotations

import argparse

import can


def add_bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--interface", default="virtual",
                   help="python-can interface (default: virtual, in-process; e.g. socketcan)")
    p.add_argument("--channel", default=None, help="bus channel (e.g. vcan0 for socketcan)")


def check_interface(value: str) -> str:
    known = sorted(can.interfaces.VALID_INTERFACES)
    if value not in known:
        raise ValueError(f"--interface: unknown interface {value!r}; accepted: {', '.join(known)}")
    return value


def positive_float(name: str, value: float) -> float:
    if not value > 0:
        raise ValueError(f"{name}: must be > 0, got {value}")
    return value
