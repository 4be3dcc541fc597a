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

``hil.serve(..., profile="generic")`` serves the axes as CiA 402 drives as vendors ship them
(``protocol/generic_axis.eds``; SPEC.md, "The generic profile"), with ``boot_ms`` and
``transition_ms`` their boot-up time and 402 transition latency.

The thread advances the rig's virtual clock to the wall clock in small chunks (``chunk_s``) and
waits on the wall clock in between; with ``realtime=False`` it runs as fast as it can. A rig that
falls more than ``max_lag_s`` behind the wall clock (a starved thread on a busy machine) is
recorded in :attr:`Served.overruns` (the tool facing it sees late answers), and its clock slips to
``max_lag_s`` behind instead of racing to catch up: the tool's periodic frames (its heartbeat)
keep their spacing in virtual time, so the emulated axes do not fault on the machine's load.
:meth:`Served.call` runs a function in the rig's thread between two chunks, to inspect or disturb
the world (for example to assert the external shutdown input).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, TypeVar

from hil.buses import node_buses
from hil.physical import RigParams
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    # the rig (the plant's compiled kernels, the firmware) is imported when a rig is served, not
    # with ``hil``: every pytest run loads the package's plugin (hil.pytest_plugin), and every
    # ``python -m hil`` command the package, most of them without serving anything
    from hil.rig import Rig

T = TypeVar("T")


def slip_ticks(now: int, wall: int, max_lag_ticks: int) -> int:
    """How far the served rig's clock slips [ticks] when at virtual time ``now`` the wall clock
    says ``wall``: what its lag exceeds ``max_lag_ticks`` by. It slips rather than catch up in a
    burst, in which the tool's periodic frames (its heartbeat) would be virtual seconds apart."""
    return max(0, wall - now - max_lag_ticks)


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
                    slipped = slip_ticks(rig.now, wall, self.max_lag_ticks)
                    if slipped:
                        self.overruns += 1
                        t0 += slipped / TICK_HZ
                        wall -= slipped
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
    from hil.rig import Rig

    key = (repr(params), tuple(node_ids))
    if key in _warmed:
        return
    with node_buses("virtual", None, len(node_ids)) as buses:
        Rig(buses, params, seed=0, node_ids=node_ids).run_for(WARM_UP_S)
    _warmed.add(key)


@contextmanager
def serve(interface: str = "virtual", channel: str | None = None, seed: int = 0, realtime: bool = True,
          params: RigParams | None = None, node_ids: Sequence[int] = (1, 2), chunk_s: float = 0.0005,
          max_lag_s: float = 0.05, profile: str = "icddr", boot_ms: int | None = None,
          transition_ms: int | None = None) -> Iterator[Served]:
    """Serve the emulated axes on ``interface``/``channel`` until the block ends; ``profile`` is
    "icddr" (the default) or "generic" (with its boot-up time and 402 transition latency [ms]).
    They answer as soon as this returns (the compiled kernels are loaded first: :func:`warm_up`)."""
    from hil.rig import Rig, axis_factory

    axis_factory(profile, boot_ms, transition_ms)  # a bad value: ValueError before any bus opens
    warm_up(params, node_ids)
    with node_buses(interface, channel, len(node_ids)) as buses:
        rig = Rig(buses, params, seed=seed, node_ids=node_ids, profile=profile, boot_ms=boot_ms,
                  transition_ms=transition_ms)
        served = Served(rig, realtime, chunk_s, max_lag_s)
        served._thread.start()
        try:
            yield served
        finally:
            served._stop.set()
            served._thread.join(timeout=10.0)
        if served.error is not None:
            raise served.error
