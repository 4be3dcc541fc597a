"""One status line on a terminal: phase, progress, virtual time, frames, the estimate so far.

It is redrawn in place (carriage return) on stderr, at most every :attr:`StatusLine.min_interval_s`
of wall time, and only if the stream is a terminal: piped or redirected output stays clean, and
``--quiet`` switches it off altogether.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Sequence
from typing import TextIO


class StatusLine:
    def __init__(self, stream: TextIO | None = None, enabled: bool = True,
                 min_interval_s: float = 0.1) -> None:
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = enabled and bool(isatty and isatty())
        self.min_interval_s = min_interval_s
        self._last = 0.0
        self._estimate: Sequence[float] | None = None
        self._drawn = False

    def update(self, phase: str, fraction: float, virtual_s: float, frames: int | None,
               estimate: Sequence[float] | None = None, force: bool = False) -> None:
        if not self.enabled:
            return
        if estimate is not None:
            self._estimate = estimate
        now = time.monotonic()
        if not force and now - self._last < self.min_interval_s:
            return
        self._last = now
        parts = [f"{phase} {100 * fraction:3.0f} %", f"t = {virtual_s:6.1f} s"]
        if frames is not None:
            parts.append(f"{frames} frames")
        if self._estimate is not None:
            parts.append("Θ ≈ " + " ".join(f"{v:.0f}" for v in self._estimate))
        line = " | ".join(parts)
        width = shutil.get_terminal_size((100, 20)).columns - 1
        self.stream.write("\r" + line[:width].ljust(width))
        self.stream.flush()
        self._drawn = True

    def show(self, text: str, force: bool = False) -> None:
        """A free-text status (a command's step: ``check 12/40: sdo.segmented``), drawn as
        :meth:`update` draws its line."""
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self.min_interval_s:
            return
        self._last = now
        width = shutil.get_terminal_size((100, 20)).columns - 1
        self.stream.write("\r" + text[:width].ljust(width))
        self.stream.flush()
        self._drawn = True

    def finish(self) -> None:
        """Clear the line (before other output): nothing of it is left on the terminal."""
        if self.enabled and self._drawn:
            width = shutil.get_terminal_size((100, 20)).columns - 1
            self.stream.write("\r" + " " * width + "\r")
            self.stream.flush()
            self._drawn = False
