"""python-can buses for the nodes, and the CAN log writer."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import can

_channel_counter = itertools.count()

#: Log formats that python-can writes, by file extension.
LOG_EXTENSIONS: tuple[str, ...] = (".log", ".asc", ".blf")


def open_bus(interface: str, channel: str | None) -> can.BusABC:
    """One node's bus. ``virtual`` buses with the same channel see each other in-process."""
    if interface == "virtual":
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    return can.Bus(interface=interface, channel=channel)


def fresh_virtual_channel() -> str:
    """A channel name no other rig in this process uses."""
    return f"icddr-{next(_channel_counter)}"


@contextmanager
def node_buses(interface: str, channel: str | None, count: int) -> Iterator[list[can.BusABC]]:
    """``count`` buses on one channel (shut down on exit)."""
    if interface == "virtual" and channel is None:
        channel = fresh_virtual_channel()
    buses = []
    try:
        for _ in range(count):
            buses.append(open_bus(interface, channel))
        yield buses
    finally:
        for b in buses:
            b.shutdown()


@contextmanager
def can_log(path: str | None) -> Iterator[can.Listener | None]:
    """A python-can writer chosen by extension (.log candump, .asc, .blf), or None."""
    if path is None:
        yield None
        return
    ext = Path(path).suffix.lower()
    if ext not in LOG_EXTENSIONS:
        raise ValueError(f"--log: unsupported extension {ext!r}; accepted: {', '.join(LOG_EXTENSIONS)}")
    writer = can.Logger(path)
    try:
        yield writer
    finally:
        writer.stop()
