"""What the live view costs a lockstep run (issue 19, acceptance 1: at most 1.1x).

    PYTHONPATH=. python benchmarks/bench_view.py [--repeats 3] [--movements I,II,III,IV]

Not a test (speed is measured, never asserted in tests). Runs the movements job on the design
robot in lockstep (``hil run --job movements --robot design``, in this process), alternately
without and with the view attached (tap, samples at the default rate, server, and one browser-like
client in another process reading the event stream the whole time), and reports the wall time of each run, the
medians and their ratio; and that the CAN logs of both are byte-identical.
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hil.physical import RigParams
from hil.session import SessionConfig, run_session
from hil.view.live import View
from master.experiment import Experiment, ExperimentConfig
from master.trajectories import MOVEMENTS

#: A browser-like client in its own process (as a browser is): reads the event stream until the
#: server closes it, then prints how many events it read.
_CLIENT = """
import sys, urllib.request
n = 0
with urllib.request.urlopen(sys.argv[1] + "events", timeout=60) as r:
    for line in r:
        n += line.startswith(b"data: ")
print(n)
"""


def one_run(names: set[str], log: Path, with_view: bool) -> tuple[float, float, int, float]:
    """(wall time [s], process CPU time [s], events the client read, the samples' CPU time [s])
    of one lockstep movements job."""
    movements = tuple(mv for mv in MOVEMENTS if mv.name in names)
    view = View("bench").start() if with_view else None
    client = None
    if view is not None:
        client = subprocess.Popen([sys.executable, "-c", _CLIENT, view.url], text=True,
                                  stdout=subprocess.PIPE)
        while not view.hub.streams:  # the client is reading before the run starts
            time.sleep(0.01)
    cfg = SessionConfig(log_path=str(log), params=RigParams.design(),
                        tap=view.tap if view is not None else None)

    async def job(mst, rig):  # type: ignore[no-untyped-def]
        return await Experiment(mst, ExperimentConfig(movements=movements)).run_all()

    t0, c0 = time.perf_counter(), time.process_time()
    run_session(cfg, job)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sampler_s, events = 0.0, 0
    if view is not None and client is not None:
        view.finish()
        view.close()
        sampler_s = view.sampler.cpu_s
        events = int(client.communicate(timeout=60)[0])
    return wall, cpu, events, sampler_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--movements", default="I,II,III,IV")
    args = ap.parse_args()
    names = set(args.movements.split(","))
    walls: dict[bool, list[float]] = {False: [], True: []}
    cpus: dict[bool, list[float]] = {False: [], True: []}
    digests: dict[bool, set[str]] = {False: set(), True: set()}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            # ABBA: neither kind always runs second (a loaded machine drifts)
            for with_view in ((False, True) if k % 2 == 0 else (True, False)):
                log = Path(tmp) / f"{k}-{with_view}.log"
                wall, cpu, events, sampler_s = one_run(names, log, with_view)
                walls[with_view].append(wall)
                cpus[with_view].append(cpu)
                digests[with_view].add(hashlib.md5(log.read_bytes()).hexdigest())
                extra = (f"; {events} events read by the client, samples {sampler_s:.3f} s CPU "
                         f"({100 * sampler_s / cpu:.1f} % of the process's)"
                         if with_view else "")
                print(f"run {k + 1} {'with' if with_view else 'without'} the view: wall "
                      f"{wall:.2f} s, process CPU {cpu:.2f} s{extra}", flush=True)
    for what, xs in (("wall", walls), ("process CPU", cpus)):
        for stat in (statistics.median, min):
            base, viewed = stat(xs[False]), stat(xs[True])
            print(f"{what} {stat.__name__}: without the view {base:.2f} s, with {viewed:.2f} s: "
                  f"ratio {viewed / base:.3f} (acceptance: at most 1.1)")
    pairs = [v / b for v, b in zip(walls[True], walls[False])]
    print(f"wall ratio per pair: {', '.join(f'{r:.3f}' for r in pairs)}; median "
          f"{statistics.median(pairs):.3f}")
    same = digests[False] == digests[True] and len(digests[False]) == 1
    print(f"CAN logs with and without the view byte-identical: {same} "
          f"({', '.join(sorted(digests[False] | digests[True]))})")


if __name__ == "__main__":
    main()
