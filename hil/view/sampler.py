"""From the run to the page without the run ever waiting.

The :class:`FrameTap` is one more listener of the run's CAN log: it appends each frame to a
bounded queue and, every :data:`CHECK_EVERY` frames, looks at the wall clock; once a sample is
due (:data:`DEFAULT_RATE_HZ` a second) the :class:`Sampler` feeds at most
:data:`MAX_FEED_PER_SAMPLE` of the queued frames to the :class:`~hil.view.state.ViewState` and
publishes one snapshot to the :class:`Hub`, which writes it to every event stream without
blocking: a stream whose socket has not taken the previous snapshot yet skips this one (the
browser falls behind, the run never does).

All of it runs in the run's own thread, in bounded steps: at most rate x (frames per sample + one
snapshot), and at most :data:`DEFAULT_BUDGET` of the run thread's own CPU time (on a loaded
machine the page updates less often, the run is not slowed more). A sampler thread of its own
would cost a lockstep run more than its CPU time: every hand-over of Python's GIL between it and
the run waits for the OS to schedule the other thread, which on a loaded machine is milliseconds
(``benchmarks/bench_view.py`` measured 1.24x that way).

When the run makes more frames than a sample may feed, the oldest part is thinned (:data:`THINNED`,
:data:`DROPPED`; the frames left out are counted): the plots keep one point per step, and every
SDO transfer, state change and EMCY still shows.

Faults injected into a live rig come the same way: :meth:`Sampler.injected` (the rig's thread)
appends to a bounded queue and the next sample hands them to the state, so they ship with the
next snapshot.
"""

from __future__ import annotations

import errno
import json
import socket
import threading
import time
from collections import deque
from typing import Any

import can

from hil.view.state import INJECTION_ROWS, SERIES_STEP_S, ViewState
from protocol import messages as m
from protocol.errors import DecodeError

#: Snapshots per second of wall time, at most (the page's update rate).
DEFAULT_RATE_HZ = 10.0
#: The share of the run's own CPU time the samples may take, at most (a live run; a replay has no
#: run to protect): a sample due while they have used more waits until the run has caught up.
DEFAULT_BUDGET = 0.03
#: Frames fed to the state per sample, at most (the rest of the cyclic frames are dropped).
MAX_FEED_PER_SAMPLE = 200
#: The tap looks at the wall clock once per this many frames.
CHECK_EVERY = 32
#: Frames the tap holds between samples, at most (the oldest go first).
TAP_FRAMES = 50_000
#: Beyond the newest frames of a sample, the FEEDBACKs and STATUSes are thinned to one per node
#: per plot step (what the plots draw), the SYNCs too unless a MOVE waits for its start counter,
#: and the DEMANDs are dropped; everything else (SDO, NMT, heartbeats, EMCY, MOVE, CONTROL) is
#: always fed.
THINNED = (m.Feedback, m.Status)
DROPPED = (m.Demand,)
_KEEP, _THIN, _DROP, _SYNC = 0, 1, 2, 3


class Stream:
    """One browser's event stream: a non-blocking socket and what it has not yet taken."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.pending = b""
        self.skipped = 0  #: snapshots not sent because the previous one was still pending
        self.gone = threading.Event()
        self.lock = threading.Lock()

    def offer(self, event: bytes) -> None:
        """Send ``event`` unless the last one is still on its way (then it is skipped)."""
        with self.lock:
            if self.gone.is_set():
                return
            if self.pending:
                self._send(self.pending)
                if self.pending:
                    self.skipped += 1
                    return
            self._send(event)

    def _send(self, data: bytes) -> None:
        try:
            n = self.sock.send(data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EWOULDBLOCK):
                self.gone.set()
                self.pending = b""
                return
            n = 0
        self.pending = data[n:]


class Hub:
    """The newest snapshot (``data``, for ``/state`` and a new stream's first event) and the
    event streams it is pushed to."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.streams: list[Stream] = []
        self.seq = 0
        self.data = b""
        self.closed = threading.Event()

    def publish(self, doc: dict[str, Any]) -> None:
        body = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
        event = b"data: " + body + b"\n\n"
        with self._lock:
            self.seq += 1
            self.data = body
            streams = list(self.streams)
        for s in streams:
            s.offer(event)

    def add(self, stream: Stream) -> None:
        with self._lock:
            self.streams.append(stream)
            first = b"data: " + self.data + b"\n\n" if self.data else b""
        if first:
            stream.offer(first)

    def remove(self, stream: Stream) -> None:
        with self._lock:
            if stream in self.streams:
                self.streams.remove(stream)

    def close(self) -> None:
        self.closed.set()
        with self._lock:
            streams = list(self.streams)
        for s in streams:
            s.gone.set()


class Sampler:
    """Drains the tap into the state and publishes a snapshot (:meth:`step`), when due
    (:meth:`due`)."""

    def __init__(self, state: ViewState, hub: Hub, rate_hz: float = DEFAULT_RATE_HZ,
                 max_feed: int = MAX_FEED_PER_SAMPLE, budget: float | None = None) -> None:
        self.state, self.hub = state, hub
        self.period_s = 1.0 / rate_hz
        self.max_feed = max_feed
        self.budget = budget
        self._run_cpu0: float | None = None  #: the run thread's CPU clock at its first frame [s]
        self.frames: deque[can.Message] = deque(maxlen=TAP_FRAMES)
        #: injections not yet given to the state (deque's append and popleft are atomic: any thread)
        self.injections: deque[dict[str, Any]] = deque(maxlen=INJECTION_ROWS)
        self._kind: dict[int, int] = {}
        self._thinned_at: dict[int, float] = {}  #: can_id -> bus time of the last one fed [s]
        self._next_s = 0.0
        self.cpu_s = 0.0  #: CPU time the samples have taken [s]
        self.samples = 0
        self.last_s = 0.0  #: wall time of the last sample [s, time.monotonic]
        self._busy = threading.Lock()

    def _kind_of(self, msg: can.Message) -> int:
        cid = msg.arbitration_id
        kind = self._kind.get(cid)
        if kind is None:
            try:
                fr = m.decode(cid, msg.data)
            except DecodeError:
                fr = None
            kind = self._kind[cid] = (_THIN if isinstance(fr, THINNED)
                                      else _SYNC if isinstance(fr, m.Sync)
                                      else _DROP if isinstance(fr, DROPPED) else _KEEP)
        return kind

    def due(self) -> None:
        """A sample if one is due by the wall clock and the budget allows it (none if another
        thread is taking one: the run does not wait)."""
        now = time.monotonic()
        if now < self._next_s:
            return
        if self.budget is not None:
            run_cpu = time.thread_time()
            if self._run_cpu0 is None:
                self._run_cpu0 = run_cpu
            if self.cpu_s > self.budget * (run_cpu - self._run_cpu0):
                return
        self._next_s = now + self.period_s
        self.step(wait=False)

    def step(self, wait: bool = True) -> None:
        if not self._busy.acquire(blocking=wait):
            return
        try:
            self._step()
        finally:
            self._busy.release()

    def injected(self, entry: dict[str, Any]) -> None:
        """An injection for the next snapshot (:meth:`ViewState.injected`); any thread, never waits."""
        self.injections.append(entry)

    def _step(self) -> None:
        t0 = time.thread_time()
        self.last_s = time.monotonic()
        pending = self.injections
        for _ in range(len(pending)):
            self.state.injected(pending.popleft())
        q = self.frames
        n = len(q)
        batch = [q.popleft() for _ in range(n)]
        state = self.state
        cut = n - self.max_feed
        thinned_at = self._thinned_at
        for i, msg in enumerate(batch):
            if i < cut:
                kind = self._kind_of(msg)
                if kind == _DROP:
                    state.dropped += 1
                    continue
                if kind == _SYNC:
                    kind = _KEEP if state.waits_for_sync() else _THIN
                if kind == _THIN:
                    cid, t = msg.arbitration_id, msg.timestamp
                    if t - thinned_at.get(cid, -1e300) < SERIES_STEP_S:
                        state.dropped += 1
                        continue
                    thinned_at[cid] = t
            state.feed(msg.timestamp, msg.arbitration_id, bytes(msg.data))
        self.hub.publish(state.snapshot())
        self.samples += 1
        self.cpu_s += time.thread_time() - t0


class FrameTap:
    """A CAN log listener (``tap(msg)``) for the view, called in the run's thread."""

    def __init__(self, sampler: Sampler) -> None:
        self.sampler = sampler
        self._append = sampler.frames.append
        self._count = 0

    def __call__(self, msg: can.Message) -> None:
        self._append(msg)
        self._count += 1
        if self._count >= CHECK_EVERY:
            self._count = 0
            self.sampler.due()

    def add(self, t_s: float, can_id: int, data: bytes) -> None:
        """A frame that is not a ``can.Message`` (tests)."""
        self(can.Message(timestamp=t_s, arbitration_id=can_id, data=data))


class IdleSampler:
    """A sample now and then while no frames come (a rig waiting for its master, a log's pause):
    a thread that wakes every ``idle_s`` and samples only if nothing did for that long."""

    def __init__(self, sampler: Sampler, idle_s: float = 1.0) -> None:
        self.sampler, self.idle_s = sampler, idle_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="hil-view-idle", daemon=True)

    def _loop(self) -> None:
        queued = -1
        while not self._stop.wait(self.idle_s):
            now_queued = len(self.sampler.frames)
            if now_queued == queued and time.monotonic() - self.sampler.last_s >= self.idle_s:
                self.sampler.step(wait=False)  # no frame came for a while: nothing to slow
            queued = now_queued

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def is_alive(self) -> bool:
        return self._thread.is_alive()


def sleep_until_interrupted() -> None:
    """Keep the page up after the run, until Ctrl-C."""
    while True:
        time.sleep(3600)
