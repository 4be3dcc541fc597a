"""The bus model's shortcuts give what the straightforward computation gives.

* A plan kept across a submission (a frame queued after the planned SOF cannot take part in that
  arbitration) : the same events as with every submission known up front (the model's laziness
  contract, module docstring of ``hil.canbus.model``).
* The receivers kept per sender: a node attached later acknowledges from then on.
* The table-driven stuff counter: the explicit run counter, on integers with leading zeros.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from hil.canbus import CanBusModel, ErrorFrame, Transmission
from hil.canbus.bits import stuff, stuff_count_int
from hil.canbus.records import BusEvent

NODES = (0, 1, 2)

submission = st.tuples(st.sampled_from(NODES), st.integers(0, 1500), st.integers(0, 0x7FF),
                       st.binary(max_size=8), st.booleans())
Sub = tuple[int, int, int, bytes, bool]


def new_bus(disturbances: list[int], corrupt: int, passive: set[int]) -> CanBusModel:
    """A bus with disturbances, corrupted transmissions and error-passive nodes (which wait 8 bit
    times after each of their frames: suspend transmission)."""
    bus = CanBusModel(NODES)
    bus.corrupt_next(count=corrupt)
    for d in disturbances:
        bus.error_frame_at(d)
    for node in sorted(passive):
        bus.set_counters(node, 130, 0)
    return bus


def upfront(subs: list[Sub], disturbances: list[int], corrupt: int, passive: set[int]) -> list[BusEvent]:
    """The reference: every submission and disturbance known before the bus runs."""
    bus = new_bus(disturbances, corrupt, passive)
    for node, t, can_id, data, ext in subs:
        bus.submit(node, t, can_id, data, extended=ext)
    return bus.run_events_until(100_000)


def as_they_come(subs: list[Sub], disturbances: list[int], corrupt: int,
                 passive: set[int]) -> list[BusEvent]:
    """The same traffic in lockstep: the bus runs up to each submission, is asked for its next event
    (so that it holds a plan), then gets the frame."""
    bus = new_bus(disturbances, corrupt, passive)
    events: list[BusEvent] = []
    for node, t, can_id, data, ext in sorted(subs, key=lambda s: s[1]):
        events += bus.run_events_until(t)
        bus.next_event_time()
        bus.submit(node, t, can_id, data, extended=ext)
        bus.next_event_time()
    return events + bus.run_events_until(100_000)


@settings(max_examples=200, deadline=None)
@given(st.lists(submission, max_size=20), st.lists(st.integers(0, 3000), max_size=3),
       st.integers(0, 3), st.sets(st.sampled_from(NODES)))
def test_lockstep_submissions_equal_upfront(subs: list[Sub], disturbances: list[int],
                                            corrupt: int, passive: set[int]) -> None:
    """Frames submitted one by one, the bus holding a plan each time, give the events of the bus
    that knew them all: same winners, instants, errors and retransmissions."""
    subs = sorted(subs, key=lambda s: s[1])  # the same call order for equal instants
    assert (as_they_come(subs, disturbances, corrupt, passive)
            == upfront(subs, disturbances, corrupt, passive))


def test_same_instant_contender_takes_part() -> None:
    """Hand case: node 1 queues 0x200 at bit 100 (the bus plans it), node 2 queues 0x100 at the
    same bit: 0x100 wins the arbitration at 100, 0x200 follows it."""
    bus = CanBusModel(NODES)
    bus.submit(1, 100, 0x200, b"\x01")
    assert bus.next_event_time() is not None
    bus.submit(2, 100, 0x100, b"\x02")
    txs = bus.run_until(10_000)
    assert [(t.can_id, t.start_bits) for t in txs] == [(0x100, 100), (0x200, txs[0].busy_until_bits)]


def test_suspended_node_waits_out_the_arbitration() -> None:
    """Hand case: error-passive node 1 sends a frame; node 2 queues 0x200 when the bus goes idle (the
    bus plans it); node 1 queues 0x001 at that same bit, but is suspended 8 bit times after its own
    frame: 0x200 goes first although 0x001 has the higher priority."""
    bus = CanBusModel(NODES)
    bus.set_counters(1, 130, 0)
    bus.submit(1, 0, 0x300, b"")
    end = bus.next_event_time()
    assert end is not None
    (first,) = bus.run_until(end)
    idle = first.busy_until_bits
    bus.submit(2, idle, 0x200, b"")
    assert bus.next_event_time() is not None
    bus.submit(1, idle, 0x001, b"")
    txs = bus.run_until(10_000)
    assert [(t.can_id, t.start_bits) for t in txs] == [(0x200, idle), (0x001, txs[0].busy_until_bits)]


def test_later_submission_keeps_the_frame_on_the_bus() -> None:
    """Hand case: 0x200 queued at bit 100, 0x100 one bit later: 0x200 has started, it goes first."""
    bus = CanBusModel(NODES)
    bus.submit(1, 100, 0x200, b"\x01")
    first = bus.next_event_time()
    bus.submit(2, 101, 0x100, b"\x02")
    assert bus.next_event_time() == first
    assert [t.can_id for t in bus.run_until(10_000)] == [0x200, 0x100]


def test_node_attached_later_acknowledges() -> None:
    """A node alone gets ACK errors; once a second node is attached its frame is acknowledged."""
    bus = CanBusModel(["a"])
    bus.submit("a", 0, 0x123, b"")
    lone = bus.run_events_until(200)
    assert lone and all(isinstance(e, ErrorFrame) and e.kind == "ack" for e in lone)
    bus.add_node("b")
    after = bus.run_events_until(2_000)
    assert isinstance(after[-1], Transmission) and after[-1].can_id == 0x123
    assert bus.status("b").received == 1


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 140).flatmap(lambda n: st.tuples(st.just(n), st.integers(0, (1 << n) - 1))))
def test_stuff_count_int_matches_stuffing(case: tuple[int, int]) -> None:
    """Stuff bits of an ``n``-bit integer (leading zeros included) = what :func:`stuff` inserts."""
    nbits, value = case
    bits = format(value, f"0{nbits}b")
    assert stuff_count_int(value, nbits) == len(stuff(bits)) - nbits


def test_stuff_count_int_hand_counts() -> None:
    """Hand counts: 25 zeros carry 5 stuff bits (after zeros 5, 10, 15, 20, 25 with the stuff ones
    starting no run of ones); 0b0000011110000 (13 bits) carries 3; 4 bits carry none."""
    assert stuff_count_int(0, 25) == 5
    assert stuff_count_int(0b0000011110000, 13) == 3
    assert stuff_count_int(0, 4) == 0
