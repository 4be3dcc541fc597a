"""python-can buses for the nodes, and the CAN log writer."""

from __future__ import annotations

import errno
import itertools
import queue
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import Any

import can
from can.interfaces.virtual import VirtualBus as _PythonCanVirtualBus

from protocol.errors import BusError

_channel_counter = itertools.count()

#: Log formats that python-can writes, by file extension.
LOG_EXTENSIONS: tuple[str, ...] = (".log", ".asc", ".blf")


def open_bus(interface: str, channel: str | None, **options: Any) -> can.BusABC:
    """One node's bus. ``virtual`` buses with the same channel see each other in-process.
    ``options`` go to ``can.Bus`` as they are (``bitrate`` and whatever python-can's configuration
    file or environment gave: ``hil.bus_config``).

    A kernel without SocketCAN, or a missing interface, ends in a :class:`BusError` that says what
    to do instead of python-can's bare errno; so does any other failure to open the bus (a missing
    vendor library, a bad channel), in one line."""
    if interface == "virtual":
        # no channel: python-can's default one, as can.Bus gives it
        return (VirtualBus(receive_own_messages=False) if channel is None
                else VirtualBus(channel=channel, receive_own_messages=False))
    try:
        return can.Bus(interface=interface, channel=channel, **options)
    except OSError as exc:
        if interface == "socketcan" and exc.errno == errno.EAFNOSUPPORT:
            raise BusError(f"--interface socketcan: {exc.strerror}: this kernel has no SocketCAN; "
                           "run inside the VM wrapper (`sudo .ci/vcan-vm CMD...`, see README) or "
                           "use --interface virtual") from exc
        if interface == "socketcan" and exc.errno in (errno.ENODEV, errno.ENXIO):
            raise BusError(f"--channel {channel}: no such CAN interface ({exc.strerror}); create "
                           f"it: sudo ip link add dev {channel} type vcan && sudo ip link set up "
                           f"{channel}") from exc
        raise BusError(f"--interface {interface} --channel {channel}: {exc}") from exc
    except Exception as exc:  # python-can's interfaces raise anything (ImportError, NameError, ...)
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BusError(f"--interface {interface} --channel {channel}: cannot open the bus: "
                       f"{type(exc).__name__}: {text}") from exc


class VirtualBus(_PythonCanVirtualBus):
    """python-can's virtual bus (``can.Bus(interface="virtual")``), each receiver's copy of a frame
    made by :class:`can.Message`'s constructor instead of ``copy.deepcopy``.

    The copy has the same fields as python-can's (its ``Message.__deepcopy__``: every field, the
    data in a fresh bytearray; then the timestamp, the channel and ``is_rx`` as python-can's
    ``VirtualBus.send`` sets them), and buses of either class on one channel see each other.
    ``deepcopy`` went through ``copyreg`` for the bytearray, some 10 us a receiver here: a real-time
    run's SYNC sends about five frames to two receivers each, and that was a fifth of its rig's
    CPU time in the 1 ms after the SYNC (profiled), the time its deadline allows."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        remote = msg.is_remote_frame
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(
                timestamp=timestamp, arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id, is_remote_frame=remote,
                is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc,
                data=None if remote else bytearray(msg.data), is_fd=msg.is_fd,
                is_rx=bus_queue is not self.queue, bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """As python-can's, but a poll (``timeout`` 0) of an empty queue returns at once, without
        the ``queue.Empty`` that ``Queue.get`` raises and python-can catches (the rig polls both
        its buses every cycle)."""
        if timeout is not None and timeout <= 0 and self.queue.empty():
            self._check_if_open()
            return None, False
        return super()._recv_internal(timeout)


def fresh_virtual_channel() -> str:
    """A channel name no other rig in this process uses."""
    return f"icddr-{next(_channel_counter)}"


@contextmanager
def node_buses(interface: str, channel: str | None, count: int, **options: Any
               ) -> Iterator[list[can.BusABC]]:
    """``count`` buses on one channel (shut down on exit); ``options`` as for :func:`open_bus`."""
    if interface == "virtual" and channel is None:
        channel = fresh_virtual_channel()
    buses = []
    try:
        for _ in range(count):
            buses.append(open_bus(interface, channel, **options))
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
    writer = log_writer(path)
    try:
        yield writer
    finally:
        writer.stop()


class AscWriter(can.ASCWriter):
    """python-can's Vector ASC writer with one date in the header and in the trigger block.

    python-can writes today's date in the header but dates the trigger block by the first frame's
    timestamp, which is our virtual time (seconds from 0), so 1970. Here both are ``start`` (the
    wall-clock instant the run began; default now), and the frames' times, relative to the first
    one as python-can writes them, follow it."""

    def __init__(self, file: str, start: datetime | None = None, **kwargs: Any) -> None:
        self._start = start if start is not None else datetime.now()
        super().__init__(file, **kwargs)

    def _format_header_datetime(self, dt: datetime) -> str:
        return super()._format_header_datetime(self._start)


def log_writer(path: str, start: datetime | None = None) -> can.Listener:
    """The python-can writer for ``path``'s extension (.log candump, .asc, .blf); ASC through
    :class:`AscWriter`, dated ``start``."""
    if Path(path).suffix.lower() == ".asc":
        return AscWriter(path, start)
    return can.Logger(path)
