"""From the run to the page without the run ever waiting: the :class:`FrameTap` is the run's CAN
log listener (one ``deque.append`` per frame, bounded: when nobody drains it the oldest frames go),
and the :class:`Sampler` thread drains it at a bounded rate, feeds a bounded number of frames per
sample to the :class:`~hil.view.state.ViewState` and publishes one snapshot per sample to the
:class:`Hub`, which keeps only the newest (a slow browser skips snapshots, it never queues them).

When the run makes more frames than a sample may feed, the cyclic ones (SYNC and the PDOs of every
SYNC) of the oldest part are dropped and counted; the others (SDO, NMT, heartbeats, EMCY, MOVE,
CONTROL) are always fed, so every SDO transfer still shows. The sampler's work per second is thus
bounded by rate x frames per sample, whatever the run's speed.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from typing import Any

import can

from hil.view.state import ViewState
from protocol import messages as m
from protocol.errors import DecodeError

#: Snapshots per second of wall time (the page's update rate).
DEFAULT_RATE_HZ = 10.0
#: Frames fed to the state per sample, at most (the rest of the cyclic frames are dropped).
MAX_FEED_PER_SAMPLE = 200
#: The frames a sample may drop: those of every SYNC (heartbeats are kept: their intervals are
#: the heartbeat jitter).
DROPPABLE = (m.Sync, m.Feedback, m.Status, m.Demand)
#: Frames the tap holds when nobody drains it (the oldest go first).
TAP_FRAMES = 50_000


class FrameTap:
    """A CAN log listener (``tap(msg)``) for the view: costs the run one append per frame."""

    def __init__(self, maxlen: int = TAP_FRAMES) -> None:
        self.frames: deque[can.Message] = deque(maxlen=maxlen)
        self.append = self.frames.append

    def __call__(self, msg: can.Message) -> None:
        self.append(msg)

    def add(self, t_s: float, can_id: int, data: bytes) -> None:
        """A frame that is not a ``can.Message`` (tests, the replay)."""
        self.append(can.Message(timestamp=t_s, arbitration_id=can_id, data=data))


class Hub:
    """The newest snapshot, as the bytes of one server-sent event; readers wait for a newer one."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.seq = 0
        self.data = b""
        self.closed = False

    def publish(self, doc: dict[str, Any]) -> None:
        body = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
        with self._cond:
            self.seq += 1
            self.data = body
            self._cond.notify_all()

    def wait_newer(self, seq: int, timeout_s: float) -> tuple[int, bytes]:
        with self._cond:
            self._cond.wait_for(lambda: self.seq > seq or self.closed, timeout_s)
            return self.seq, self.data

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()


class Sampler:
    """The thread between tap and hub (``start``/``stop``; ``step`` does one sample)."""

    def __init__(self, tap: FrameTap, state: ViewState, hub: Hub, rate_hz: float = DEFAULT_RATE_HZ,
                 max_feed: int = MAX_FEED_PER_SAMPLE) -> None:
        self.tap, self.state, self.hub = tap, state, hub
        self.period_s = 1.0 / rate_hz
        self.max_feed = max_feed
        self._cyclic: dict[int, bool] = {}
        self.cpu_s = 0.0  #: CPU time the sampler thread has used [s]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="hil-view-sampler", daemon=True)

    def _is_cyclic(self, msg: can.Message) -> bool:
        cid = msg.arbitration_id
        cyc = self._cyclic.get(cid)
        if cyc is None:
            try:
                cyc = isinstance(m.decode(cid, msg.data), DROPPABLE)
            except DecodeError:
                cyc = False
            self._cyclic[cid] = cyc
        return cyc

    def step(self) -> None:
        q = self.tap.frames
        n = len(q)
        batch = [q.popleft() for _ in range(n)]
        state = self.state
        cut = n - self.max_feed
        for i, msg in enumerate(batch):
            if i < cut and self._is_cyclic(msg):
                state.dropped += 1
                continue
            state.feed(msg.timestamp, msg.arbitration_id, bytes(msg.data))
        self.hub.publish(state.snapshot())

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            t0 = time.thread_time()
            self.step()
            self.cpu_s += time.thread_time() - t0
        self.step()  # the last frames, and the end

    def start(self) -> None:
        self._thread.start()

    def stop(self, done: bool = True) -> None:
        """Take the last frames; ``done`` marks the run finished on the page."""
        self.state.done = done
        self._stop.set()
        self._thread.join()


def sleep_until_interrupted() -> None:
    """Keep the page up after the run, until Ctrl-C."""
    while True:
        time.sleep(3600)
