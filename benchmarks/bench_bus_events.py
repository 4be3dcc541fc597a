"""What the embedded bus costs per event in a lockstep run (not a test: nothing is asserted).

    PYTHONPATH=. python benchmarks/bench_bus_events.py [--job movements] [--log FILE]

Runs ``python -m hil run`` in this process with wall-clock timers around

* :meth:`hil.embedded_bus.EmbeddedBus.on_wake` (the model's wake-ups: due actions, commits,
  deliveries to the firmwares' ``on_frame``, logging);
* :meth:`hil.rig.Rig._emit` per frame (``_stamp`` builds the ``can.Message``, ``bus.send`` hands
  it to the model), and :meth:`hil.embedded_bus.ModelBus.send` alone.

The timers read the process's CPU time (other load on the machine does not count; each reading
adds ~0.5 us to the call it times); ``wall_s`` is the run's wall time. Compare runs made one after
the other.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

from hil.cli import main as hil_main
from hil.embedded_bus import EmbeddedBus, ModelBus
from hil.rig import Rig


class _Timer:
    """Total wall time [s] and call count of one wrapped method."""

    def __init__(self) -> None:
        self.total_s = 0.0
        self.calls = 0

    def wrap(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` timed into this timer."""
        clock = time.process_time

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total_s += clock() - t0
                self.calls += 1

        return timed


def measure(argv: list[str]) -> dict[str, float]:
    """Run ``hil run argv`` with the timers in place; the per-call costs [us] and totals [s]."""
    wake, emit, send = _Timer(), _Timer(), _Timer()
    frames_out = [0]
    saved = (EmbeddedBus.on_wake, Rig._emit, ModelBus.send)
    emit_timed = emit.wrap(Rig._emit)

    def emit_counted(self: Rig, axis: int, frames: Any) -> None:
        frames_out[0] += len(frames)
        emit_timed(self, axis, frames)

    EmbeddedBus.on_wake = wake.wrap(EmbeddedBus.on_wake)  # type: ignore[method-assign]
    Rig._emit = emit_counted  # type: ignore[method-assign]
    ModelBus.send = send.wrap(ModelBus.send)  # type: ignore[method-assign]
    try:
        t0 = time.perf_counter()
        rc = hil_main(["run", *argv])
        wall_s = time.perf_counter() - t0
    finally:
        EmbeddedBus.on_wake, Rig._emit, ModelBus.send = saved  # type: ignore[method-assign]
    if rc:
        raise SystemExit(rc)
    return {
        "wall_s": wall_s,
        "on_wake_calls": wake.calls,
        "on_wake_total_s": wake.total_s,
        "on_wake_us": wake.total_s / wake.calls * 1e6,
        "frames_out": frames_out[0],
        "emit_total_s": emit.total_s,
        "emit_us_per_call": emit.total_s / max(1, emit.calls) * 1e6,
        "emit_us_per_frame": emit.total_s / max(1, frames_out[0]) * 1e6,
        "send_us": send.total_s / max(1, send.calls) * 1e6,
    }


def main() -> None:
    """Print the figures of one run."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default="movements")
    ap.add_argument("--log", default=None, help="also write the CAN log (its cost is in on_wake)")
    args = ap.parse_args()
    argv = ["--job", args.job] + (["--log", args.log] if args.log else [])
    figures = measure(argv)
    for k, v in figures.items():
        sys.stdout.write(f"{k:32s} {v:12.3f}\n" if isinstance(v, float) else f"{k:32s} {v:12d}\n")


if __name__ == "__main__":
    main()
