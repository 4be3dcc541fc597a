"""A view for one run or replay: tap, state, sampler, hub and server, started and stopped together."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, TextIO

from hil.view.sampler import DEFAULT_BUDGET, DEFAULT_RATE_HZ, FrameTap, Hub, IdleSampler, Sampler
from hil.view.server import DEFAULT_HOST, ViewServer
from hil.view.state import ViewState

if TYPE_CHECKING:
    from hil.live_faults import Injection


class View:
    """``tap`` is the run's CAN log listener; the page is at ``url``."""

    def __init__(self, source: str, host: str = DEFAULT_HOST, port: int = 0,
                 rate_hz: float = DEFAULT_RATE_HZ, budget: float | None = DEFAULT_BUDGET) -> None:
        self.state = ViewState(source)
        self.hub = Hub()
        self.sampler = Sampler(self.state, self.hub, rate_hz, budget=budget)
        self.tap = FrameTap(self.sampler)
        self.idle = IdleSampler(self.sampler)
        self.server = ViewServer(self.hub, host, port)
        self.url = self.server.url
        self._injections = 0

    def injected(self, ev: Injection) -> None:
        """A fault injected into the live rig, or a clear (a :class:`hil.live_faults.LiveFaults`
        listener, called in the rig's thread): listed on the page from the next snapshot on. It
        only appends to a bounded queue, so the rig never waits on the view."""
        self._injections += 1
        params: dict[str, Any] = {k: v for k, v in ev.fault.items() if k != "kind"}
        self.sampler.injected({
            "n": self._injections, "t_s": ev.time_s, "tick": ev.tick, "command": ev.command,
            "kind": ev.fault.get("kind"), "params": params,
            "window_s": None if ev.window_s is None else list(ev.window_s),
            "open_ended": ev.command == "inject" and "until_s" not in ev.fault})

    def start(self) -> View:
        self.sampler.step()  # the page has a snapshot from its first request
        self.idle.start()
        self.server.start()
        return self

    def finish(self) -> None:
        """The run is over: the last frames in, the page marked done (it stays served)."""
        if self.idle.is_alive():
            self.idle.stop()
        self.state.done = True
        self.sampler.step()

    def close(self) -> None:
        if self.idle.is_alive():
            self.idle.stop()
        self.server.stop()


@contextmanager
def serving(source: str, host: str, port: int, out: TextIO = sys.stderr,
            rate_hz: float = DEFAULT_RATE_HZ, budget: float | None = DEFAULT_BUDGET
            ) -> Iterator[View]:
    """A started view, its address printed on ``out``; closed on leaving (``budget``: None for a
    replay, which has no run to protect)."""
    view = View(source, host, port, rate_hz, budget).start()
    print(f"view: {view.url} ({source})", file=out, flush=True)
    try:
        yield view
    finally:
        view.close()
