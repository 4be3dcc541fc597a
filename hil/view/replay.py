"""A CAN log replayed into a view's tap, paced to the wall clock (python-can's readers: the
candump ``.log`` the project writes, and ``.asc``)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import can

#: Log formats the replay reads.
REPLAY_EXTENSIONS: tuple[str, ...] = (".log", ".asc")


def check_log(path: str) -> None:
    """A one-line error before any work: the file exists, has a readable format and a frame."""
    p = Path(path)
    if p.suffix.lower() not in REPLAY_EXTENSIONS:
        raise ValueError(f"--log: unsupported extension {p.suffix!r} in {path!r}; accepted: "
                         f"{', '.join(REPLAY_EXTENSIONS)}")
    if not p.is_file():
        raise ValueError(f"--log: no such file: {path}")
    try:
        first = next(iter(can.LogReader(path)), None)
    except Exception as exc:  # python-can's readers raise anything on a file they cannot parse
        raise ValueError(f"--log: cannot read {path} as a CAN log: {exc}") from None
    if first is None:
        raise ValueError(f"--log: no CAN frames in {path}")


def replay(path: str, sink: Callable[[can.Message], None], speed: float,
           stop: threading.Event | None = None) -> int:
    """Hand every frame of ``path`` to ``sink`` when the wall clock reaches its time stamp (at
    ``speed`` x real time); returns the frames replayed (fewer if ``stop`` is set)."""
    stop = stop or threading.Event()
    wall0 = time.monotonic()
    t0: float | None = None
    n = 0
    for msg in can.LogReader(path):
        if msg.is_error_frame:
            continue
        if t0 is None:
            t0 = msg.timestamp
        due = wall0 + (msg.timestamp - t0) / speed
        ahead = due - time.monotonic()
        if ahead > 0 and stop.wait(ahead):
            break
        sink(msg)
        n += 1
    return n
