"""Campaigns: a grid of independent, seeded runs (scenarios x seeds x parameter overrides), one row
of results per run, on a local process pool or a Dask cluster.

A run is a :class:`RunSpec` (scenario path or None for the default experiment, seed, overrides);
:func:`run_one` runs it in a fresh lockstep session and returns its :class:`Row`. Runs share
nothing: each builds its own buses, rig, plant (seeded) and master, so a row depends on its spec
only, and :func:`run_campaign` sorts the rows by (scenario, overrides, seed): the table is the same
whichever scheduler ran it and in whatever order.

Scheduling is not ours: ``concurrent.futures.ProcessPoolExecutor`` locally (``workers=1`` runs in
this process), ``dask.distributed.Client(address)`` on a cluster (the optional extra ``[cluster]``).

Overrides (``KEY=VALUE``; values are parsed as JSON where they parse, else kept as strings):

=====================  ===================================================================
``noise_bits``         resolver bits lost to noise, 0..8 (``RigParams.resolver_noise_bits``)
``inductance``         model the phase inductance (true/false)
``as_built``           the as-built robot of chapter 5 (``RigParams.as_built()``) (true/false)
``rate``               the master's SYNC (FDC) rate [Hz]
``fdc``                the FDC model, ``pd`` or ``vd``
``movements``          the Table 5.5 movements to run, e.g. ``I`` or ``I+III`` (default all)
``arm.FIELD``          factor on an ``ArmParams`` field, e.g. ``arm.m2=1.1``
``motor.FIELD``        factor on a ``MotorParams`` field, e.g. ``motor.R=1.2``
=====================  ===================================================================

Scenarios: ``--scenario FILE`` runs go through :data:`SCENARIO_RUNNER`, a function
``(path, seed, overrides) -> (list[MovementResult], robot time [s])``: by default
:func:`run_scenario`, the scenario library's (``hil.scenario``: the file's faults and job on the
seed of the row, the robot overrides applied; a row whose expected outcome does not hold is a
failed row, saying which expectation failed). Another runner can be installed with
:func:`set_scenario_runner`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from itertools import product
from typing import Any

from hil.physical import RigParams
from hil.rig import Rig
from master.experiment import MovementResult
from master.trajectories import MOVEMENTS, Movement

Override = tuple[str, Any]


@dataclass(frozen=True, order=True)
class RunSpec:
    """One run of a campaign."""

    scenario: str | None  #: a scenario file, or None for the default experiment
    overrides: tuple[Override, ...]  #: (key, value), sorted by key
    seed: int

    def sort_key(self) -> tuple[str, str, int]:
        return (self.scenario or "", json.dumps(self.overrides), self.seed)


@dataclass(frozen=True)
class Row:
    """The result of one run: its spec and the movements' errors."""

    scenario: str | None
    seed: int
    overrides: dict[str, Any]
    #: per movement and scheme ("I/fdc-pd", "I/ij", ...): max tip error [mm]
    tip_error_mm: dict[str, float]
    #: per movement and scheme: max joint errors [deg]
    joint_error_deg: dict[str, list[float]]
    virtual_s: float  #: robot time of the run [s]
    error: str | None = None  #: why the run failed, if it did
    wall_s: float = field(default=0.0, compare=False)  #: wall time (not part of the result)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: (scenario file, seed, overrides) -> (the movements' results, the run's robot time [s])
ScenarioRunner = Callable[[str, int, dict[str, Any]], tuple[list[MovementResult], float]]


#: overrides that a scenario sets itself (its ``[run]`` table: job, movement, rate)
NOT_FOR_SCENARIOS = ("rate", "fdc", "movements")


def refuse_scenario_overrides(keys: Sequence[str]) -> None:
    """A scenario names its own job, movement and rate: those overrides are refused."""
    bad = [k for k in keys if k in NOT_FOR_SCENARIOS]
    if bad:
        raise ValueError(f"--set {bad[0]}: not with --scenario (a scenario names its own job and "
                         f"movement); accepted with --scenario: noise_bits, inductance, as_built, "
                         f"arm.FIELD, motor.FIELD")


def run_scenario(path: str, seed: int, overrides: dict[str, Any]) -> tuple[list[MovementResult], float]:
    """One scenario file on ``seed`` with the robot ``overrides``: the movement's result and the
    run's robot time [s], or an error naming the expectations that failed
    (``hil.scenario.evaluate_with_result``)."""
    from hil import scenario

    refuse_scenario_overrides(list(overrides))
    sc = dataclasses.replace(scenario.load(path), seed=seed)
    if "noise_bits" in overrides:
        sc = dataclasses.replace(sc, noise_bits=int(overrides["noise_bits"]))
    params = dataclasses.replace(rig_params(overrides), resolver_noise_bits=sc.noise_bits)
    fig, failed, res = scenario.evaluate_with_result(sc, params=params)
    if failed:
        raise ValueError(f"{sc.name}: expected outcome does not hold: {'; '.join(failed)}")
    return ([res] if res is not None else []), float(fig["robot_s"])


SCENARIO_RUNNER: ScenarioRunner = run_scenario


def set_scenario_runner(runner: ScenarioRunner) -> None:
    """Install the function that runs a scenario file (it must be importable in every worker)."""
    global SCENARIO_RUNNER
    SCENARIO_RUNNER = runner


# ---------------------------------------------------------------------------------- the grid
def parse_seeds(text: str) -> list[int]:
    """``0-7`` or ``1,4,9`` or ``0-3,8``."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            if sep:
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                seeds.extend(range(a, b + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"--seeds: expected e.g. 0-7 or 1,4,9; got {text!r}") from None
    if not seeds:
        raise ValueError(f"--seeds: no seed in {text!r}")
    bad = [v for v in seeds if not 0 <= v <= SEED_MAX]
    if bad:
        raise ValueError(f"--seeds: each seed must be in [0, {SEED_MAX}] (as `hil run --seed`), "
                         f"got {bad[0]}")
    return sorted(set(seeds))


#: the largest seed (``hil run --seed``: 32 bits)
SEED_MAX = 2**32 - 1
#: the most runs a campaign starts without ``--confirm-large``
MAX_RUNS_UNCONFIRMED = 500
#: a run's wall time for the estimate shown before a campaign starts [s]: the default experiment
#: (commissioning and the four movements, both schemes) took 6-9 s on the project's 2-core machine;
#: a scenario run is of the same order
RUN_ESTIMATE_S = 8.0


def count_runs(scenarios: Sequence[str | None], seeds: Sequence[int],
               sets: Sequence[tuple[str, list[Any]]]) -> int:
    """How many runs :func:`grid` makes (computed without making them)."""
    n = len(scenarios) * len(seeds)
    for _, values in sets:
        n *= len(values)
    return n


def estimate_s(runs: int, workers: int) -> float:
    """Wall time of ``runs`` runs on ``workers`` processes [s], from :data:`RUN_ESTIMATE_S`."""
    return math.ceil(runs / max(1, workers)) * RUN_ESTIMATE_S


def _seed_range(part: str) -> tuple[int, int] | None:
    lo, sep, hi = part.partition("-")
    return (int(lo), int(hi)) if sep else None


def seed_count(text: str) -> int:
    """How many seeds ``--seeds`` names, without listing them (``0-1000000000`` is cheap)."""
    n = 0
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            rng = _seed_range(part)
        except ValueError:
            raise ValueError(f"--seeds: expected e.g. 0-7 or 1,4,9; got {text!r}") from None
        n += (rng[1] - rng[0] + 1) if rng is not None else 1
    return n


def _value(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_set(items: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``KEY=V1,V2`` options -> (key, [values]), checked against the known keys."""
    out = []
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key or not values:
            raise ValueError(f"--set: expected KEY=V1,V2; got {item!r}")
        vals = [_value(v.strip()) for v in values.split(",")]
        for v in vals:
            check_override(key, v)
        out.append((key, vals))
    return out


def grid(scenarios: Sequence[str | None], seeds: Sequence[int],
         sets: Sequence[tuple[str, list[Any]]]) -> list[RunSpec]:
    """Every combination, in the table's order."""
    keys = [k for k, _ in sets]
    combos = list(product(*[v for _, v in sets])) if sets else [()]
    specs = [RunSpec(sc, tuple(sorted(zip(keys, combo))), seed)
             for sc in scenarios for combo in combos for seed in seeds]
    return sorted(specs, key=RunSpec.sort_key)


# ---------------------------------------------------------------------------------- one run
_SIMPLE: dict[str, type | tuple[type, ...]] = {
    "noise_bits": int, "inductance": bool, "as_built": bool, "rate": (int, float), "fdc": str,
    "movements": str}


def movements(text: str) -> tuple[Movement, ...]:
    """``I+III`` -> those movements of Table 5.5, in the table's order."""
    names = set(text.split("+"))
    unknown = names - {m.name for m in MOVEMENTS}
    if unknown:
        raise ValueError(f"--set movements: unknown {', '.join(sorted(unknown))}; accepted: "
                         f"{', '.join(m.name for m in MOVEMENTS)} joined by +")
    return tuple(m for m in MOVEMENTS if m.name in names)


def _check_simple(key: str, value: Any) -> None:
    if key == "noise_bits" and not 0 <= value <= 8:
        raise ValueError(f"--set noise_bits: must be 0..8, got {value}")
    if key == "rate":
        from hil.cli.run_cmd import RATE_RANGE_HZ  # the range `hil run --rate` accepts

        lo, hi = RATE_RANGE_HZ
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ValueError(f"--set rate: must be a number in [{lo:g}, {hi:g}] Hz (as `hil run "
                             f"--rate`), got {value}")
    if key == "fdc" and value not in ("pd", "vd"):
        raise ValueError(f"--set fdc: pd or vd, got {value!r}")
    if key == "movements":
        movements(value)


def check_override(key: str, value: Any) -> None:
    if key in _SIMPLE:
        if not isinstance(value, _SIMPLE[key]) or (key != "inductance" and key != "as_built"
                                                     and isinstance(value, bool)):
            raise ValueError(f"--set {key}: bad value {value!r}")
        return _check_simple(key, value)
    group, _, name = key.partition(".")
    if group in ("arm", "motor"):
        cls = type(RigParams().arm if group == "arm" else RigParams().motor)
        names = {f.name for f in dataclasses.fields(cls)}
        if name not in names:
            raise ValueError(f"--set {key}: {cls.__name__} has no field {name!r}")
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or value <= 0):
            raise ValueError(f"--set {key}: a scale factor is a finite number > 0, got {value!r}")
        return
    raise ValueError(f"--set: unknown key {key!r}; accepted: {', '.join(_SIMPLE)}, arm.FIELD, "
                     "motor.FIELD")


def rig_params(overrides: dict[str, Any]) -> RigParams:
    params = RigParams.as_built() if overrides.get("as_built") else RigParams()
    arm, motor = params.arm, params.motor
    for key, v in overrides.items():
        group, _, name = key.partition(".")
        if group == "arm":
            arm = dataclasses.replace(arm, **{name: getattr(arm, name) * v})
        elif group == "motor":
            motor = dataclasses.replace(motor, **{name: getattr(motor, name) * v})
    return dataclasses.replace(
        params, arm=arm, motor=motor,
        resolver_noise_bits=int(overrides.get("noise_bits", params.resolver_noise_bits)),
        inductance=bool(overrides.get("inductance", params.inductance)))


def run_default(seed: int, overrides: dict[str, Any]) -> tuple[list[MovementResult], float]:
    """The default experiment (``python -m hil run``): commissioning, Table 5.5 with IJ and FDC."""
    from hil.session import SessionConfig, run_session
    from master.experiment import Experiment, ExperimentConfig
    from master.master import Master

    cfg = SessionConfig(seed=seed, period_s=1.0 / float(overrides.get("rate", 100.0)),
                        params=rig_params(overrides))
    exp_cfg = ExperimentConfig(fdc=str(overrides.get("fdc", "pd")),
                               movements=movements(str(overrides.get("movements", "I+II+III+IV"))))

    async def job(mst: Master, rig: Rig | None) -> tuple[list[MovementResult], float]:
        return await Experiment(mst, exp_cfg).run_all(), mst.clock.now()

    return run_session(cfg, job)


_RUN_LOCK = threading.Lock()


def run_one(spec: RunSpec) -> Row:
    """Run one spec in this process; a failure is a row with ``error`` set, never an exception.
    Runs in one process go one at a time (a Dask worker with several threads): a run is pure
    Python, bound by the GIL anyway."""
    with _RUN_LOCK:
        return _run_one(spec)


def _run_one(spec: RunSpec) -> Row:
    overrides = dict(spec.overrides)
    t0 = time.perf_counter()
    try:
        if spec.scenario is None:
            results, virtual_s = run_default(spec.seed, overrides)
        else:
            results, virtual_s = SCENARIO_RUNNER(spec.scenario, spec.seed, overrides)
        error = None
    except Exception as exc:  # a failed run is a result (e.g. an axis fault), not a crash
        results, virtual_s, error = [], 0.0, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    return Row(spec.scenario, spec.seed, overrides,
               {f"{r.name}/{r.scheme}": r.max_tip_error_mm for r in results},
               {f"{r.name}/{r.scheme}": list(r.max_joint_error_deg) for r in results},
               virtual_s, error, wall)


# ---------------------------------------------------------------------------------- schedulers
Progress = Callable[[int, int], None]
#: called in this process with each row as its run ends (to write it to disk at once)
OnRow = Callable[[Row], None]


def spec_of(row: Row) -> RunSpec:
    """The spec a row is the result of."""
    return RunSpec(row.scenario, tuple(sorted(row.overrides.items())), row.seed)


def run_campaign(specs: Sequence[RunSpec], workers: int | None = None, dask_address: Any = None,
                 progress: Progress | None = None, on_row: OnRow | None = None,
                 done: Sequence[Row] = ()) -> list[Row]:
    """Run every spec; rows in the specs' sorted order. ``dask_address``: a scheduler address or a
    ``dask.distributed`` cluster object (e.g. a ``LocalCluster``); else local worker processes,
    ``workers`` at a time (default: every core; 1 = in this process). ``on_row(row)`` is called as
    each run ends; ``done``: rows already run (``--resume``), whose specs are not run again. A
    worker that dies (killed, out of memory) gives its run a row whose ``error`` says so; the other
    runs go on."""
    specs = sorted(specs, key=RunSpec.sort_key)
    have = {spec_of(r).sort_key(): r for r in done}
    todo = [s for s in specs if s.sort_key() not in have]
    count = len(have)

    def finished(row: Row) -> None:
        nonlocal count
        count += 1
        have[spec_of(row).sort_key()] = row
        if on_row is not None:
            on_row(row)
        if progress is not None:
            progress(count, len(specs))

    if dask_address is not None:
        _run_dask(todo, dask_address, finished)
    else:
        n = workers if workers is not None else (os.cpu_count() or 1)
        if n < 1:
            raise ValueError(f"--workers: must be >= 1, got {n}")
        if n == 1 or len(todo) == 1:
            for spec in todo:
                finished(run_one(spec))
        else:
            _run_processes(todo, n, finished)
    return [have[s.sort_key()] for s in specs]


def failed_row(spec: RunSpec, error: str) -> Row:
    """The row of a run that gave no result of its own (its worker died)."""
    return Row(spec.scenario, spec.seed, dict(spec.overrides), {}, {}, 0.0, error)


def _child(spec: RunSpec, conn: Any) -> None:
    """A worker process: one run, its row sent back. Ctrl-C is the parent's to handle (it ends
    the workers), so a worker ignores it and prints no traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by the parent's fork
    conn.send(run_one(spec))
    conn.close()


def _run_processes(specs: Sequence[RunSpec], n: int, finished: Callable[[Row], None]) -> None:
    """Each run in a process of its own, ``n`` at a time, so that a worker's death (a signal, the
    kernel's OOM killer) costs its run only: its row records how the process ended."""
    ctx = multiprocessing.get_context("fork")
    pending = list(specs)
    running: dict[Any, tuple[Any, RunSpec]] = {}
    try:
        while pending or running:
            while pending and len(running) < n:
                spec = pending.pop(0)
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_child, args=(spec, send), daemon=True)
                # Ctrl-C held off during the fork: raised in the fork's own hooks, it is
                # swallowed there ("Exception ignored"); unblocked, it is raised here
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
                try:
                    proc.start()
                finally:
                    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
                send.close()
                running[recv] = (proc, spec)
            for ready in multiprocessing.connection.wait(list(running)):
                conn: Any = ready  # one of our pipes' ends
                proc, spec = running.pop(conn)
                row: Row
                try:
                    row = conn.recv()
                except EOFError:  # the process ended without sending its row
                    proc.join()
                    code = proc.exitcode
                    how = (f"killed by signal {-code} ({signal.Signals(-code).name})"
                           if code is not None and code < 0 else f"exit code {code}")
                    row = failed_row(spec, f"WorkerDied: the worker process running this run "
                                     f"ended without a result ({how})")
                conn.close()
                proc.join()
                finished(row)
    finally:  # Ctrl-C or an error here: end the workers still running
        for proc, _ in running.values():
            proc.terminate()
        for proc, _ in running.values():
            proc.join()


def _run_dask(specs: Sequence[RunSpec], address: Any, finished: Callable[[Row], None]) -> None:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise ValueError("--dask needs dask.distributed: pip install 'icddr-hil[cluster]'") from None
    if not specs:
        return
    with Client(address) as client:
        futures = client.map(run_one, specs, pure=False)
        spec_by = {f.key: s for f, s in zip(futures, specs)}
        for fut in dask_completed(futures):
            try:
                row = fut.result()
            except Exception as exc:  # a worker lost (KilledWorker): the run's row says so
                row = failed_row(spec_by[fut.key], f"{type(exc).__name__}: {exc}")
            finished(row)


def rows_path(table_path: str) -> str:
    """The JSON Lines file of rows beside a table: ``t.json`` -> ``t.rows.jsonl``."""
    root, ext = os.path.splitext(table_path)
    return f"{root if ext.lower() == '.json' else table_path}.rows.jsonl"


def row_line(row: Row) -> str:
    """One row as one line of JSON (written, flushed and synced as its run ends)."""
    return json.dumps(row.as_dict(), sort_keys=True) + "\n"


def read_rows(path: str) -> list[Row]:
    """The rows in a JSON Lines file; a last line cut short by a kill is left out (its run is run
    again), any other bad line is an error naming the file and line."""
    rows: list[Row] = []
    with open(path) as f:
        lines = f.readlines()
    for i, line in enumerate(lines, 1):
        try:
            d = json.loads(line)
            rows.append(Row(**d))
        except (ValueError, TypeError) as exc:
            if i == len(lines) and not line.endswith("\n"):
                break  # the run that was being written when the campaign was killed
            raise ValueError(f"{path}:{i}: not a campaign row ({exc})") from None
    return rows


def table(rows: Iterable[Row]) -> dict[str, Any]:
    """The campaign's JSON document: the rows, without wall times (they are not results)."""
    out = []
    for r in rows:
        d = r.as_dict()
        d.pop("wall_s")
        out.append(d)
    return {"rows": out}
