"""Stop reactions measured in lockstep: each trigger fired at the fastest point of a movement.

The run is a scenario's (``hil.scenario``: embedded bus, design-data rig, lockstep master, an FDC
movement of Table 5.5, the master's safe stop after it); the trigger fires half-way through the
movement (the cycloid's peak speed, Eq 5-3) and the arm is watched for :data:`WATCH_S` after it.
Per axis the run measures the speed at the trigger, the time to standstill (the joint's speed
below :data:`STANDSTILL_DEG_S`, from the plant), the time to outputs off (phases floating) and the
speed then; for the whole arm the hard-stop contacts after the trigger.

``python -m hil.stops`` prints the table SPEC.md's stop table takes its measured times from.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import random
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hil.clock import LockstepClock
from hil.embedded_bus import EmbeddedBus
from hil.faults import Injector
from hil.parallel import map_spawned
from hil.physical import RigParams
from hil.rig import Rig
from hil.scenario import _main, _Watch, parse
from master.master import Master
from master.trajectories import MOVEMENTS
from protocol import messages as m
from protocol.cia402 import CW_DISABLE_VOLTAGE, CW_QUICK_STOP, CW_SHUTDOWN, CW_SWITCH_ON
from protocol.errors import ProtocolError
from protocol.states import NmtCommand
from protocol.timing import SLICES_PER_CYCLE, TICK_HZ

#: How long the arm is watched after the trigger [s].
WATCH_S: float = 2.0
#: A joint that stays slower than this to the end of the watch is at standstill [deg/s] (the
#: firmware's own detection, ``axis_fw.stopping``, stops judging at about 1.6 deg/s).
STANDSTILL_DEG_S: float = 2.0

#: trigger -> (the reaction, the objects that set it)
TRIGGERS: dict[str, tuple[str, str]] = {
    "safe_stop": ("the master's safe stop: quick stop, wait (at most 2 s) until both axes show "
                  "standstill (bit 10), then disable voltage", "0x605A (6)"),
    "disable_operation": ("controlword disable operation: brake to standstill, then T5 (off)",
                          "0x605C (1)"),
    "shutdown": ("controlword shutdown: brake to standstill, then T8 (off)", "0x605B (1)"),
    "disable_voltage": ("controlword disable voltage: brake to standstill, then T9 (off)",
                        "0x605B (1)"),
    "quick_stop": ("controlword quick stop: T11, brake to standstill, stay braked (bit 10 at "
                   "standstill) until disable voltage", "0x605A (6)"),
    "heartbeat_loss": ("master heartbeat lost: FAULT REACTION ACTIVE holds the position for "
                       "0x200A, then FAULT brakes", "0x1016, 0x200A (500 ms), 0x605E (2)"),
    "demand_loss": ("DEMAND lost on axis 1: DEMAND_TIMEOUT, FAULT brakes; axis 2 by the master's "
                    "safe stop", "0x1006, 0x605E (2); 0x605A (6)"),
    "bus_off": ("axis 2 bus-off for 300 ms: fault BUS_OFF, FAULT brakes (EMCY after recovery); "
                "axis 1 by the master's safe stop", "0x605E (2), 0x1029:01 (0); 0x605A (6)"),
    "nmt_stop": ("NMT stop: a quick stop, braked until disable voltage (SDO 0x6040)",
                 "0x605A (6)"),
    "nmt_reset_comm": ("NMT reset communication: a quick stop, braked", "0x605A (6)"),
    "nmt_reset_node": ("NMT reset node: brake to standstill, then the reset (off)",
                       "none (always)"),
    "power_on_reset": ("a power-on reset of axis 1: nothing can brake it (the stage is off at "
                       "once; the run counts the contacts); axis 2 by the master's safe stop",
                       "-"),
}


@dataclass
class StopRun:
    """What one trigger did to the arm."""

    trigger: str
    movement: str
    speed_deg_s: tuple[float, float]  #: joint speeds at the trigger [deg/s]
    #: trigger to standstill per axis, the speed below STANDSTILL_DEG_S from then on [s]
    standstill_s: tuple[float | None, float | None]
    off_s: tuple[float | None, float | None]  #: trigger to outputs off per axis (None: never) [s]
    speed_at_off_deg_s: tuple[float, float]  #: joint speed when the outputs went off [deg/s]
    contacts: int  #: hard-stop contacts in the watch after the trigger
    abort: str = ""  #: the master's error, if its job ended on one
    trace: list[tuple[float, float, float, bool, bool]] = field(default_factory=list, repr=False)


def _doc(trigger: str, movement: str, at_s: float) -> dict[str, Any]:
    until = at_s + 10.0
    faults: dict[str, list[dict[str, Any]]] = {
        "heartbeat_loss": [{"kind": "drop", "nodes": ["master"], "ids": [0x77F], "from_s": at_s,
                            "until_s": until}],
        "demand_loss": [{"kind": "drop", "nodes": ["master"], "ids": [0x201], "from_s": at_s,
                         "until_s": until}],
        "bus_off": [{"kind": "bus_off", "nodes": [2], "from_s": at_s, "until_s": at_s + 0.3}],
        "power_on_reset": [{"kind": "axis_reset", "nodes": [1], "from_s": at_s}],
    }
    return {"name": f"stop-{trigger}", "seed": 0,
            "run": {"job": "fdc", "movement": movement, "after_s": 0.0},
            "fault": faults.get(trigger, [])}


#: triggers fired by the master itself: controlwords (to both axes) and NMT commands (to all)
_CONTROL = {"disable_operation": CW_SWITCH_ON, "shutdown": CW_SHUTDOWN,
            "disable_voltage": CW_DISABLE_VOLTAGE, "quick_stop": CW_QUICK_STOP}
_NMT = {"nmt_stop": NmtCommand.STOP, "nmt_reset_comm": NmtCommand.RESET_COMM,
        "nmt_reset_node": NmtCommand.RESET_NODE}


def run_stop(trigger: str, movement: str = "I", watch_s: float = WATCH_S, seed: int = 0,
             configure: Callable[[Rig], None] | None = None) -> StopRun:
    """Fire ``trigger`` at the fastest point of ``movement`` (FDC) and watch the arm."""
    if trigger not in TRIGGERS:
        raise ValueError(f"trigger {trigger!r}; accepted: {', '.join(TRIGGERS)}")
    mv = next(x for x in MOVEMENTS if x.name == movement)
    at_s = mv.duration_s / 2
    sc = parse(_doc(trigger, movement, at_s))
    params = RigParams(resolver_noise_bits=sc.noise_bits)
    bus = EmbeddedBus()
    try:
        rig = Rig(bus.axis_buses(), params, seed=seed, bus_model=bus)
        if configure is not None:
            configure(rig)
        mst = Master(bus.master_bus, LockstepClock(rig), node_ids=rig.node_ids)
        inj = Injector(list(sc.faults), bus, rig, random.Random(seed))
        watch = _Watch()
        trace: list[tuple[float, float, float, bool, bool]] = []
        fired: dict[str, int] = {}
        arm = inj.arm

        def armed(t0: int) -> None:  # the movement starts: schedule the trigger and the probe
            arm(t0)
            t_fire = t0 + int(round(at_s * TICK_HZ))
            fired["tick"] = t_fire
            bus.at(t_fire, fire)
            bus.at(t_fire, probe)

        def fire(now: int) -> None:
            if trigger in _CONTROL:
                for nid in rig.node_ids:
                    mst.send(m.Control(nid, _CONTROL[trigger]))
            elif trigger in _NMT:
                mst.nmt(_NMT[trigger])
            elif trigger == "safe_stop":
                fired["abort"] = now

        def probe(now: int) -> None:
            x = rig.plant.state.x
            trace.append(((now - fired["tick"]) / TICK_HZ, math.degrees(float(x[2])),
                          math.degrees(float(x[3])),
                          rig.firmwares[0].board.duties() is None,
                          rig.firmwares[1].board.duties() is None))
            if now - fired["tick"] < watch_s * TICK_HZ:
                bus.at(now + SLICES_PER_CYCLE, probe)

        inj.arm = armed  # type: ignore[method-assign]
        sync = mst.sync

        async def sync_or_abort() -> Any:
            if "abort" in fired and mst.operating:
                raise ProtocolError("stop test: the master stops")
            return await sync()

        mst.sync = sync_or_abort  # type: ignore[method-assign]
        contacts0: list[int] = []
        check = rig._check_stops

        def count_from_trigger() -> None:
            check()
            if not contacts0 and "tick" in fired and rig.now >= fired["tick"]:
                contacts0.append(rig.hard_stop_contacts)

        rig._check_stops = count_from_trigger  # type: ignore[method-assign]
        abort, _ = asyncio.run(_main(mst, rig, bus, inj, mv, sc, watch))
        end = fired["tick"] + int(round(watch_s * TICK_HZ))
        if rig.now < end:
            rig.advance_to(end)
        return _measure(trigger, movement, trace, rig.hard_stop_contacts - (contacts0 or [0])[0],
                        abort)
    finally:
        bus.shutdown()


def _measure(trigger: str, movement: str, trace: Sequence[tuple[float, float, float, bool, bool]],
             contacts: int, abort: str) -> StopRun:
    t0, w1, w2, _, _ = trace[0]
    still: list[float | None] = []
    off: list[float | None] = []
    at_off: list[float] = []
    for axis in (0, 1):
        moving = [t for t, *w, _a, _b in trace if abs(w[axis]) >= STANDSTILL_DEG_S]
        if not moving:
            still.append(0.0)
        else:
            after = [t for t, *_w in trace if t > moving[-1]]
            still.append(after[0] if after else None)  # None: still moving at the end
        row = next((r for r in trace if r[3 + axis]), None)
        off.append(None if row is None else row[0])
        at_off.append(0.0 if row is None else abs(row[1 + axis]))
    return StopRun(trigger, movement, (w1, w2), (still[0], still[1]), (off[0], off[1]),
                   (at_off[0], at_off[1]), contacts, abort, list(trace))


def _fmt(t: float | None) -> str:
    return "-" if t is None else f"{t * 1000:.0f}"


def _worst(values: Sequence[float | None]) -> float | None:
    """The largest of the times, None (never within the watch) being the worst."""
    return None if any(v is None for v in values) else max(v for v in values if v is not None)


def spec_rows(runs: Sequence[StopRun]) -> list[str]:
    """SPEC.md's stop table: per trigger the reaction, the objects that set it, and over the
    movements run the longest time to standstill and to outputs off of either axis, and the
    contacts."""
    rows = ["| Trigger | Reaction | Set by (default) | To standstill [ms] | To outputs off [ms] "
            "| Contacts |", "|---|---|---|---|---|---|"]
    for trig, (reaction, objects) in TRIGGERS.items():
        mine = [r for r in runs if r.trigger == trig]
        if not mine:
            continue
        still = _worst([t for r in mine for t in r.standstill_s])
        offs = [t for r in mine for t in r.off_s if t is not None]
        off = max(offs) if offs else None
        rows.append(f"| {trig} | {reaction} | {objects} | {_fmt(still)} | "
                    f"{_fmt(off) if off is not None else 'braked'} | "
                    f"{sum(r.contacts for r in mine)} |")
    return rows


def _run_pair(pair: tuple[str, str]) -> StopRun:
    return run_stop(*pair)


def run_all(triggers: Sequence[str] = tuple(TRIGGERS),
            movements: Sequence[str] = ("I", "II", "III", "IV"),
            workers: int | None = None) -> list[StopRun]:
    """:func:`run_stop` for every trigger on every movement, in that order; the runs are
    independent lockstep runs, shared by ``workers`` processes (default
    :func:`hil.parallel.workers`: two where a second core is free). The same runs either way."""
    return map_spawned(_run_pair, [(t, mv) for t in triggers for mv in movements], workers)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hil.stops", description=__doc__.split("\n")[0])
    ap.add_argument("--movements", default="I,II,III,IV")
    ap.add_argument("--triggers", default=",".join(TRIGGERS))
    ap.add_argument("--runs", action="store_true", help="one row per run, not SPEC.md's table")
    a = ap.parse_args(argv)
    bad = [t for t in a.triggers.split(",") if t not in TRIGGERS]
    if bad:
        ap.error(f"--triggers: unknown {', '.join(bad)}; accepted: {', '.join(TRIGGERS)}")
    runs = run_all(a.triggers.split(","), a.movements.split(","))
    if not a.runs:
        sys.stdout.write("\n".join(spec_rows(runs)) + "\n")
        return 0
    out = sys.stdout.write
    out("| Trigger | Movement | Speed at trigger [deg/s] | To standstill [ms] | To outputs off [ms] "
        "| Speed at off [deg/s] | Contacts |\n|---|---|---|---|---|---|---|\n")
    for r in runs:
        out(f"| {r.trigger} | {r.movement} | {r.speed_deg_s[0]:.0f}, {r.speed_deg_s[1]:.0f} "
            f"| {_fmt(r.standstill_s[0])}, {_fmt(r.standstill_s[1])} "
            f"| {_fmt(r.off_s[0])}, {_fmt(r.off_s[1])} "
            f"| {r.speed_at_off_deg_s[0]:.1f}, {r.speed_at_off_deg_s[1]:.1f} | {r.contacts} |\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
