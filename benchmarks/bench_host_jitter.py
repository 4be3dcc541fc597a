"""How late this machine itself wakes a real-time loop, with no emulator running.

    python benchmarks/bench_host_jitter.py [--seconds 60] [--work-us 200] [--json PATH]

Not a test. It runs the pattern of `hil run --realtime` with nothing of ours in it: every 1 ms
period it waits for the period's start the way ``master.clock.WallClock`` does (the event loop's
sleep, then ``time.sleep`` for the last 1.5 ms), then busy-works ``--work-us`` (what a chunk of
the emulation costs). It reports how late each period started (p50, p99, max) and how many were
later than the embedded rig's deadline (one 16-slice cycle, 0.667 ms) and the master's feedback
window (1 ms). Those misses are the floor under `hil run --realtime`'s ``rt_missed_host`` (the
misses a run itself classifies as the host's: ``master.rtstats.WorkMeter``) on this machine: no
change to the emulator can go below what the host does to an empty loop.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import time

PERIOD_S = 0.001
FINE_SLEEP_S = 0.0015
RIG_DEADLINE_S = 16 / 24000
WINDOW_S = 0.001


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[max(0, min(len(s) - 1, int(round(q / 100 * len(s))) - 1))]


async def loop(seconds: float, work_s: float) -> list[float]:
    late: list[float] = []
    t0 = time.monotonic()
    n = int(seconds / PERIOD_S)
    for k in range(1, n + 1):
        due = t0 + k * PERIOD_S
        delay = due - time.monotonic()
        if delay > FINE_SLEEP_S:
            await asyncio.sleep(delay - FINE_SLEEP_S)
            delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late.append(max(0.0, time.monotonic() - due))
        end = time.monotonic() + work_s
        while time.monotonic() < end:
            pass
    return late


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--work-us", type=float, default=200.0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    late = asyncio.run(loop(a.seconds, a.work_us * 1e-6))
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average": os.getloadavg(),
        "periods": len(late),
        "late_p50_ms": percentile(late, 50) * 1e3,
        "late_p99_ms": percentile(late, 99) * 1e3,
        "late_max_ms": max(late) * 1e3,
        "later_than_rig_deadline": sum(1 for x in late if x > RIG_DEADLINE_S),
        "later_than_feedback_window": sum(1 for x in late if x > WINDOW_S),
        "later_than_10ms": sum(1 for x in late if x > 0.010),
    }
    for k, v in out.items():
        print(f"{k:28s} {v:.3f}" if isinstance(v, float) else f"{k:28s} {v}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
