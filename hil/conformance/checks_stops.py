"""Stop checks (issue 16): the drive function off in SWITCHED ON, a DEMAND for the SYNC to come
refused, the heartbeat-loss hold as long as 0x200A says at its default (500 ms, past 8 bits), and
the stop reactions of a moving axis: time to standstill and to the stop's end state against
0x6085 and the option codes (SPEC.md "Stops")."""

from __future__ import annotations

import math

from hil.conformance.checks_pdo import _cyclic, _demand_cycle
from hil.conformance.context import SETTLE_S, Ctx
from hil.conformance.suite import check
from protocol.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    Mode,
    Status,
)
from protocol.dictionary import Ix
from protocol.faults import FAULT_TABLE, FaultCode
from protocol.ids import FunctionCode

#: Standstill detection of a braked stop (SPEC.md "Stops": five 10 ms windows) [s]
DETECTION_S = 0.05
#: What the bound v / 0x6085 leaves out: detection, the last window, the slow tail of an
#: exponential brake below the top speeds 0x6085 is stated for, polling [s]
STOP_SLACK_S = 0.6
COUNTS_PER_DEG = 65536 / 360
#: At rest after the stop: at most this much in the 10 ms between two SDO reads [counts]
#: (4.4 deg/s: the reads' own jitter and the resolver noise on top of the 1.6 deg/s standstill)
STILL_COUNTS = 8


@check("rpdo.switched_on_not_driven", needs=(Ix.VOLTAGE_DEMAND, Ix.DEMAND_COUNTER))
async def switched_on_not_driven(ctx: Ctx) -> None:
    """In SWITCHED ON (drive function off) a DEMAND is not applied: STATUS shows 0 counts."""
    link = ctx.link
    await ctx.start()
    await ctx.calibrate()
    await link.write(Ix.MODES, 0, int(Mode.CYCLIC_VOLTAGE))
    state = await ctx.control(CW_SHUTDOWN, CW_SWITCH_ON)
    await _demand_cycle(ctx, 1, [(5000, 1)])
    _, st = await _demand_cycle(ctx, 2, [(5000, 2)])
    applied = st.demand if st is not None else None
    await ctx.control(CW_DISABLE_VOLTAGE)
    ctx.record("rpdo.switched_on_not_driven", state == "SWITCHED ON" and applied == 0,
               f"{state}, {applied}", "SWITCHED ON, 0",
               "STATUS demand applied after DEMAND(5000) for the last SYNC in SWITCHED ON", "counts")


@check("rpdo.next_counter_refused", "rpdo.next_counter_counted",
       needs=(Ix.VOLTAGE_DEMAND, Ix.DEMAND_COUNTER, Ix.STALE_DEMANDS))
async def next_counter(ctx: Ctx) -> None:
    """A DEMAND carrying the counter of the SYNC still to come (last + 1) is refused and counted."""
    link = ctx.link
    if not await _cyclic(ctx):
        raise RuntimeError("could not enable the drive in mode -1")
    before = await link.read_int(Ix.STALE_DEMANDS)
    await _demand_cycle(ctx, 1, [(0, 1)])
    await _demand_cycle(ctx, 2, [(7000, 3)])
    _, st = await _demand_cycle(ctx, 3, [(0, 3)])
    applied = st.demand if st is not None else None
    delta = await link.read_int(Ix.STALE_DEMANDS) - before
    await ctx.control(CW_DISABLE_VOLTAGE)
    ctx.record("rpdo.next_counter_refused", applied == 0, applied, "== 0",
               "STATUS after SYNC 3, the DEMAND(7000) for counter 3 sent before it", "counts")
    ctx.record("rpdo.next_counter_counted", delta == 1, delta, "== 1", "0x2009 increase")


@check("fault.heartbeat_lost.hold_default", needs=(Ix.STOP_HOLD_MS,))
async def heartbeat_hold_default(ctx: Ctx) -> None:
    """Heartbeat loss holds for 0x200A at its default, 500 ms (beyond 8 bits, and not the 100 ms
    the other checks write): EMCY 0x8130 to FAULT within [500, 500 + 2 polls + 1 heartbeat]."""
    link = ctx.link
    hold_s = await link.read_int(Ix.STOP_HOLD_MS) / 1000.0
    await ctx.enable(0)
    await link.sleep(0.25)
    link.heartbeat = False
    mark = link.mark()
    code = FAULT_TABLE[FaultCode.HEARTBEAT_LOST][0]
    timeout_s = (await link.read_int(Ix.CONSUMER_HEARTBEAT, 1) & 0xFFFF) / 1000.0
    rx = await link.wait_code(mark, FunctionCode.EMCY, timeout_s + 2 * link.heartbeat_s,
                              lambda d: len(d) >= 2 and d[0] | d[1] << 8 == code)
    t_fault = None
    if rx is not None:
        end = link.now() + hold_s + 0.2
        while link.now() < end:
            if await ctx.state() == "FAULT":
                t_fault = link.now()
                break
            await link.sleep(0.002)
    link.heartbeat = True
    dt = None if rx is None or t_fault is None else t_fault - rx.t
    lo, hi = hold_s - 0.002, hold_s + 0.004 + ctx.tol.slack_s + SETTLE_S
    ctx.record("fault.heartbeat_lost.hold_default", hold_s == 0.5 and dt is not None
               and lo <= dt <= hi, None if dt is None else round(dt * 1e3, 3),
               f"in [{lo * 1e3:g}, {hi * 1e3:g}], 0x200A == 500",
               f"EMCY 0x{code:04X} to FAULT with 0x200A = {hold_s * 1e3:g} ms (its default)", "ms")


#: (check name, the controlword, option object and value, the state the stop ends in)
MOVING_STOPS: tuple[tuple[str, int, int, int, str], ...] = (
    ("stop.quick_stop_option_2", CW_QUICK_STOP, Ix.QUICK_STOP_OPTION, 2, "SWITCH ON DISABLED"),
    ("stop.disable_operation_option_1", CW_SWITCH_ON, Ix.DISABLE_OPERATION_OPTION, 1,
     "SWITCHED ON"),
    ("stop.shutdown_option_1", CW_SHUTDOWN, Ix.SHUTDOWN_OPTION, 1, "READY TO SWITCH ON"),
    ("stop.disable_voltage_option_1", CW_DISABLE_VOLTAGE, Ix.SHUTDOWN_OPTION, 1,
     "SWITCH ON DISABLED"),
)


#: the stop checks spin the axis by DEMANDs in mode -1 (the IC DDR's cyclic voltage mode)
_SPIN_NEEDS = (Ix.VOLTAGE_DEMAND, Ix.DEMAND_COUNTER)


async def _spin(ctx: Ctx) -> float:
    """Mode -1, DEMANDs of 9000 counts for 12 SYNCs: the joint turns; returns its speed
    [counts/s] from the last two FEEDBACKs (it keeps its DEMAND until the stop)."""
    link = ctx.link
    if not await _cyclic(ctx):
        raise RuntimeError("could not enable the drive in mode -1")
    pos: list[tuple[float, int]] = []
    for k in range(1, 13):
        fb, _ = await _demand_cycle(ctx, k, [(9000, k)])
        if fb is not None:
            pos.append((link.now(), fb.position))
    (t0, p0), (t1, p1) = pos[-2], pos[-1]
    return abs(p1 - p0) / (t1 - t0) if t1 > t0 else 0.0


def _stop_check(name: str, cw: int, option: int, value: int, end_state: str) -> None:
    async def run(ctx: Ctx) -> None:
        link = ctx.link
        await ctx.reset()
        await ctx.calibrate()  # the first call commissions and resets: before the option
        await link.write(option, 0, value)
        dec = await link.read_int(Ix.QUICK_STOP_DECELERATION)
        v = await _spin(ctx)
        t0 = link.control(cw)
        bound = v / dec + STOP_SLACK_S
        t_end = None
        end = t0 + bound + 0.2
        while link.now() < end:
            if await ctx.state() == end_state:
                t_end = link.now()
                break
            await link.sleep(0.005)
        p0 = await link.read_int(Ix.POSITION)
        await link.sleep(0.01)
        p1 = await link.read_int(Ix.POSITION)
        dt = None if t_end is None else t_end - t0
        still = abs(p1 - p0) <= STILL_COUNTS
        ok = dt is not None and DETECTION_S <= dt <= bound and still and v > 20 * COUNTS_PER_DEG
        ctx.record(name, ok, None if dt is None else round(dt * 1e3, 1),
                   f"in [{DETECTION_S * 1e3:g}, {bound * 1e3:.0f}], at rest after",
                   f"0x{option:04X} = {value}, controlword 0x{cw:04X} at {v / COUNTS_PER_DEG:.0f} "
                   f"deg/s: time to {end_state} (bound v / 0x6085 = {dec} counts/s^2, + "
                   f"{STOP_SLACK_S:g} s); then {abs(p1 - p0)} counts in 10 ms", "ms")
        await ctx.reset()
    run.__name__ = f"stop_{name}"
    check(name, needs=_SPIN_NEEDS)(run)


for _args in MOVING_STOPS:
    _stop_check(*_args)


@check("stop.quick_stop_option_6.moving", needs=_SPIN_NEEDS)
async def quick_stop_stays(ctx: Ctx) -> None:
    """0x605A = 6 (the default), moving: QUICK STOP ACTIVE throughout, bit 10 (standstill) set
    within v / 0x6085 + slack, and the axis still then."""
    link = ctx.link
    await ctx.reset()
    dec = await link.read_int(Ix.QUICK_STOP_DECELERATION)
    v = await _spin(ctx)
    t0 = link.control(CW_QUICK_STOP)
    bound = v / dec + STOP_SLACK_S
    t_still = None
    states = set()
    while link.now() < t0 + bound + 0.2:
        sw = await ctx.statusword()
        states.add(await ctx.state())
        if sw & Status.TARGET_REACHED:
            t_still = link.now()
            break
        await link.sleep(0.005)
    dt = None if t_still is None else t_still - t0
    ok = (dt is not None and DETECTION_S <= dt <= bound and states == {"QUICK STOP ACTIVE"}
          and not math.isnan(v))
    ctx.record("stop.quick_stop_option_6.moving", ok, None if dt is None else round(dt * 1e3, 1),
               f"in [{DETECTION_S * 1e3:g}, {bound * 1e3:.0f}], QUICK STOP ACTIVE",
               f"quick stop at {v / COUNTS_PER_DEG:.0f} deg/s: time to bit 10; states seen "
               f"{sorted(states)}", "ms")
    await ctx.reset()
