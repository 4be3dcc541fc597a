"""The embedded bus alone, replaying the traffic of a lockstep run (not a test: nothing is asserted).

    PYTHONPATH=. python benchmarks/bench_bus_replay.py [--job movements] [--repeats 5] [--profile]

First records, in one ``python -m hil run``, every frame sent to the bus (tick, node, id, data) and
every wake-up (tick); then replays that trace on a fresh :class:`~hil.embedded_bus.EmbeddedBus`
with a stand-in rig (firmwares that ignore frames, no master) and a CAN log written to memory.
Prints the CPU time per wake-up and per frame sent [us] (median over ``--repeats``), without the
rig, the master and the timers' own cost, and checks the replay delivered as many frames.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from typing import Any

import can

from hil.cli import main as hil_main
from hil.embedded_bus import EmbeddedBus, ModelBus

#: one trace entry: ("send", tick, node, can_id, data) or ("wake", tick)
Entry = tuple[Any, ...]


def record(argv: list[str]) -> tuple[list[Entry], int]:
    """The sends and wake-ups of one run, in call order, and the frames it delivered."""
    trace: list[Entry] = []
    delivered = [0]
    send, on_wake, shutdown = ModelBus.send, EmbeddedBus.on_wake, EmbeddedBus.shutdown

    def send_rec(self: ModelBus, msg: can.Message, timeout: float | None = None) -> None:
        trace.append(("send", self._hub.now, self.node, msg.arbitration_id, bytes(msg.data)))
        send(self, msg, timeout)

    def wake_rec(self: EmbeddedBus, now: int) -> None:
        trace.append(("wake", now))
        on_wake(self, now)

    def shutdown_rec(self: EmbeddedBus) -> None:
        delivered[0] = self.frames
        shutdown(self)

    ModelBus.send, EmbeddedBus.on_wake = send_rec, wake_rec  # type: ignore[method-assign]
    EmbeddedBus.shutdown = shutdown_rec  # type: ignore[method-assign]
    try:
        if hil_main(["run", *argv]):
            raise SystemExit("the run failed")
    finally:
        ModelBus.send, EmbeddedBus.on_wake, EmbeddedBus.shutdown = send, on_wake, shutdown  # type: ignore[method-assign]
    return trace, delivered[0]


class _Firmware:
    """Takes frames and does nothing."""

    def on_frame(self, can_id: int, data: bytes) -> None:
        return None


class _Rig:
    """What the bus reads and writes of a rig."""

    def __init__(self) -> None:
        self.now = 0
        self.wake_tick = sys.maxsize
        self.node_ids = (1, 2)
        self.firmwares = [_Firmware(), _Firmware()]
        self.frames_in = 0
        self.frames_ignored = 0


def replay(trace: list[Entry]) -> tuple[float, int]:
    """CPU time of one replay [s] and the frames it delivered."""
    log = can.CanutilsLogWriter(io.StringIO())
    bus = EmbeddedBus(log=log.on_message_received)
    rig = _Rig()
    bus.attach(rig)  # type: ignore[arg-type]
    eps = bus.endpoints
    msgs = [(e[1], eps[e[2]], can.Message(arbitration_id=e[3], data=e[4], is_extended_id=False))
            if e[0] == "send" else (e[1], None, None) for e in trace]
    t0 = time.process_time()
    for tick, ep, msg in msgs:
        rig.now = tick
        if ep is None or msg is None:
            bus.on_wake(tick)
        else:
            ep.send(msg)
    cpu_s = time.process_time() - t0
    bus.shutdown()
    return cpu_s, bus.frames


def main() -> None:
    """Record one run, replay it, print the per-event costs."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--job", default="movements")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true", help="also print a profile of one replay")
    args = ap.parse_args()
    trace, delivered = record(["--job", args.job])
    wakes = sum(1 for e in trace if e[0] == "wake")
    sends = len(trace) - wakes
    runs = [replay(trace) for _ in range(args.repeats)]
    if any(frames != delivered for _, frames in runs):
        raise SystemExit(f"the replay delivered {runs[0][1]} frames, the run {delivered}")
    cpu_s = statistics.median(r[0] for r in runs)
    sys.stdout.write(f"{wakes} wake-ups, {sends} frames sent, {delivered} delivered; replay "
                     f"{cpu_s * 1e3:.1f} ms CPU = {cpu_s / (wakes + sends) * 1e6:.2f} us per event\n")
    if args.profile:
        prof = cProfile.Profile()
        prof.runcall(replay, trace)
        pstats.Stats(prof).sort_stats("tottime").print_stats(20)


if __name__ == "__main__":
    main()
