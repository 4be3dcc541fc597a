"""How fast the rig runs, batched and tick by tick, and what its parts cost.

    PYTHONPATH=. python benchmarks/bench_rig.py [--repeats 3] [--movements I]

Not a test (speed is measured, never asserted in tests). Reports, as medians over ``--repeats``:

* the lockstep experiment (commissioning, homing and the chosen Table 5.5 movements with IJ and
  FDC) with the rig batching 16-slice cycles (``Rig(batched=True)``, the default) and ticking
  every firmware and stepping the plant interval by interval (``batched=False``): real-time factor
  and wall time inside the rig per 16-slice cycle;
* one enabled axis per 16-slice cycle, batched (``axis_fw.batch``) and tick by tick;
* the plant per cycle: one ``step_many`` of eight intervals, eight ``step`` calls.

``python -m hil bench`` gives the figures of docs/performance.md; this script adds the tick-by-tick
rig for comparison.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

from hil import session
from hil.cli.bench_cmd import CYCLE_S, axis_cycle_us, plant_cycle_us
from hil.physical import RigParams
from hil.plant import Plant
from hil.rig import PLANT_STEP_TICKS, Rig
from master.experiment import Experiment, ExperimentConfig
from master.master import Master
from master.trajectories import MOVEMENTS
from protocol.timing import TICK_S


def experiment(batched: bool, names: set[str]) -> tuple[float, float]:
    """(real-time factor, rig wall time per cycle [us]) of one lockstep experiment."""
    rig_s = [0.0]
    advance = Rig.advance_to

    def timed(self: Rig, tick: int) -> None:
        t0 = time.perf_counter()
        advance(self, tick)
        rig_s[0] += time.perf_counter() - t0

    exp = ExperimentConfig(movements=tuple(m for m in MOVEMENTS if m.name in names))

    async def job(mst: Master, rig: Rig | None) -> float:
        await Experiment(mst, exp).run_all()
        return mst.clock.now()

    Rig.advance_to = timed  # type: ignore[method-assign]
    make = session.Rig
    session.Rig = functools.partial(Rig, batched=batched)  # type: ignore[misc]
    try:
        t0 = time.perf_counter()
        virtual_s = session.run_session(session.SessionConfig(), job)
        wall = time.perf_counter() - t0
    finally:
        Rig.advance_to = advance  # type: ignore[method-assign]
        session.Rig = make  # type: ignore[misc]
    return virtual_s / wall, rig_s[0] / (virtual_s / CYCLE_S) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--movements", default="I", help="Table 5.5 movements, e.g. I or I+II+III+IV")
    a = ap.parse_args()
    names = set(a.movements.split("+"))
    Plant(RigParams()).step(PLANT_STEP_TICKS * TICK_S, None, None)  # load the compiled kernel
    for batched in (True, False):
        runs = [experiment(batched, names) for _ in range(a.repeats)]
        rtf = statistics.median(r[0] for r in runs)
        cyc = statistics.median(r[1] for r in runs)
        label = "batched     " if batched else "tick by tick"
        print(f"rig {label}: {rtf:6.2f} x real time, {cyc:7.1f} us per cycle in the rig")
    ax = axis_cycle_us(a.repeats)
    pl = plant_cycle_us(a.repeats)
    print(f"one axis per cycle : {ax['batched']:7.1f} us batched, {ax['tick_by_tick']:7.1f} us tick by tick")
    print(f"plant per cycle    : {pl['batched']:7.1f} us step_many, "
          f"{pl['tick_by_tick']:7.1f} us eight steps")


if __name__ == "__main__":
    main()
