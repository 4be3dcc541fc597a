"""A run of slices at once: what ``stop - start`` calls of :meth:`AxisFirmware.tick` do, without the
per-tick overhead, for a rig that batches a 16-slice cycle (``hil.rig``).

The tick's fixed work collapses where the firmware's semantics allow it:

* the hardware watchdog: each slice decrements it and Safety reloads it, so it stays at its reload
  value (it cannot trip while the table runs);
* Safety: with the watchdog untripped it acts only on Dangerflag or the external shutdown input, so
  it is called in the slices where either is set;
* Sequencer: TC and ``now`` are set before each slice whose tasks use them, and at the end;
* slices with no task but Actuation (4, 6, 12) and spare slices (7, 11) cost a few operations.

Everything else runs the tasks of ``axis_fw.tasks`` themselves, in the order of the slice table.

What a rig needs to batch the plant: at each even slice (the plant steps after it, on the duties the
board then shows), the run checks :attr:`Board.changes` against ``mark``, the value when the rig
planned the cycle's duties from the SMPV buffer. From the first change on, it records the real
duties of each interval (``(interval, duties)`` in ``dirty``) so the rig can redo the plant exactly.
Frames sent are attributed to their slice (``marks``: (slice, len(tx) after it)); frames received
are delivered before their slice, stamped as the per-tick loop stamps them.

:func:`segments` cuts the cycle where a task that may change the outputs (:data:`CHANGES_OUTPUTS`)
is followed by one that may read the resolver, so that the rig can check both axes' duties before
any task reads a position that depends on them. ``tests/test_fast_paths.py`` checks the batched
rig against the tick-by-tick one: byte-identical logs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from axis_fw import tasks
from axis_fw.board import WATCHDOG_TICKS
from axis_fw.schedule import SLICE_TABLE
from axis_fw.tasks import write_set
from protocol.timing import SLICES_PER_CYCLE

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware

#: Tasks that may read the resolver (GetMode through an NMT reset's power-up).
READS_PLANT: frozenset[str] = frozenset({"read_resolver", "get_mode"})
#: Tasks that may change the outputs the plant sees (a fault, a drive event, an NMT command):
#: GetMode (NMT, CONTROL, SDO writes, heartbeat and demand timeouts) and Application (following
#: error, the end of a stop's hold, commissioning). The others (GetData, SendData, ReadResolver,
#: ProcessReadings, SetLimits, PhaseDemands, Actuation, frame delivery) never do;
#: ``tests/test_fast_paths.py`` checks it over fault scenarios, and the rig raises if it is broken.
CHANGES_OUTPUTS: frozenset[str] = frozenset({"get_mode", "application"})

Duties = tuple[float, float, float] | None
#: (slice, can_id, data): a frame delivered just before a slice of the run
Delivery = tuple[int, int, bytes]


def segments(table: Sequence[Sequence[str]] = SLICE_TABLE) -> tuple[tuple[int, int], ...]:
    """(start, stop) runs of slices covering the cycle, cut before every slice that may read the
    plant after one that may have changed the outputs: within a segment, no task reads a position
    that depends on a change made in the same segment."""
    cuts = [0]
    risky = False
    for s, group in enumerate(table):
        if s and risky and READS_PLANT & set(group):
            cuts.append(s)
            risky = False
        if CHANGES_OUTPUTS & set(group):
            risky = True
    return tuple(zip(cuts, cuts[1:] + [len(table)]))


def last_read(a: int, z: int, table: Sequence[Sequence[str]] = SLICE_TABLE) -> int:
    """The last slice of ``a .. z - 1`` that may read the plant (-1 if none)."""
    return max((s for s in range(a, z) if READS_PLANT & set(table[s])), default=-1)


#: The cycle's segments for the slice table: ``((0, 5), (5, 16))``, cut after GetMode.
SEGMENTS: tuple[tuple[int, int], ...] = segments()


def bound_table(fw: AxisFirmware) -> tuple[tuple[Callable[[], None], ...], ...]:
    """Per slice, the bound tasks other than Actuation (which the run inlines)."""
    return tuple(tuple(task for name, task in zip(group, bound) if name != "actuation")
                 for group, bound in zip(SLICE_TABLE, fw._table))


Step = tuple[int, int, int, tuple[Callable[[], None], ...]]


def _quick(fw: AxisFirmware, name: str, task: Callable[[], None]) -> Callable[[], None]:
    """``task``, or a stand-in that skips it when it would find nothing to do: GetData with an
    empty fast mailbox, SendData with no SYNC pending and the heartbeat not due (exactly the
    conditions under which those tasks do nothing)."""
    mail = fw.mail
    if name == "get_data":
        fast = mail.fast

        def get_data() -> None:
            if fast:
                task()
        return get_data
    if name == "send_data":
        def send_data() -> None:
            if fw._sync_pending is not None or fw.now >= fw.hb.next_due:
                task()
        return send_data
    return task


def bound_steps(fw: AxisFirmware) -> dict[tuple[int, int], tuple[tuple[Step, ...], int]]:
    """Per run (start, stop) within a segment: the slices with tasks other than Actuation, as
    (slice, TC after the Sequencer, SMPV set written or -1, bound tasks), and the run's last SMPV
    set (or -1)."""
    table = tuple(tuple(_quick(fw, name, task) for name, task in zip(group, bound) if name != "actuation")
                  for group, bound in zip(SLICE_TABLE, fw._table))
    out = {}
    for sa, sz in SEGMENTS:
        for a in range(sa, sz):
            for z in range(a + 1, sz + 1):
                steps = tuple((s, (s + 1) & 15, -1 if s & 1 else s >> 1, table[s])
                              for s in range(a, z) if table[s])
                evens = [s >> 1 for s in range(a, z) if not s & 1]
                out[(a, z)] = (steps, evens[-1] if evens else -1)
    return out


def can_batch(fw: AxisFirmware, slice_: int = 0) -> bool:
    """At ``slice_`` of the cycle, with nothing that the run does not model: no stall, watchdog
    untripped, no Safety condition pending."""
    b = fw.board
    return (fw.tc == slice_ and fw._stall_ticks == 0 and not b.watchdog_tripped
            and b.watchdog_count > 1 and not fw.dangerflag and not b.external_shutdown)


def run_slices(fw: AxisFirmware, start: int, stop: int, base: int, mark: int,
               deliveries: Sequence[Delivery], dirty: list[tuple[int, Duties]],
               marks: list[tuple[int, int]]) -> int:
    """Run slices ``start .. stop - 1`` (within one segment, :data:`SEGMENTS`) of the cycle that
    began at tick ``base`` (slice s runs at ``now = base + s + 1``); ``fw.tc`` must be ``start``
    and :func:`can_batch` true. Returns the slice after the last one run: ``stop``, or less when an
    NMT reset restarted the task table (the caller goes on tick by tick).

    The quiet case (no frame to deliver, no Safety condition, nothing changing the outputs) runs
    only the slices with tasks; from the first event on, the rest goes slice by slice."""
    b = fw.board
    if deliveries or fw.dangerflag or b.external_shutdown or dirty or b.changes != mark:
        return _run_careful(fw, start, stop, base, mark, deliveries, dirty, marks)
    steps, k_end = fw._bsteps[(start, stop)]
    msrc = b.msrc
    tx = fw.tx
    n_tx = len(tx)
    if start == 0:
        fw._smb_front, fw._smb_back = fw._smb_back, fw._smb_front
    for s, tc, k, group in steps:
        fw.now = base + s + 1
        fw.tc = tc
        if k >= 0:
            write_set(msrc, fw._smb_front, k)
        for task in group:
            task()
        if len(tx) != n_tx:
            n_tx = len(tx)
            marks.append((s, n_tx))
        if b.changes != mark or fw.dangerflag or b.external_shutdown or fw.tc != tc:
            if k >= 0:
                dirty.append((k, b.duties()))
            if fw.tc != tc:  # NMT RESET_NODE: power-up restarted the table
                b.watchdog_count = WATCHDOG_TICKS
                return s + 1
            return _run_careful(fw, s + 1, stop, base, mark, (), dirty, marks)
    if k_end >= 0:
        write_set(msrc, fw._smb_front, k_end)
    fw.now = base + stop
    fw.tc = stop & (SLICES_PER_CYCLE - 1)
    b.watchdog_count = WATCHDOG_TICKS
    return stop


def _run_careful(fw: AxisFirmware, start: int, stop: int, base: int, mark: int,
                 deliveries: Sequence[Delivery], dirty: list[tuple[int, Duties]],
                 marks: list[tuple[int, int]]) -> int:
    """:func:`run_slices` slice by slice: deliveries, Safety, Actuation and duty records in every
    slice."""
    b = fw.board
    table = fw._btable
    msrc = b.msrc
    tx = fw.tx
    n_tx = len(tx)
    d_i = 0
    n_del = len(deliveries)
    for s in range(start, stop):
        tc = (s + 1) & 15
        while d_i < n_del and deliveries[d_i][0] == s:
            fw.now = base + s
            _, can_id, data = deliveries[d_i]
            fw.on_frame(can_id, data)
            d_i += 1
        group = table[s]
        if group or fw.dangerflag or b.external_shutdown:
            fw.now = base + s + 1
            fw.tc = tc
            if fw.dangerflag or b.external_shutdown:
                tasks.safety(fw)
        if not s & 1:  # Actuation, inlined (tasks.actuation)
            k = s >> 1
            if k == 0:
                fw._smb_front, fw._smb_back = fw._smb_back, fw._smb_front
            write_set(msrc, fw._smb_front, k)
        for task in group:
            task()
        if not s & 1 and (dirty or b.changes != mark):
            dirty.append((s >> 1, b.duties()))
        if len(tx) != n_tx:
            n_tx = len(tx)
            marks.append((s, n_tx))
        if group and fw.tc != tc:  # NMT RESET_NODE: power-up restarted the table
            b.watchdog_count = WATCHDOG_TICKS
            return s + 1
    fw.now = base + stop
    fw.tc = stop & (SLICES_PER_CYCLE - 1)
    b.watchdog_count = WATCHDOG_TICKS
    return stop
