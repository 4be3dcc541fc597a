"""How fast the plant runs, path by path.

    PYTHONPATH=. python benchmarks/bench_plant.py [--repeats 7] [--cycles 1500]

Not a test (speed is measured here, never asserted in tests). For the design robot (static motor)
and the as-built robot (inductance and Coulomb friction on), it reports the median over
``--repeats`` runs of:

* µs per 12 kHz step (one PWM hold interval of 83 µs) and per 16-slice cycle (8 intervals), for
  the plant's kernel (hil/plant/equations.py) in pure Python and compiled (numba, where
  installed), one ``step`` per interval and one ``step_many`` per cycle;
* the plant alone as a multiple of real time (one cycle is 667 µs of robot time);
* a prototype of a cycle-batched rig loop (two firmwares, no buses): the plant stepped once per
  16-slice cycle with ``step_many`` and the resolver served from the recorded positions, against
  the per-tick loop of hil/rig.py; it checks that both give identical states and reports both
  speeds. It reads the firmware's SMPV front buffer (a private attribute): if the firmware has
  changed, that section says so and is skipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Callable

import numpy as np

from hil.physical import RigParams
from hil.plant import Plant
from hil.plant.drive import INTERVAL_S, INTERVALS_PER_CYCLE
from hil.plant.equations import jit_available
from hil.plant.model import Duties

CYCLE_S = INTERVALS_PER_CYCLE * INTERVAL_S


def cycle_duties(k: int) -> tuple[list[Duties], list[Duties]]:
    """A cycle's submodulated-looking duties (the 1-LSB dither of Table 5.2), varying with k."""
    base = 0.5 + 0.1 * np.sin(0.01 * k + np.array([0.0, 2.094, 4.189]))
    seq = [tuple(float(x) + (j & 1) / 256.0 for x in base) for j in range(INTERVALS_PER_CYCLE)]
    return seq, seq  # type: ignore[return-value]


def median_us(fn: Callable[[], None], n_items: int, repeats: int) -> float:
    """Median over ``repeats`` runs of fn's wall time per item [µs]."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) / n_items * 1e6)
    return statistics.median(times)


def bench_paths(p: RigParams, cycles: int, repeats: int) -> dict[str, tuple[float, float]]:
    """{path: (µs per 12 kHz step, µs per cycle)}."""
    seqs = [cycle_duties(k) for k in range(cycles)]
    out: dict[str, tuple[float, float]] = {}
    variants: list[tuple[str, bool]] = [("python", False)]
    if jit_available():
        variants.append(("numba", True))

    def per_step(plant: Plant, method: Callable[[float, Duties, Duties], None]) -> Callable[[], None]:
        def run() -> None:
            for s1, s2 in seqs:
                for a, b in zip(s1, s2):
                    method(INTERVAL_S, a, b)
        return run

    for name, jit in variants:
        plant = Plant(p, jit=jit)
        plant.step(INTERVAL_S, None, None)  # compile / load outside the timing
        us = median_us(per_step(plant, plant.step), cycles * INTERVALS_PER_CYCLE, repeats)
        out[f"fast, {name}, step"] = (us, us * INTERVALS_PER_CYCLE)

        def many(plant: Plant = plant) -> None:
            for s1, s2 in seqs:
                plant.step_many(INTERVAL_S, s1, s2, (0, 2, 4, 6))

        us = median_us(many, cycles, repeats)
        out[f"fast, {name}, step_many"] = (us / INTERVALS_PER_CYCLE, us)
    return out


def batched_rig_prototype(p: RigParams, seconds: float, batched: bool) -> tuple[float, list[float]]:
    """Two firmwares in POSITION mode, each moving a cycloid, on the plant, without buses: per-tick
    plant steps as hil/rig.py does (``batched`` False), or one ``step_many`` per cycle planned
    from the firmware's SMPV front buffer after slice 0, with a snapshot and a per-interval replay
    if the duties turn out different. Returns (x real time, final plant state)."""
    from axis_fw.board import Board
    from axis_fw.firmware import AxisFirmware
    from protocol import messages as m
    from protocol.states import AxisMode, NmtCommand

    Plant(p).step(INTERVAL_S, None, None)  # compile / load the kernel outside the timing
    plant = Plant(p, seed=1)
    served: list[list[int]] = [[], []]

    def reader(axis: int) -> Callable[[], int]:
        def read() -> int:
            q = served[axis]
            return q.pop(0) if q else plant.read_resolver(axis)
        return read

    fws = []
    for axis, nid in enumerate((1, 2)):
        b = Board()
        b.rdc = reader(axis)
        fw = AxisFirmware(nid, b)
        fw.on_frame(*m.encode(m.Nmt(int(NmtCommand.START), 0)))
        fw.on_frame(*m.encode(m.Mode(nid, int(AxisMode.POSITION))))
        fws.append(fw)
    for fw in fws:
        fw.step(32)
        fw.on_frame(*m.encode(m.Move(fw.node_id, fw.position + (6000 if fw.node_id == 1 else -9000), 500)))
    b0, b1 = fws[0].board, fws[1].board
    h = INTERVAL_S
    n_cycles = int(round(seconds / CYCLE_S))
    t0 = time.perf_counter()
    for _ in range(n_cycles):
        if not batched:
            for t in range(1, 17):
                fws[0].tick()
                fws[1].tick()
                if t & 1:
                    plant.step(h, b0.duties(), b1.duties())
            continue
        fws[0].tick()
        fws[1].tick()  # slice 0: the SMPV buffers swap, set 0 is written
        plans = []
        for fw in fws:
            on = fw.board.duties() is not None
            f = fw._smb_front
            plans.append([(f[0][k] / 256.0, f[1][k] / 256.0, f[2][k] / 256.0) if on else None
                          for k in range(INTERVALS_PER_CYCLE)])
        snap = plant.snapshot()
        pos = plant.step_many(h, plans[0], plans[1], (0, 2, 4, 6))
        served[0] = [plant.read_resolver_at(0, a1) for a1, _ in pos]
        served[1] = [plant.read_resolver_at(1, a2) for _, a2 in pos]
        for t in range(2, 17):
            fws[0].tick()
            fws[1].tick()
            if t & 1 and (b0.duties() != plans[0][t >> 1] or b1.duties() != plans[1][t >> 1]):
                raise RuntimeError("duties changed mid-cycle: the replay path is not in this prototype")
        del snap
    wall = time.perf_counter() - t0
    return seconds / wall, list(plant.state.x)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7, help="runs per measurement (median reported)")
    ap.add_argument("--cycles", type=int, default=1500, help="16-slice cycles per run (1500 = 1 s)")
    a = ap.parse_args()
    robots = {
        "design (static motor)": RigParams.design(),
        "as built (inductance, Coulomb)": dataclasses.replace(RigParams.as_built(), resolver_noise_bits=0),
    }
    for title, p in robots.items():
        print(f"== {title}")
        print(f"   {'path':42s} {'us/step':>9s} {'us/cycle':>9s} {'x real time':>11s}")
        for name, (us_step, us_cycle) in bench_paths(p, a.cycles, a.repeats).items():
            print(f"   {name:42s} {us_step:9.2f} {us_cycle:9.2f} {CYCLE_S * 1e6 / us_cycle:11.1f}")
        try:
            speeds = []
            states = []
            for batched in (False, True):
                runs = [batched_rig_prototype(p, 1.0, batched) for _ in range(max(1, a.repeats // 2))]
                speeds.append(statistics.median(r[0] for r in runs))
                states.append(runs[0][1])
            print(f"   two firmwares + plant, no buses: per-tick plant {speeds[0]:.1f} x real time, "
                  f"batched per cycle {speeds[1]:.1f} x; identical states: {states[0] == states[1]}")
        except (AttributeError, TypeError, ImportError, RuntimeError) as e:
            print(f"   batched rig prototype skipped ({type(e).__name__}: {e})")


if __name__ == "__main__":
    main()
