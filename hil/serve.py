"""``hil.serve``: the emulated axes and the plant in a background thread, for tools in this process.

::

    import canopen, hil

    with hil.serve("virtual", "commissioning") as rig:      # axes 1 and 2, paced to the wall clock
        network = canopen.Network()
        network.connect(interface="virtual", channel="commissioning")
        node = network.add_node(1, "protocol/icddr_axis.eds")
        node.nmt.state = "OPERATIONAL"
        print(node.sdo["Manufacturer device name"].raw)
        network.disconnect()

The thread advances the rig's virtual clock to the wall clock in small chunks (``chunk_s``) and
waits on the wall clock in between; with ``realtime=False`` it runs as fast as it can. A rig that
falls more than ``max_lag_s`` behind the wall clock is recorded in :attr:`Served.overruns` (the
tool facing it sees late answers). :meth:`Served.call` runs a function in the rig's thread between
two chunks, to inspect or disturb the world (for example to assert the external shutdown input).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

from hil.buses import node_buses
from hil.physical import RigParams
from hil.rig import Rig
from protocol.timing import TICK_HZ

T = TypeVar("T")


class Served:
    """Handle on a rig served in a background thread."""

    def __init__(self, rig: Rig, realtime: bool, chunk_s: float, max_lag_s: float) -> None:
        self.rig = rig
        self.realtime = realtime
        self.chunk_ticks = max(1, int(round(chunk_s * TICK_HZ)))
        self.max_lag_ticks = int(round(max_lag_s * TICK_HZ))
        self.overruns = 0  #: chunks that ended more than max_lag_s behind the wall clock
        self.max_lag_s = 0.0  #: worst lag seen [s]
        self.error: BaseException | None = None  #: what stopped the thread, if anything
        self._calls: queue.Queue[tuple[Callable[[Rig], Any], queue.Queue[Any]]] = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hil-serve", daemon=True)

    def call(self, fn: Callable[[Rig], T], timeout_s: float = 10.0) -> T:
        """Run ``fn(rig)`` in the rig's thread between two chunks and return its result."""
        reply: queue.Queue[Any] = queue.Queue(maxsize=1)
        self._calls.put((fn, reply))
        ok, value = reply.get(timeout=timeout_s)
        if not ok:
            raise value
        return value

    @property
    def time_s(self) -> float:
        return self.rig.time_s

    def _run(self) -> None:
        rig = self.rig
        t0 = time.monotonic() - rig.now / TICK_HZ
        try:
            while not self._stop.is_set():
                while not self._calls.empty():
                    fn, reply = self._calls.get_nowait()
                    try:
                        reply.put((True, fn(rig)))
                    except Exception as exc:  # handed back to the caller
                        reply.put((False, exc))
                if self.realtime:
                    wall = int((time.monotonic() - t0) * TICK_HZ)
                    if wall <= rig.now:
                        self._stop.wait((rig.now - wall + 1) / TICK_HZ)
                        continue
                    lag = wall - rig.now
                    if lag > self.max_lag_ticks:
                        self.overruns += 1
                    self.max_lag_s = max(self.max_lag_s, lag / TICK_HZ)
                    rig.advance_to(min(wall, rig.now + self.chunk_ticks))
                else:
                    rig.advance_to(rig.now + self.chunk_ticks)
        except BaseException as exc:  # recorded, and raised again when the context exits
            self.error = exc


#: how far :func:`warm_up` runs its throw-away rig [s of virtual time]: past boot-up, through the
#: batched cycles and the compiled quiet slices, so that every numba kernel is loaded
WARM_UP_S = 0.05
_warmed: set[tuple[Any, ...]] = set()


def warm_up(params: RigParams | None = None, node_ids: Sequence[int] = (1, 2)) -> None:
    """Load the numba kernels (the plant's, the quiet slices') by running a throw-away rig on a
    private in-process channel, once per process and robot. Without it the served rig's first
    step compiles them while its clock stands at 0 for a second or more of wall time (tools facing
    it time out), then catches up in a burst."""
    key = (repr(params), tuple(node_ids))
    if key in _warmed:
        return
    with node_buses("virtual", None, len(node_ids)) as buses:
        Rig(buses, params, seed=0, node_ids=node_ids).run_for(WARM_UP_S)
    _warmed.add(key)


@contextmanager
def serve(interface: str = "virtual", channel: str | None = None, seed: int = 0, realtime: bool = True,
          params: RigParams | None = None, node_ids: Sequence[int] = (1, 2), chunk_s: float = 0.0005,
          max_lag_s: float = 0.05) -> Iterator[Served]:
    """Serve the emulated axes on ``interface``/``channel`` until the block ends; they answer as
    soon as this returns (the compiled kernels are loaded first: :func:`warm_up`)."""
    warm_up(params, node_ids)
    with node_buses(interface, channel, len(node_ids)) as buses:
        rig = Rig(buses, params, seed=seed, node_ids=node_ids)
        served = Served(rig, realtime, chunk_s, max_lag_s)
        served._thread.start()
        try:
            yield served
        finally:
            served._stop.set()
            served._thread.join(timeout=10.0)
        if served.error is not None:
            raise served.error
