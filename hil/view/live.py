"""A view for one run or replay: tap, state, sampler, hub and server, started and stopped together."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

from hil.view.sampler import DEFAULT_RATE_HZ, FrameTap, Hub, Sampler
from hil.view.server import DEFAULT_HOST, ViewServer
from hil.view.state import ViewState


class View:
    """``tap`` is the run's CAN log listener; the page is at ``url``."""

    def __init__(self, source: str, host: str = DEFAULT_HOST, port: int = 0,
                 rate_hz: float = DEFAULT_RATE_HZ) -> None:
        self.tap = FrameTap()
        self.state = ViewState(source)
        self.hub = Hub()
        self.sampler = Sampler(self.tap, self.state, self.hub, rate_hz)
        self.server = ViewServer(self.hub, host, port)
        self.url = self.server.url

    def start(self) -> View:
        self.sampler.step()  # the page has a snapshot from its first request
        self.sampler.start()
        self.server.start()
        return self

    def finish(self) -> None:
        """The run is over: the last frames in, the page marked done (it stays served)."""
        self.sampler.stop(done=True)

    def close(self) -> None:
        if not self.state.done:
            self.sampler.stop(done=False)
        self.server.stop()


@contextmanager
def serving(source: str, host: str, port: int, out: TextIO = sys.stderr,
            rate_hz: float = DEFAULT_RATE_HZ) -> Iterator[View]:
    """A started view, its address printed on ``out``; closed on leaving."""
    view = View(source, host, port, rate_hz).start()
    print(f"view: {view.url} ({source})", file=out, flush=True)
    try:
        yield view
    finally:
        view.close()
