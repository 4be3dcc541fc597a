"""Immutable records the bus model emits: transmissions, error frames, state changes, counters.

All times are integer bit times since the bus model's origin (``_bits``); ``seq`` orders records of one
bus totally (it increases with commit order, which is time order).

The bus events (:class:`Transmission`, :class:`ErrorFrame`), one or more per frame on the bus, are named
tuples: immutable like the frozen dataclasses of the rarer records, and about six times cheaper to make.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass
from typing import NamedTuple

from hil.canbus.confinement import ErrorState

#: A node's name: any hashable (a string or an int in practice).
NodeName = Hashable


class Transmission(NamedTuple):
    """A frame sent without error.

    ``start_bits`` is its SOF, ``end_bits`` the end of its EOF (when transmitter and receivers take it as
    valid: the delivery instant), ``busy_until_bits`` the end of the following 3-bit intermission.
    ``delivery_tick`` is the first MSRC tick boundary at or after ``end_bits``.
    """

    seq: int
    sender: NodeName
    can_id: int
    data: bytes
    extended: bool
    remote: bool
    dlc: int
    submit_bits: int
    start_bits: int
    end_bits: int
    busy_until_bits: int
    delivery_tick: int
    attempts: int
    frame_seq: int

    @property
    def duration_bits(self) -> int:
        """SOF .. end of EOF, stuff bits included [bit times]."""
        return self.end_bits - self.start_bits

    @property
    def queueing_bits(self) -> int:
        """Submission to SOF [bit times]."""
        return self.start_bits - self.submit_bits


class ErrorFrame(NamedTuple):
    """An error on the bus: a destroyed frame (``sender`` set) or a disturbance of the idle bus.

    ``error_bits`` is the first bit of the error flag, ``end_bits`` the end of the error delimiter
    (flag 6 + delimiter 8 bits after ``error_bits``), ``busy_until_bits`` the end of the intermission.
    ``kind``: ``"crc"``, ``"bit"``, ``"ack"`` (no receiver acknowledged), ``"disturbance"`` (an
    :meth:`~hil.canbus.model.CanBusModel.error_frame_at` during a frame) or ``"idle"``.
    ``retransmit`` tells whether the frame stays queued (False in one-shot mode or when no frame was lost).
    """

    seq: int
    sender: NodeName | None
    can_id: int | None
    data: bytes
    extended: bool
    kind: str
    start_bits: int
    error_bits: int
    end_bits: int
    busy_until_bits: int
    active_flag: bool
    retransmit: bool
    attempts: int
    frame_seq: int | None

    @property
    def duration_bits(self) -> int:
        """Start of the destroyed frame (or disturbance) to the end of the error delimiter [bit times]."""
        return self.end_bits - self.start_bits


#: Anything that occupies the bus.
BusEvent = Transmission | ErrorFrame


@dataclass(frozen=True)
class StateChange:
    """A node's fault-confinement state changed at ``t_bits`` (counters after the change)."""

    seq: int
    t_bits: int
    node: NodeName
    old: ErrorState
    new: ErrorState
    tec: int
    rec: int
    cause: str


@dataclass(frozen=True)
class NodeStatus:
    """A snapshot of one node: state, counters, frames waiting, bus-off recovery progress."""

    node: NodeName
    state: ErrorState
    tec: int
    rec: int
    pending: int
    recovery_sequences: int
    sent: int
    received: int


@dataclass(frozen=True)
class BusCounters:
    """Cumulative counters since the bus was made.

    ``frame_busy_bits`` counts good frames SOF .. end of intermission; ``error_busy_bits`` counts the
    destroyed frame's start .. end of the error frame's intermission; ``busy_bits`` is their sum.
    """

    frames: int
    error_frames: int
    frame_busy_bits: int
    error_busy_bits: int
    busy_bits: int
    stuff_bits: int
