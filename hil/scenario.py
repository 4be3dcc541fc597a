"""Seeded, replayable fault scenarios (TOML files in ``hil/scenarios/``) and their runner.

A scenario file::

    name = "frame-loss-5pct"
    summary = "5 % random frame loss during an FDC movement"
    seed = 3

    [run]
    job = "fdc"            # "fdc" (full dynamic compensation in the master) or "ij" (axis-local)
    movement = "I"         # a Table 5.5 movement
    after_s = 1.0          # the rig runs on after the master's job ends [s] (its reaction)

    [[fault]]              # any number; windows are relative to the start of the movement
    kind = "drop"          # see hil.faults (KINDS: the kinds and their parameters)
    probability = 0.05
    from_s = 0.0
    until_s = 0.9
    nodes = ["master", 1, 2]

    [expect]               # checked against the measured figures (FIGURES)
    completes = true
    dropped_min = 1
    tip_error_ratio_max = 2.0

An ``[expect]`` key is a figure (equal), or a figure with ``_min``, ``_max`` or ``_contains``.
The run: the embedded bus (:mod:`hil.embedded_bus`), the rig, the lockstep clock and the master;
discovery, enable, configuration, the factory RotOffset (what commissioning finds, from the rig's
rotor alignment: commissioning itself takes 15 s of robot time); the arm rests at home from
power-up (five SYNC periods of rest); then the faults are armed, the movement runs, and the
master's safe stop follows (no homing move after it). Same file and seed: byte-identical CAN logs.
"""

from __future__ import annotations

import asyncio
import math
import random
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from axis_fw.commutation import POLE_PAIRS
from hil import scenario_schema
from hil.buses import can_log
from hil.canbus import ErrorState, Transmission
from hil.canbus.records import BusEvent
from hil.clock import LockstepClock
from hil.embedded_bus import MASTER, EmbeddedBus
from hil.faults import BABBLER, KINDS, PARAM_RANGES, Fault, Injector
from hil.physical import RigParams
from hil.rig import Rig
from master.experiment import Experiment, ExperimentConfig, MovementResult
from master.master import Master
from master.trajectories import MOVEMENTS
from protocol.dictionary import Ix
from protocol.errors import IcddrError
from protocol.faults import FaultCode
from protocol.timing import SLICES_PER_CYCLE, TICK_HZ, TICK_S

JOBS = ("fdc", "ij")
#: Measured figures, with their meaning (what ``[expect]`` may name).
FIGURES: dict[str, str] = {
    "completes": "the master's job ended normally",
    "abort": "the master's error message, if it stopped",
    "tip_error_mm": "max tip error of the movement over the periods with a real FEEDBACK from "
                    "every axis [mm] (nan if it did not complete)",
    "tip_error_all_mm": "max tip error over every period, stand-ins for lost FEEDBACKs included [mm]",
    "reference_tip_error_mm": "the same run without faults [mm]",
    "tip_error_ratio": "tip_error_mm / reference_tip_error_mm",
    "frames": "good frames on the bus",
    "error_frames": "error frames on the bus",
    "bus_load_mean": "bus load from the movement start to the end of the master's job (0..1)",
    "bus_load_max": "highest bus load over 10 ms windows in that span (0..1)",
    "master_latency_max_us": "longest queueing of a master frame (submission to SOF) [us]",
    "dropped": "frames dropped at the sender", "delayed": "frames delayed",
    "duplicated": "frames duplicated", "reordered": "frames held back and reordered",
    "truncated": "frames truncated", "corrupted": "transmissions destroyed (CRC error)",
    "disturbances": "error frames injected", "babbled": "frames of the babbling node",
    "bus_off_count": "times a node went bus-off", "recoveries": "bus-off recoveries",
    "all_error_active": "every node error-active at the end",
    "final_states": "each node's fault-confinement state and TEC at the end",
    "stale_feedback": "FEEDBACKs the master reused", "demand_refused": "DEMANDs refused (0x2009)",
    "rx_errors": "malformed or unknown frames counted by the axes (0x2005)",
    "uncounted_malformed": "truncated frames minus those the axes counted",
    "axis_faults": "latching faults the axes reported by EMCY (names, comma-separated)",
    "zero_v_after_s": "fault onset to every axis at 0 V for good [s] (inf: never)",
    "zero_v_after_hb_s": "last master heartbeat to every axis at 0 V for good [s] (inf: never)",
    "axes_safe_at_end": "every axis braked (all phases at one duty), or floating with its joint "
                        "at rest (below 2 deg/s), at the end of the watch",
    "hard_stop_contacts": "hard-stop contacts of the arm over the run and the watch after it "
                          "(expected 0 unless the scenario says why: contacts_why)",
    "watch_s": "how long the arm was watched after the fault's onset [s] (at least 2 s, then "
               "until it is at rest)",
}
#: The watch after the fault's onset: at least this long [s] ...
WATCH_MIN_S: float = 2.0
#: ... then until every joint is below this speed [deg/s] ...
REST_DEG_S: float = 2.0
#: ... or this long at most [s].
WATCH_MAX_S: float = 6.0
_SUFFIXES = ("_min", "_max", "_contains")
_LOAD_WINDOW_TICKS = TICK_HZ // 100


class ScenarioError(IcddrError, ValueError):
    """A scenario file that does not follow the format (names the file and the key)."""


@dataclass(frozen=True)
class Scenario:
    name: str
    summary: str
    path: str
    seed: int = 0
    job: str = "fdc"
    movement: str = "I"
    after_s: float = 1.0
    noise_bits: int = 3
    max_missed_feedback: int = 1
    faults: tuple[Fault, ...] = ()
    expect: tuple[tuple[str, Any], ...] = ()
    #: why the scenario expects hard-stop contacts ("" : it expects none)
    contacts_why: str = ""


# ------------------------------------------------------------------ loading
def library_dir() -> Path:
    return Path(str(resources.files("hil").joinpath("scenarios")))


def library() -> list[Scenario]:
    """Every scenario of ``hil/scenarios/``, by file name."""
    return [load(p) for p in sorted(library_dir().glob("*.toml"))]


def load(path: str | Path) -> Scenario:
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"--scenario: cannot read {str(p)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: not UTF-8 text (byte {exc.start}): a scenario is a TOML "
                            "file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not TOML: {exc}") from None
    scenario_schema.check(doc, str(p))  # types and ranges, one line naming the key
    return parse(doc, str(p))


def _need(cond: bool, where: str, msg: str) -> None:
    if not cond:
        raise ScenarioError(f"{where}: {msg}")


def parse(doc: dict[str, Any], where: str = "<scenario>") -> Scenario:
    known_top = {"name", "summary", "seed", "run", "fault", "expect", "contacts_why"}
    extra = set(doc) - known_top
    _need(not extra, where, f"unknown key(s) {sorted(extra)}; accepted: {sorted(known_top)}")
    _need(isinstance(doc.get("name"), str), where, "'name' (a string) is required")
    run = doc.get("run", {})
    run_keys = {"job", "movement", "after_s", "noise_bits", "max_missed_feedback"}
    _need(isinstance(run, dict) and not set(run) - run_keys, where,
          f"[run] accepts {sorted(run_keys)}")
    job = run.get("job", "fdc")
    _need(job in JOBS, where, f"[run] job {job!r}; accepted: {', '.join(JOBS)}")
    mv_names = [m.name for m in MOVEMENTS]
    mv = run.get("movement", "I")
    _need(mv in mv_names, where, f"[run] movement {mv!r}; accepted: {', '.join(mv_names)}")
    faults = [parse_fault(f, f"{where}: [[fault]] {i + 1}")
              for i, f in enumerate(doc.get("fault", []))]
    expect = []
    for k, v in doc.get("expect", {}).items():
        base = next((k[:-len(s)] for s in _SUFFIXES if k.endswith(s) and k[:-len(s)] in FIGURES), k)
        _need(base in FIGURES, where, f"[expect] {k!r} names no figure; figures: {', '.join(FIGURES)}")
        expect.append((k, v))
    why = doc.get("contacts_why", "")
    _need(isinstance(why, str), where, "'contacts_why' must be a string")
    _need(bool(why) == any(k.startswith("hard_stop_contacts") for k, _ in expect), where,
          "a scenario expects hard-stop contacts ([expect] hard_stop_contacts...) exactly when it "
          "says why (contacts_why = \"...\"); without both it expects 0")
    return Scenario(doc["name"], doc.get("summary", ""), where, int(doc.get("seed", 0)), job, mv,
                    float(run.get("after_s", 1.0)), int(run.get("noise_bits", 3)),
                    int(run.get("max_missed_feedback", 1)), tuple(faults), tuple(expect), why)


def parse_fault(f: Any, where: str) -> Fault:
    """One ``[[fault]]`` table (or a live injection's request, ``hil.live_faults``): its kind, its
    parameters (numbers within :data:`hil.faults.PARAM_RANGES`), window and targets; a
    :class:`ScenarioError` naming ``where`` and the key otherwise."""
    _need(isinstance(f, dict), where, "a fault is a table of keys")
    kind = f.get("kind")
    _need(kind in KINDS, where, f"kind {kind!r}; accepted: {', '.join(KINDS)}")
    params = dict(KINDS[kind])
    common = {"kind", "from_s", "until_s", "nodes", "ids"}
    bad = set(f) - common - set(params)
    _need(not bad, where, f"unknown key(s) {sorted(bad)} for {kind}; accepted: "
          f"{sorted(common | set(params))}")
    for k in params:
        if k in f:
            ok = isinstance(f[k], int | float) and not isinstance(f[k], bool)
            _need(ok, where, f"{k} must be a number")
            lo, hi = PARAM_RANGES[k]
            _need(ok and lo <= f[k] <= hi, where, f"{k} {f[k]!r} out of range; accepted: {lo:g} .. {hi:g}")
            params[k] = f[k]
    for k in ("from_s", "until_s"):
        if k in f:
            ok = isinstance(f[k], int | float) and not isinstance(f[k], bool) and f[k] >= 0
            _need(ok, where, f"{k} must be a number of seconds >= 0")
    nodes = f.get("nodes", ())
    _need(isinstance(nodes, list | tuple) and all(n in (MASTER, 1, 2) for n in nodes), where,
          "nodes: accepted \"master\", 1, 2")
    ids = f.get("ids", ())
    _need(isinstance(ids, list | tuple) and all(isinstance(x, int) and 0 <= x <= 0x7FF for x in ids),
          where, "ids: CAN identifiers 0 .. 0x7FF")
    return Fault(kind, float(f.get("from_s", 0.0)), float(f.get("until_s", 1e9)), tuple(nodes),
                 tuple(int(x) for x in ids), params)


# ------------------------------------------------------------------ running
def factory_rot_offsets(params: RigParams) -> tuple[int, int]:
    """The RotOffset commissioning finds [counts] (appendix B), from the rotor alignments: the
    field angle 6 (position - RotOffset) must lead the rotor by 90 deg electrical."""
    period = 65536 / POLE_PAIRS
    return tuple(int(round((-(a + math.pi / 2)) * 65536 / (2 * math.pi * POLE_PAIRS) % period))
                 for a in params.rotor_alignment_rad)  # type: ignore[return-value]


def _zero_v(board: Any) -> bool:
    d = board.duties()
    return d is None or d[0] == d[1] == d[2]


@dataclass
class _Watch:
    """Probes and bus records of one run."""

    last_hot: list[int] = field(default_factory=lambda: [0, 0])  #: last tick an axis drove [ticks]
    last_hb: int = 0  #: last master heartbeat delivered [ticks]
    latency_bits: int = 0
    emcy_faults: set[str] = field(default_factory=set)
    t0: int = 0
    t_end: int = 0
    #: per position sample the experiment took: did some axis's FEEDBACK stand in for a lost one
    stand_in: list[bool] = field(default_factory=list)
    watched_s: float = 0.0  #: the watch after the onset [s] (``_watch_arm``)
    watching: bool = False  #: the master's job and after_s are over: only the arm is watched


def run(sc: Scenario, log_path: str | None = None, with_faults: bool = True,
        params: RigParams | None = None) -> dict[str, Any]:
    """Run one scenario; return its measured figures."""
    return run_with_result(sc, log_path, with_faults, params)[0]


def run_with_result(sc: Scenario, log_path: str | None = None, with_faults: bool = True,
                    params: RigParams | None = None) -> tuple[dict[str, Any], MovementResult | None]:
    """Run one scenario; return its measured figures and the movement's result (None: the run
    did not complete). ``params``: the robot (default the design data with the scenario's
    resolver noise)."""
    if params is None:
        params = RigParams(resolver_noise_bits=sc.noise_bits)
    rng = random.Random(sc.seed)
    movement = next(m for m in MOVEMENTS if m.name == sc.movement)
    faults = list(sc.faults) if with_faults else []
    watch = _Watch()
    with can_log(log_path) as log:
        extra = (BABBLER,) if any(f.kind == "babbler" for f in faults) else ()
        bus = EmbeddedBus(log=log.on_message_received if log else None, extra_nodes=extra)
        try:
            rig = Rig(bus.axis_buses(), params, seed=sc.seed, bus_model=bus)
            mst = Master(bus.master_bus, LockstepClock(rig), node_ids=rig.node_ids)
            mst.max_missed_feedback = sc.max_missed_feedback
            inj = Injector(faults, bus, rig, rng)
            bus.observers.append(_recorder(watch, bus))
            outcome = asyncio.run(_main(mst, rig, bus, inj, movement, sc, watch))
            watch.t_end = rig.now
            rig.advance_to(rig.now + int(round(sc.after_s * TICK_HZ)))
            watch.watching = True  # the master is gone: its heartbeat's loss is no finding
            watch.watched_s = _watch_arm(rig, inj, watch)
            return _figures(outcome, rig, bus, mst, inj, watch), outcome[1]
        finally:
            bus.shutdown()


async def _main(mst: Master, rig: Rig, bus: EmbeddedBus, inj: Injector, mv: Any, sc: Scenario,
                watch: _Watch) -> tuple[str, MovementResult | None]:
    exp = Experiment(mst, ExperimentConfig(fdc="pd", movements=(mv,)))
    try:
        try:
            await mst.sleep(0.01)
            await mst.discover()
            await mst.enable()
            mst.sync_phase_s = exp.cfg.sync_phase_s
            await exp.configure()
            for nid, r in zip(rig.node_ids, factory_rot_offsets(rig.params)):
                await mst.write(nid, Ix.ROT_OFFSET, r)
            for _ in range(5):  # the arm rests at home (0, 0) from power-up: no homing move
                await mst.sync()
                await mst.end_of_period()
            watch.t0 = rig.now
            _watch_stand_ins(exp, mst, watch)
            inj.arm(rig.now)
            _probe(rig, bus, watch)

            async def no_homing(duration_s: float = 1.0) -> None:  # after the movement: the safe stop
                return None

            exp.move_home = no_homing  # type: ignore[method-assign]
            res = await (exp.run_fdc(mv) if sc.job == "fdc" else exp.run_ij(mv))
            return "", res
        finally:
            await mst.safe_stop()
    except IcddrError as exc:
        return str(exc), None


def _at_rest(rig: Rig) -> bool:
    x = rig.plant.state.x
    return max(abs(float(x[2])), abs(float(x[3]))) < math.radians(REST_DEG_S)


def _watch_arm(rig: Rig, inj: Injector, watch: _Watch) -> float:
    """Run the rig on until :data:`WATCH_MIN_S` after the fault's onset (the movement's start
    without one), then on until the arm is at rest, at most :data:`WATCH_MAX_S`; returns how long
    it was watched after the onset [s]."""
    c = inj.counters
    onset = c.onset_tick if c.onset_tick is not None else watch.t0
    rig.advance_to(max(rig.now, onset + int(round(WATCH_MIN_S * TICK_HZ))))
    end = onset + int(round(WATCH_MAX_S * TICK_HZ))
    while not _at_rest(rig) and rig.now < end:
        rig.advance_to(min(end, rig.now + SLICES_PER_CYCLE * 15))  # 10 ms
    return (rig.now - onset) / TICK_HZ


def _safe(rig: Rig) -> bool:
    """Every axis braked (all phases at one duty), or floating with its joint at rest."""
    x = rig.plant.state.x
    rest = math.radians(REST_DEG_S)
    for i, fw in enumerate(rig.firmwares):
        d = fw.board.duties()
        if d is None and abs(float(x[2 + i])) >= rest:
            return False
        if d is not None and not d[0] == d[1] == d[2]:
            return False
    return True


def _watch_stand_ins(exp: Experiment, mst: Master, watch: _Watch) -> None:
    """Record, for every position sample the experiment takes, whether it is a stand-in."""
    sample = exp._positions_rad

    def positions() -> Any:
        watch.stand_in.append(any(ax.missed_feedback for ax in mst.axes.values()))
        return sample()

    exp._positions_rad = positions  # type: ignore[method-assign]


def _measured_tip_error(res: MovementResult | None, watch: _Watch) -> float:
    """The movement's max tip error [mm] over the samples of real FEEDBACKs: a stand-in is the
    master's guess of a position it did not receive, not a measurement of the arm."""
    if res is None:
        return math.nan
    flags = watch.stand_in[-len(res.tip_error_mm):]  # run_fdc samples once more before its loop
    real = [e for e, stale in zip(res.tip_error_mm, flags) if not stale]
    return max(real) if real else math.nan


def _probe(rig: Rig, bus: EmbeddedBus, watch: _Watch) -> None:
    """From now on, every 16-slice cycle: which axes still drive a voltage."""
    def look(now: int) -> None:
        for i, fw in enumerate(rig.firmwares):
            if not _zero_v(fw.board):
                watch.last_hot[i] = now
        bus.at(now + SLICES_PER_CYCLE, look)

    bus.at(rig.now, look)


def _recorder(watch: _Watch, bus: EmbeddedBus) -> Callable[[BusEvent], None]:
    def see(ev: BusEvent) -> None:
        if not isinstance(ev, Transmission):
            return
        if ev.sender == MASTER:
            if ev.can_id == 0x77F:
                watch.last_hb = ev.delivery_tick
            if watch.t0 and bus.last_queueing_bits > watch.latency_bits:
                watch.latency_bits = bus.last_queueing_bits
        elif (0x081 <= ev.can_id <= 0x0FF and len(ev.data) >= 4 and ev.data[3] not in (0, 6, 9)
              and not watch.watching):
            try:
                watch.emcy_faults.add(FaultCode(ev.data[3]).name)
            except ValueError:
                watch.emcy_faults.add(str(ev.data[3]))
    return see


def _figures(outcome: tuple[str, MovementResult | None], rig: Rig, bus: EmbeddedBus, mst: Master,
             inj: Injector, watch: _Watch) -> dict[str, Any]:
    abort, res = outcome
    c = inj.counters
    m = bus.model
    onset = c.onset_tick if c.onset_tick is not None else watch.t0
    hot = max(watch.last_hot)
    zero_v = all(_zero_v(fw.board) for fw in rig.firmwares)
    t_end = max(watch.t_end, watch.t0 + _LOAD_WINDOW_TICKS)
    loads = [bus.load(t, t + _LOAD_WINDOW_TICKS) for t in range(watch.t0, t_end - _LOAD_WINDOW_TICKS + 1,
                                                                  _LOAD_WINDOW_TICKS)] or [0.0]
    rx_errors = sum(fw.rx_errors for fw in rig.firmwares)
    changes = m.state_changes
    return {
        "completes": res is not None,
        "abort": abort,
        "robot_s": rig.now * TICK_S,
        "tip_error_mm": _measured_tip_error(res, watch),
        "tip_error_all_mm": res.max_tip_error_mm if res is not None else math.nan,
        "frames": bus.frames,
        "error_frames": bus.error_frames,
        "bus_load_mean": bus.load(watch.t0, t_end),
        "bus_load_max": max(loads),
        "master_latency_max_us": m.timebase.bits_to_seconds(watch.latency_bits) * 1e6,
        "dropped": c.dropped, "delayed": c.delayed, "duplicated": c.duplicated,
        "reordered": c.reordered, "truncated": c.truncated, "corrupted": c.corrupted,
        "disturbances": c.disturbances, "babbled": c.babbled,
        "bus_off_count": sum(1 for s in changes if s.new is ErrorState.BUS_OFF),
        "recoveries": sum(1 for s in changes if s.cause == "bus-off recovery"),
        "all_error_active": all(m.status(n).state is ErrorState.ACTIVE for n in m.nodes),
        "final_states": ",".join(f"{n}:{m.status(n).state.value}/TEC {m.status(n).tec}" for n in m.nodes),
        "stale_feedback": mst.stale_feedback,
        "demand_refused": sum(int(fw.store.get(Ix.STALE_DEMANDS)) for fw in rig.firmwares),
        "rx_errors": rx_errors,
        "uncounted_malformed": c.truncated - rx_errors,
        "axis_faults": ",".join(sorted(watch.emcy_faults)),
        "zero_v_after_s": (math.inf if not zero_v
                           else max(0, hot + SLICES_PER_CYCLE - onset) / TICK_HZ),
        "zero_v_after_hb_s": (math.inf if not zero_v
                              else max(0, hot + SLICES_PER_CYCLE - watch.last_hb) / TICK_HZ),
        "axes_safe_at_end": _safe(rig),
        "hard_stop_contacts": rig.hard_stop_contacts,
        "watch_s": watch.watched_s,
    }


@lru_cache(maxsize=16)
def _reference_tip_error(job: str, movement: str, seed: int, noise_bits: int, max_missed: int,
                         params: RigParams | None = None) -> float:
    """The fault-free run's tip error [mm] (cached: several scenarios share it)."""
    sc = Scenario("reference", "", "<reference>", seed, job, movement, 0.0, noise_bits, max_missed)
    return float(run(sc, with_faults=False, params=params)["tip_error_mm"])


# ------------------------------------------------------------------ checking
def needs_reference(sc: Scenario) -> bool:
    return any(k.startswith(("tip_error_ratio", "reference_tip_error")) for k, _ in sc.expect)


def evaluate(sc: Scenario, log_path: str | None = None) -> tuple[dict[str, Any], list[str]]:
    """Run ``sc`` and check its ``[expect]``: (figures, failed expectations)."""
    fig, failed, _ = evaluate_with_result(sc, log_path)
    return fig, failed


def evaluate_with_result(sc: Scenario, log_path: str | None = None, params: RigParams | None = None
                         ) -> tuple[dict[str, Any], list[str], MovementResult | None]:
    """:func:`evaluate`, with the movement's result, on the robot ``params`` (the fault-free
    reference runs on the same robot)."""
    fig, res = run_with_result(sc, log_path, params=params)
    if needs_reference(sc):
        ref = _reference_tip_error(sc.job, sc.movement, sc.seed, sc.noise_bits, sc.max_missed_feedback,
                                   params)
        fig["reference_tip_error_mm"] = ref
        fig["tip_error_ratio"] = fig["tip_error_mm"] / ref if ref > 0 else math.inf
    return fig, check(sc, fig), res


def check(sc: Scenario, fig: dict[str, Any]) -> list[str]:
    failed = []
    if not sc.contacts_why and fig.get("hard_stop_contacts", 0) != 0:
        failed.append(f"hard_stop_contacts = 0 (the scenario gives no contacts_why): measured "
                      f"{fig['hard_stop_contacts']!r}")
    for key, want in sc.expect:
        suffix = next((s for s in _SUFFIXES if key.endswith(s) and key[:-len(s)] in FIGURES), "")
        name = key[:-len(suffix)] if suffix else key
        got = fig.get(name)
        if got is None:
            failed.append(f"{key}: figure not measured")
            continue
        if suffix == "_min":
            ok = got >= want
        elif suffix == "_max":
            ok = got <= want
        elif suffix == "_contains":
            ok = str(want) in str(got)
        else:
            ok = got == want
        if not ok:
            failed.append(f"{key} = {want!r}: measured {got!r}")
    return failed


def format_figures(fig: dict[str, Any]) -> list[str]:
    out = []
    for k, v in fig.items():
        if isinstance(v, float):
            out.append(f"  {k:<24} {v:.4g}")
        else:
            out.append(f"  {k:<24} {v!r}" if isinstance(v, str) else f"  {k:<24} {v}")
    return out
