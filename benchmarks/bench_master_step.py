"""What the master costs per control period in the default lockstep experiment.

    PYTHONPATH=. python benchmarks/bench_master_step.py [--repeats 3] [--movements I+II+III+IV]

Not a test (speed is measured, never asserted in tests). Runs the default experiment as
``python -m hil bench`` does and reports, as medians over ``--repeats``, the wall time
outside ``Rig.advance_to`` per SYNC (``master_step_us``, the bench's key) and the run's real-time
factor. With ``--profile FILE`` one more run is made under cProfile, switched off inside
``Rig.advance_to`` so that only the master's side is profiled (read it with pstats, e.g. sorted by
``tottime``).
"""

from __future__ import annotations

import argparse
import cProfile
import statistics

from hil.cli.bench_cmd import experiment
from hil.physical import RigParams
from hil.plant import Plant
from hil.rig import PLANT_STEP_TICKS, Rig
from protocol.timing import TICK_S


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--movements", default="I+II+III+IV")
    p.add_argument("--profile", default=None, help="also write a cProfile of one run here")
    args = p.parse_args()
    warm_up()
    steps, master_us, rtf = 0, [], []
    for _ in range(args.repeats):
        r = experiment(args.movements)
        steps = r["control_steps"]
        master_us.append(r["master_s"] / steps * 1e6)
        rtf.append(r["realtime_factor"])
        print(f"  master {master_us[-1]:7.1f} us/period   rig {r['rig_s']:.2f} s   "
              f"{r['realtime_factor']:.1f}x real time")
    print(f"master_step_us {statistics.median(master_us):.1f}  (median of {args.repeats}, min "
          f"{min(master_us):.1f}, "
          f"{steps} periods)   realtime_factor {statistics.median(rtf):.2f}")
    if args.profile:
        profile_master(args.movements, args.profile)
    return 0


def warm_up() -> None:
    """Load the plant's compiled kernels once, as ``python -m hil bench`` does (else the first
    run charges their loading to the master: it happens outside ``Rig.advance_to``)."""
    Plant(RigParams()).step(PLANT_STEP_TICKS * TICK_S, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))


def profile_master(movements: str, path: str) -> None:
    """One experiment under cProfile, the profiler off while the rig advances."""
    prof = cProfile.Profile()
    advance = Rig.advance_to

    def unprofiled(self: Rig, tick: int) -> None:
        prof.disable()
        try:
            advance(self, tick)
        finally:
            prof.enable()

    Rig.advance_to = unprofiled  # type: ignore[method-assign]
    try:
        prof.enable()
        experiment(movements)
        prof.disable()
    finally:
        Rig.advance_to = advance  # type: ignore[method-assign]
    prof.dump_stats(path)


if __name__ == "__main__":
    raise SystemExit(main())
