"""What the live view costs a lockstep run (issue 19, acceptance 1: at most 1.1x).

    PYTHONPATH=. python benchmarks/bench_view.py [--repeats 3] [--movements I,II,III,IV]

Not a test (speed is measured, never asserted in tests). Runs the movements job on the design
robot in lockstep (``hil run --job movements --robot design``, in this process), alternately
without and with the view attached (tap, sampler at its default rate, server, and one browser-like
client reading the event stream the whole time), and reports the wall time of each run, the
medians and their ratio; and that the CAN logs of both are byte-identical.
"""

from __future__ import annotations

import argparse
import hashlib
import http.client
import statistics
import tempfile
import threading
import time
from pathlib import Path

from hil.physical import RigParams
from hil.session import SessionConfig, run_session
from hil.view.live import View
from master.experiment import Experiment, ExperimentConfig
from master.trajectories import MOVEMENTS


def _reader(view: View, stop: threading.Event, got: list[int]) -> None:
    """A client of /events, reading every event until ``stop``."""
    host, port = view.server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=30)
    conn.request("GET", "/events")
    resp = conn.getresponse()
    while not stop.is_set():
        line = resp.fp.readline()
        if not line:
            break
        if line.startswith(b"data: "):
            got[0] += 1
    conn.close()


def one_run(names: set[str], log: Path, with_view: bool) -> tuple[float, float, int, float]:
    """(wall time [s], process CPU time [s], events the client read, the sampler thread's CPU
    time [s]) of one lockstep movements job."""
    movements = tuple(mv for mv in MOVEMENTS if mv.name in names)
    view = View("bench").start() if with_view else None
    stop, got = threading.Event(), [0]
    client = None
    if view is not None:
        client = threading.Thread(target=_reader, args=(view, stop, got), daemon=True)
        client.start()
    cfg = SessionConfig(log_path=str(log), params=RigParams.design(),
                        tap=view.tap.append if view is not None else None)

    async def job(mst, rig):  # type: ignore[no-untyped-def]
        return await Experiment(mst, ExperimentConfig(movements=movements)).run_all()

    t0, c0 = time.perf_counter(), time.process_time()
    run_session(cfg, job)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sampler_s = 0.0
    if view is not None:
        view.finish()
        stop.set()
        view.close()
        sampler_s = view.sampler.cpu_s
    return wall, cpu, got[0], sampler_s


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
            for with_view in (False, True):
                log = Path(tmp) / f"{k}-{with_view}.log"
                wall, cpu, events, sampler_s = one_run(names, log, with_view)
                walls[with_view].append(wall)
                cpus[with_view].append(cpu)
                digests[with_view].add(hashlib.md5(log.read_bytes()).hexdigest())
                extra = (f"; {events} events read by the client, sampler thread {sampler_s:.3f} s "
                         f"CPU ({100 * sampler_s / wall:.1f} % of the wall time)"
                         if with_view else "")
                print(f"run {k + 1} {'with' if with_view else 'without'} the view: wall "
                      f"{wall:.2f} s, process CPU {cpu:.2f} s{extra}", flush=True)
    for what, xs in (("wall", walls), ("process CPU", cpus)):
        for stat in (statistics.median, min):
            base, viewed = stat(xs[False]), stat(xs[True])
            print(f"{what} {stat.__name__}: without the view {base:.2f} s, with {viewed:.2f} s: "
                  f"ratio {viewed / base:.3f} (acceptance: at most 1.1)")
    same = digests[False] == digests[True] and len(digests[False]) == 1
    print(f"CAN logs with and without the view byte-identical: {same} "
          f"({', '.join(sorted(digests[False] | digests[True]))})")


if __name__ == "__main__":
    main()
