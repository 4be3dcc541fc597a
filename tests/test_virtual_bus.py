"""The virtual bus ``hil.buses.open_bus`` opens: python-can's, delivering what python-can's own
``VirtualBus`` delivers (checked against it on one channel), without its ``deepcopy`` per receiver
and without raising ``queue.Empty`` on an empty poll (the real-time run's SYNC cost)."""

from __future__ import annotations

import copy
import queue
from collections.abc import Iterator
from typing import Any

import can
import can.interfaces.virtual as python_can_virtual
import pytest

from hil.buses import VirtualBus, fresh_virtual_channel, open_bus

FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "dlc", "data",
          "is_fd", "bitrate_switch", "error_state_indicator", "channel", "is_rx")


@pytest.fixture
def buses() -> Iterator[tuple[can.BusABC, can.BusABC, can.BusABC]]:
    """Ours (sender), ours (receiver) and python-can's own (receiver and reference sender), on
    one fresh channel."""
    ch = fresh_virtual_channel()
    ours, other = open_bus("virtual", ch), open_bus("virtual", ch)
    theirs = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
    try:
        yield ours, other, theirs
    finally:
        for b in (ours, other, theirs):
            b.shutdown()


def _fields(msg: can.Message) -> dict[str, Any]:
    return {f: getattr(msg, f) for f in FIELDS}


def _frames() -> list[can.Message]:
    return [can.Message(arbitration_id=0x181, data=b"\x01\x02\x03", is_extended_id=False,
                        channel="sender's"),
            can.Message(arbitration_id=0x1ABCDE, data=bytes(8), is_extended_id=True),
            can.Message(arbitration_id=0x701, is_remote_frame=True, dlc=1, is_extended_id=False),
            can.Message(arbitration_id=0x80, is_error_frame=True, is_extended_id=False),
            can.Message(arbitration_id=0x200, data=bytes(range(12)), is_fd=True,
                        bitrate_switch=True, error_state_indicator=True)]


def test_open_bus_gives_ours_on_python_cans_channels() -> None:
    """``open_bus("virtual")`` is our subclass of python-can's ``VirtualBus``."""
    bus = open_bus("virtual", fresh_virtual_channel())
    try:
        assert isinstance(bus, VirtualBus)
        assert isinstance(bus, python_can_virtual.VirtualBus)
    finally:
        bus.shutdown()


def test_each_receiver_gets_what_python_cans_bus_delivers(
        buses: tuple[can.BusABC, can.BusABC, can.BusABC]) -> None:
    """Every frame kind sent from ours arrives at ours and at python-can's with the fields that
    python-can's own bus gives the same frame sent from it (the reference), each receiver its own
    copy, stamped alike."""
    ours, other, theirs = buses
    for msg in _frames():
        ours.send(msg)
        got_other, got_theirs = other.recv(timeout=0), theirs.recv(timeout=0)
        theirs.send(msg)
        ref_ours, ref_other = ours.recv(timeout=0), other.recv(timeout=0)
        assert got_other is not None and got_theirs is not None
        assert ref_ours is not None and ref_other is not None
        assert _fields(got_other) == _fields(got_theirs) == _fields(ref_ours) == _fields(ref_other)
        assert got_other.timestamp == got_theirs.timestamp
        assert got_other is not got_theirs and got_other is not msg
        if msg.data:
            assert got_other.data is not got_theirs.data and got_other.data is not msg.data
    assert ours.recv(timeout=0) is None  # not its own frames (receive_own_messages=False)


def test_a_frame_changed_after_sending_is_not_changed_for_its_receivers(
        buses: tuple[can.BusABC, can.BusABC, can.BusABC]) -> None:
    """The copies do not share the sender's data: changing it later changes nothing received."""
    ours, other, theirs = buses
    msg = can.Message(arbitration_id=0x181, data=bytearray(b"\x01\x02"), is_extended_id=False)
    ours.send(msg)
    msg.data[0] = 0xFF
    for bus in (other, theirs):
        got = bus.recv(timeout=0)
        assert got is not None and bytes(got.data) == b"\x01\x02"


def test_sending_makes_no_deepcopy(buses: tuple[can.BusABC, can.BusABC, can.BusABC],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """No ``copy.deepcopy`` per receiver (python-can's send makes one per receiver)."""
    calls = []

    def counting(x: Any, memo: Any = None) -> Any:
        calls.append(x)
        return copy.deepcopy(x, memo)
    monkeypatch.setattr(python_can_virtual, "deepcopy", counting)
    ours, other, theirs = buses
    ours.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
    assert other.recv(timeout=0) is not None and theirs.recv(timeout=0) is not None
    assert calls == []
    theirs.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
    assert len(calls) == 2  # the reference does: the count sees deepcopies


def test_an_empty_poll_returns_none_without_the_queues_exception(
        buses: tuple[can.BusABC, can.BusABC, can.BusABC],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A poll (timeout 0) of an empty queue does not go through ``Queue.get`` (which raises
    ``queue.Empty``); a frame waiting is still read, a blocking wait still waits, and a bus shut
    down still refuses to be read."""
    ours, other, _ = buses
    assert isinstance(other, VirtualBus)
    gets = []
    real_get = other.queue.get

    def counting_get(*a: Any, **k: Any) -> Any:
        gets.append(a or k)
        return real_get(*a, **k)
    monkeypatch.setattr(other.queue, "get", counting_get)
    assert other.recv(timeout=0) is None
    assert other.recv(timeout=0.0) is None
    assert gets == []
    ours.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
    got = other.recv(timeout=0)
    assert got is not None and got.arbitration_id == 0x181 and len(gets) == 1
    assert other.recv(timeout=0.01) is None and len(gets) == 2  # a wait goes to the queue
    other.shutdown()
    with pytest.raises(can.CanOperationError):
        other.recv(timeout=0)


def test_a_full_receiver_is_reported_after_the_others_got_the_frame(
        buses: tuple[can.BusABC, can.BusABC, can.BusABC]) -> None:
    """As python-can's: a receiver whose queue is full makes ``send`` raise, the others still
    get the frame."""
    ours, other, theirs = buses
    assert isinstance(ours, VirtualBus)
    full: queue.Queue[can.Message] = queue.Queue(maxsize=1)
    full.put(can.Message())
    ours.channel.append(full)
    try:
        with pytest.raises(can.CanOperationError):
            ours.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False),
                      timeout=0.001)
    finally:
        ours.channel.remove(full)
    assert other.recv(timeout=0) is not None and theirs.recv(timeout=0) is not None


def test_no_channel_is_python_cans_default_channel() -> None:
    """``open_bus("virtual", None)`` joins the channel ``can.Bus(interface="virtual")`` joins
    without one."""
    ours = open_bus("virtual", None)
    theirs = can.Bus(interface="virtual", receive_own_messages=False)
    try:
        ours.send(can.Message(arbitration_id=0x181, data=b"\x01", is_extended_id=False))
        assert theirs.recv(timeout=0) is not None
    finally:
        ours.shutdown()
        theirs.shutdown()
