"""``bench``: how fast the emulation runs (the main job, ``hil run``'s, as the headline; the
movements job on the design robot), and what each part costs.

Every figure is the median of ``--repeats`` runs; the machine and its load are noted. Speed is
measured here and never asserted in tests (docs/performance.md says how to read the figures).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import struct
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from axis_fw import batch, quiet_cycle
from axis_fw.firmware import AxisFirmware
from hil import quiet_run
from hil.campaign import RunSpec, check_override, run_one
from hil.cli.commands import help_of
from hil.cli.validate import bounded_int, output_file
from hil.physical import RigParams
from hil.plant import Plant
from hil.rig import PLANT_STEP_TICKS, Rig
from master.master import Master
from protocol.cia402 import CW_ENABLE_OPERATION, CW_SHUTDOWN, CW_SWITCH_ON, Mode
from protocol.dictionary import Ix
from protocol.timing import SLICES_PER_CYCLE, TICK_S

CYCLE_S = SLICES_PER_CYCLE * TICK_S


def _bench_movements(text: str) -> str:
    """``run``'s ``--movements`` list (commas), as the campaign's override spells it (``+``)."""
    from hil.cli.run_cmd import _movements

    return "+".join(_movements(text))


def register(sub: Any) -> None:
    p = sub.add_parser("bench", help=help_of("bench"),
                       description="Measure the real-time factor of the default experiment in "
                       "lockstep, and the cost of each part (axis "
                       "cycle, plant cycle, master step, bus-model frame): medians of several runs, "
                       "with the machine noted. See docs/performance.md.")
    p.add_argument("--json", dest="json_path", type=output_file, default=None, metavar="FILE",
                   help="write the figures as JSON (default none)")
    p.add_argument("--repeats", type=bounded_int(1, 1000), default=5,
                   help="runs of the default experiment, in [1, 1000] (default 5; medians)")
    p.add_argument("--main-repeats", type=bounded_int(0, 1000), default=3,
                   help="runs of the main job, `hil run`'s chapter-5 job, in [0, 1000] (default 3; "
                   "median; 0: none)")
    p.add_argument("--micro-repeats", type=bounded_int(1, 1000), default=5,
                   help="repeats of each per-part micro-benchmark, in [1, 1000] (default 5; "
                   "medians)")
    p.add_argument("--movements", type=_bench_movements, default="I,II,III,IV", metavar="LIST",
                   help="the Table 5.5 movements of the experiment, from I,II,III,IV separated by "
                   "commas, as `hil run --movements` (default all: the default run)")
    p.set_defaults(func=run)


# ------------------------------------------------------------------------------ the experiment
def experiment(movements: str = "I+II+III+IV", seed: int = 0) -> dict[str, Any]:
    """One default experiment in lockstep: its real-time factor, and the wall time split between
    the rig (inside ``Rig.advance_to``) and the rest (the master, asyncio, python-can)."""
    rig_s = [0.0]
    syncs = [0]
    advance, sync = Rig.advance_to, Master.sync

    def timed_advance(self: Rig, tick: int) -> None:
        t0 = time.perf_counter()
        advance(self, tick)
        rig_s[0] += time.perf_counter() - t0

    async def counted_sync(self: Master) -> Any:
        syncs[0] += 1
        return await sync(self)

    Rig.advance_to = timed_advance  # type: ignore[method-assign]
    Master.sync = counted_sync  # type: ignore[method-assign]
    try:
        row = run_one(RunSpec(None, (("movements", movements),), seed))
    finally:
        Rig.advance_to = advance  # type: ignore[method-assign]
        Master.sync = sync  # type: ignore[method-assign]
    if row.error:
        raise RuntimeError(f"the default experiment failed: {row.error}")
    return {"realtime_factor": row.virtual_s / row.wall_s, "wall_s": row.wall_s,
            "virtual_s": row.virtual_s, "rig_s": rig_s[0], "master_s": row.wall_s - rig_s[0],
            "control_steps": syncs[0], "tip_error_mm": row.tip_error_mm}


def main_job() -> dict[str, float]:
    """The main job, the one ``python -m hil run`` runs with its defaults (the chapter-5 job on the
    as-built robot: identification, IJ tuning, the movements), its session timed as ``hil run``
    times it (the CAN log written; the report, which reads the results after, not included)."""
    import tempfile

    from hil.chapter5_session import run_chapter5_session
    from hil.cli import build_parser
    from hil.cli.common import resolve_bus_args
    from hil.cli.run_cmd import chapter5_config, finish_defaults, robot_params

    # `hil run`'s defaults, on the in-process bus whatever python-can's configuration says
    args = build_parser("run").parse_args(["run", "--quiet", "--interface", "virtual"])
    resolve_bus_args(args)
    finish_defaults(args)
    with tempfile.TemporaryDirectory(prefix="icddr-bench-") as d:
        cfg, ch5 = chapter5_config(args, robot_params(args), os.path.join(d, "can.log"))
        out = run_chapter5_session(cfg, ch5)
    return {"realtime_factor": out.virtual_s / out.wall_s, "wall_s": out.wall_s,
            "virtual_s": out.virtual_s}


def quiet_cycle_us(movements: str = "I") -> dict[str, float]:
    """us per 16-slice cycle inside the compiled quiet runs (``hil.quiet_run``: both axes and the
    plant), and the share of the slices they ran, over one experiment (not one of the timed ones:
    the timer around each run costs time of its own)."""
    kernel = quiet_run._slices
    quiet = [0.0, 0]

    def timed_slices(*args: Any) -> int:
        t0 = time.perf_counter()
        n: int = kernel(*args)
        quiet[0] += time.perf_counter() - t0
        quiet[1] += n
        return n

    quiet_run._slices = timed_slices  # type: ignore[assignment]
    try:
        row = run_one(RunSpec(None, (("movements", movements),), 0))
    finally:
        quiet_run._slices = kernel
    return {"us": quiet[0] / max(1, quiet[1]) * SLICES_PER_CYCLE * 1e6,
            "share": quiet[1] / (row.virtual_s / TICK_S)}


# ------------------------------------------------------------------------------ the parts
def _enabled_axis(node: int = 1) -> AxisFirmware:
    """One firmware, operational, calibrated, enabled in cyclic-voltage mode; its resolver reads a
    shaft swinging +-1500 counts (inside the soft limits, so it stays enabled)."""
    fw = AxisFirmware(node)
    n = [0]

    def rdc() -> int:  # a triangle of +-1500 counts, well inside the soft limits
        n[0] += 1
        t = n[0] % 2000
        return (3 * (t if t < 1000 else 2000 - t) - 1500) & 0xFFFF

    fw.board.rdc = rdc

    def send(can_id: int, data: bytes) -> None:
        fw.on_frame(can_id, data)
        fw.step(32)

    send(0x000, bytes([0x01, 0]))
    send(0x600 + node, struct.pack("<BHBH", 0x2B, Ix.ROT_OFFSET, 0, 0).ljust(8, b"\0"))
    send(0x600 + node, struct.pack("<BHBb", 0x2F, Ix.MODES, 0, int(Mode.CYCLIC_VOLTAGE)).ljust(8, b"\0"))
    send(0x600 + node, struct.pack("<BHBH", 0x2B, Ix.PRODUCER_HEARTBEAT, 0, 0).ljust(8, b"\0"))
    send(0x600 + node, struct.pack("<BHBI", 0x23, Ix.CONSUMER_HEARTBEAT, 1, 0))
    for cw in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION):
        send(0x300 + node, struct.pack("<H", cw))
    fw.tx.clear()
    return fw


def _median_us(fn: Callable[[], int], repeats: int) -> float:
    """Median over ``repeats`` of fn's wall time per item [us]; fn returns its item count."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        n = fn()
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def axis_cycle_us(repeats: int, cycles: int = 3000) -> dict[str, float]:
    """us per 16-slice cycle of one enabled axis: compiled (``axis_fw.quiet_cycle``, what the rig
    runs between frames), batched (``axis_fw.batch``, what it runs around them) and tick by tick
    (16 calls of ``tick``). The batched and ticked runs get a SYNC + DEMAND every 15 cycles
    (100 Hz); the compiled run is the quiet cycles alone."""
    fw = _enabled_axis()

    def frames(k: int) -> None:
        if k % 15 == 0:
            c = (k // 15) % 240 + 1
            fw.on_frame(0x080, bytes([c]))
            fw.on_frame(0x201, struct.pack("<hB", 8000, c))

    def batched() -> int:
        dirty: list[tuple[int, batch.Duties]] = []
        marks: list[tuple[int, int]] = []
        for k in range(cycles):
            frames(k)
            base = fw.now
            mark = fw.board.changes
            for a, z in batch.SEGMENTS:
                batch.run_slices(fw, a, z, base, mark, (), dirty, marks)
            fw.tx.clear()
            marks.clear()
            dirty.clear()
        return cycles

    def ticked() -> int:
        for k in range(cycles):
            frames(k)
            for _ in range(SLICES_PER_CYCLE):
                fw.tick()
            fw.tx.clear()
        return cycles

    def compiled() -> int:  # the quiet cycles between the frames (hil.quiet_run)
        fi, ff = quiet_cycle.pack(fw)
        readings = np.array([fw.position16] * 4, dtype=np.int64)
        return quiet_cycle.run_cycles(fi, ff, readings, quiet_cycle.SINE_ARRAY, cycles)

    return {"batched": _median_us(batched, repeats), "tick_by_tick": _median_us(ticked, repeats),
            "compiled": _median_us(compiled, repeats)}


def plant_cycle_us(repeats: int, cycles: int = 3000) -> dict[str, float]:
    """us per 16-slice cycle of the plant: eight PWM intervals in one ``step_many`` (the batched
    rig), eight ``step`` calls (the tick-by-tick rig)."""
    p = Plant(RigParams())
    h = PLANT_STEP_TICKS * TICK_S
    seqs = [[(0.5 + 0.05 * ((k + j) % 7) / 7, 0.5, 0.45) for j in range(8)] for k in range(64)]
    rec = tuple(range(8))

    def many() -> int:
        for k in range(cycles):
            s = seqs[k & 63]
            p.step_many(h, s, s, record=rec)
        return cycles

    def stepped() -> int:
        for k in range(cycles):
            for d in seqs[k & 63]:
                p.step(h, d, d)
        return cycles

    return {"batched": _median_us(many, repeats), "tick_by_tick": _median_us(stepped, repeats)}


def frame_us(repeats: int) -> float:
    """The bus model's cost per frame [us] (``hil.canbus.bench``: CPU time, 2000 frames/s)."""
    from hil.canbus.bench import benchmark

    return statistics.median(benchmark(frames=5000) for _ in range(repeats))


def machine() -> dict[str, Any]:
    model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba

    return {"cpu": model, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": sys.version.split()[0], "numba": numba.__version__,
            "load_average": list(os.getloadavg())}


# ------------------------------------------------------------------------------ the command
def run(args: argparse.Namespace) -> int:
    if args.repeats < 1 or args.micro_repeats < 1:
        raise ValueError("--repeats and --micro-repeats must be >= 1")
    if args.main_repeats < 0:
        raise ValueError(f"--main-repeats: must be >= 0, got {args.main_repeats}")
    check_override("movements", args.movements)
    t_start = time.perf_counter()
    doc: dict[str, Any] = {"machine": machine()}
    warm = Plant(RigParams())  # load the compiled plant kernel once, as any long process would
    warm.step(PLANT_STEP_TICKS * TICK_S, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
    doc["warm_up_s"] = time.perf_counter() - t_start
    runs: list[dict[str, Any]] = []
    for _ in range(args.repeats):
        r = experiment(args.movements)
        runs.append(r)
        print(f"  {r['virtual_s']:.1f} s of robot time in {r['wall_s']:.2f} s "
              f"({r['realtime_factor']:.1f}x)", file=sys.stderr)
    med = {k: statistics.median(r[k] for r in runs)
           for k in ("realtime_factor", "wall_s", "rig_s", "master_s", "virtual_s")}
    mains = []
    for _ in range(args.main_repeats):
        r = main_job()
        mains.append(r)
        print(f"  main job: {r['virtual_s']:.1f} s of robot time in {r['wall_s']:.2f} s "
              f"({r['realtime_factor']:.1f}x)", file=sys.stderr)
    steps = runs[0]["control_steps"]
    ax = axis_cycle_us(args.micro_repeats)
    pl = plant_cycle_us(args.micro_repeats)
    cycles = med["virtual_s"] / CYCLE_S
    q = quiet_cycle_us()
    if mains:
        doc["realtime_factor_main"] = statistics.median(r["realtime_factor"] for r in mains)
        doc["main_job"] = {k: statistics.median(r[k] for r in mains)
                           for k in ("realtime_factor", "wall_s", "virtual_s")}
    doc.update({
        "realtime_factor_full": med["realtime_factor"],
        "axis_cycle_us": ax["compiled"],
        "axis_cycle_us_batched": ax["batched"],
        "axis_cycle_us_tick_by_tick": ax["tick_by_tick"],
        "quiet_cycle_us": q["us"],
        "quiet_slice_share": q["share"],
        "plant_cycle_us": pl["batched"],
        "plant_cycle_us_tick_by_tick": pl["tick_by_tick"],
        "master_step_us": med["master_s"] / steps * 1e6,
        "rig_cycle_us": med["rig_s"] / cycles * 1e6,
        "frame_us": frame_us(args.micro_repeats),
        "control_steps": steps,
        "experiment": med,
        "tip_error_mm": runs[0]["tip_error_mm"],
        "movements": args.movements,
        "repeats": args.repeats,
        "main_repeats": args.main_repeats,
        "micro_repeats": args.micro_repeats,
    })
    doc["machine"]["load_average_end"] = list(os.getloadavg())
    doc["bench_wall_s"] = time.perf_counter() - t_start
    for k in ("realtime_factor_main", "realtime_factor_full", "axis_cycle_us", "quiet_cycle_us",
              "plant_cycle_us", "rig_cycle_us", "master_step_us", "frame_us"):
        if k in doc:
            print(f"{k:<40} {doc[k]:10.3f}")
    if args.json_path:
        with open(args.json_path, "w") as f:
            json.dump(doc, f, indent=2)
    return 0
