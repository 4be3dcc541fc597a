"""CiA 402 checks: every transition of ``protocol.cia402.TRANSITIONS`` that a controlword drives,
the refusals, the timed quick stop, the mode display and the statusword bits (SPEC.md "CiA 402
drive"). States are read through python-canopen's ``State402.SW_MASK`` (the independent reference)."""

from __future__ import annotations

from canopen.profiles.p402 import State402

from hil.conformance.context import P402_NAME, Ctx
from hil.conformance.suite import check
from protocol.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    TRANSITIONS,
    DriveState,
    Event,
    Mode,
    Status,
)
from protocol.dictionary import Ix
from protocol.states import NmtCommand

S = DriveState
#: The controlword a master sends for each command event.
CONTROLWORD: dict[Event, int] = {
    Event.SHUTDOWN: CW_SHUTDOWN, Event.SWITCH_ON: CW_SWITCH_ON,
    Event.ENABLE_OPERATION: CW_ENABLE_OPERATION, Event.DISABLE_VOLTAGE: CW_DISABLE_VOLTAGE,
    Event.QUICK_STOP: CW_QUICK_STOP, Event.FAULT_RESET: CW_FAULT_RESET,
}
#: Controlwords leading from SWITCH ON DISABLED to each state a master can reach.
PATH: dict[DriveState, tuple[int, ...]] = {
    S.SWITCH_ON_DISABLED: (),
    S.READY_TO_SWITCH_ON: (CW_SHUTDOWN,),
    S.SWITCHED_ON: (CW_SHUTDOWN, CW_SWITCH_ON),
    S.OPERATION_ENABLED: (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION),
    S.QUICK_STOP_ACTIVE: (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION, CW_QUICK_STOP),
}


#: Transitions out of OPERATION ENABLED that brake to standstill first (0x605B, 0x605C = 1).
BRAKED = frozenset({Event.SWITCH_ON, Event.SHUTDOWN, Event.DISABLE_VOLTAGE})
#: The longest a braked stop of the arm at rest may take [s]: the standstill detection's five
#: 10 ms windows (``axis_fw.stopping``) and a window of granularity, with margin.
BRAKED_WAIT_S = 0.2


async def _reach(ctx: Ctx, state: DriveState) -> str:
    """NMT START, RotOffset written, then the path to ``state`` (FAULT: a Dangerflag fault)."""
    await ctx.start()
    await ctx.calibrate()
    if state is S.FAULT:
        return await ctx.provoke_fault()
    return await ctx.control(*PATH[state])


def _driven() -> list[tuple[str, DriveState, Event, DriveState]]:
    """(name, from, event, to) for the table's transitions a controlword drives from a state a
    master can reach."""
    out = []
    for (src, ev), (dst, number) in TRANSITIONS.items():
        if ev in CONTROLWORD and (src in PATH or src is S.FAULT):
            out.append((f"cia402.{number}.{ev.name.lower()}", src, ev, dst))
    return out


def _transition_check(name: str, src: DriveState, ev: Event, dst: DriveState) -> None:
    async def run(ctx: Ctx) -> None:
        reached = await _reach(ctx, src)
        if reached != P402_NAME[src]:
            ctx.record(name, False, reached, f"== {P402_NAME[dst]}",
                       f"could not reach {P402_NAME[src]} to start from")
            return
        sw_before = await ctx.statusword()
        got = await ctx.control(CONTROLWORD[ev])
        if src is S.OPERATION_ENABLED and ev in BRAKED and got == P402_NAME[src]:
            # 0x605B / 0x605C = 1 (the defaults): the drive brakes to standstill first
            await _time_to(ctx, P402_NAME[dst], BRAKED_WAIT_S)
            got = await ctx.state()
        ctx.record(name, got == P402_NAME[dst], got, f"== {P402_NAME[dst]}",
                   f"{P402_NAME[src]} (statusword 0x{sw_before:04X}) + controlword "
                   f"0x{CONTROLWORD[ev]:04X} ({ev.name.lower()}), NMT OPERATIONAL")
    run.__name__ = f"transition_{name}"
    check(name)(run)


for _args in _driven():
    _transition_check(*_args)


@check("cia402.T1.power_up")
async def t1(ctx: Ctx) -> None:
    """After NMT RESET_NODE (a power-up) the drive has passed T1 to SWITCH ON DISABLED."""
    st = await ctx.state()
    ctx.record("cia402.T1.power_up", st == P402_NAME[S.SWITCH_ON_DISABLED], st,
               f"== {P402_NAME[S.SWITCH_ON_DISABLED]}", "statusword after NMT RESET_NODE")


#: Commands that change nothing in a state (the table has no entry), as (name, from, controlword).
REFUSED: tuple[tuple[str, DriveState, int, str], ...] = (
    ("cia402.refuse.enable_from_switch_on_disabled", S.SWITCH_ON_DISABLED, CW_ENABLE_OPERATION,
     "enable operation"),
    ("cia402.refuse.switch_on_from_switch_on_disabled", S.SWITCH_ON_DISABLED, CW_SWITCH_ON, "switch on"),
    ("cia402.refuse.T16", S.QUICK_STOP_ACTIVE, CW_ENABLE_OPERATION,
     "enable operation (T16 is not offered)"),
)


def _refusal_check(name: str, src: DriveState, cw: int, what: str) -> None:
    async def run(ctx: Ctx) -> None:
        reached = await _reach(ctx, src)
        got = await ctx.control(cw)
        ctx.record(name, reached == got == P402_NAME[src], got, f"== {P402_NAME[src]}",
                   f"{reached} + controlword 0x{cw:04X} ({what}): no transition")
    run.__name__ = f"refusal_{name}"
    check(name)(run)


for _args2 in REFUSED:
    _refusal_check(*_args2)


@check("cia402.refuse.switch_on_in_preop", "cia402.refuse.enable_in_preop")
async def refuse_in_preop(ctx: Ctx) -> None:
    """NMT PRE-OPERATIONAL: shutdown (T2) is taken, switch on (T3) and enable (T3+T4) are refused
    (SPEC.md: T3, T3+T4, T4 need NMT OPERATIONAL). Controlwords by SDO (no PDO in PRE-OPERATIONAL)."""
    await ctx.calibrate()
    await ctx.reset()
    await ctx.calibrate()
    first = await ctx.control(CW_SHUTDOWN, via_sdo=True)
    got = await ctx.control(CW_SWITCH_ON, via_sdo=True)
    want = P402_NAME[S.READY_TO_SWITCH_ON]
    ctx.record("cia402.refuse.switch_on_in_preop", first == got == want, got, f"== {want}",
               f"0x6040 = 0x0006 gave {first}, then 0x0007 in NMT PRE-OPERATIONAL")
    got = await ctx.control(CW_ENABLE_OPERATION, via_sdo=True)
    ctx.record("cia402.refuse.enable_in_preop", got == want, got, f"== {want}",
               "0x6040 = 0x000F from READY TO SWITCH ON in NMT PRE-OPERATIONAL")


async def _time_to(ctx: Ctx, state: str, timeout_s: float, step_s: float = 0.001) -> float | None:
    """Poll the statusword until it shows ``state``; the time it was first seen [s]."""
    link = ctx.link
    end = link.now() + timeout_s
    while link.now() < end:
        if await ctx.state() == state:
            return link.now()
        await link.sleep(step_s)
    return None


@check("cia402.T12.quick_stop_done", "cia402.quick_stop_option_6", "cia402.quick_stop_option_0",
       "cia402.leave_operational", "cia402.start_does_not_cancel_stop", needs=(Ix.STOP_HOLD_MS,))
async def quick_stops(ctx: Ctx) -> None:
    """Quick stop option 2 brakes to standstill (five 10 ms windows at rest) then T12; option 6
    (the default) brakes and stays in QUICK STOP ACTIVE with statusword bit 10 (at rest); option 0
    is T11+T12 at once; an NMT command leaving OPERATIONAL is a quick stop, and NMT START does
    not cancel it."""
    link = ctx.link
    sod = P402_NAME[S.SWITCH_ON_DISABLED]
    qsa = P402_NAME[S.QUICK_STOP_ACTIVE]
    await link.write(Ix.QUICK_STOP_OPTION, 0, 2)
    await ctx.enable(0)
    t0 = link.control(CW_QUICK_STOP)
    t = await _time_to(ctx, sod, BRAKED_WAIT_S)
    lo, hi = 0.05, 0.05 + 0.01 + 0.002 + ctx.tol.slack_s + 0.001
    dt = None if t is None else t - t0
    ctx.record("cia402.T12.quick_stop_done", dt is not None and lo <= dt <= hi,
               None if dt is None else round(dt * 1e3, 3), f"in [{lo * 1e3:g}, {hi * 1e3:g}]",
               "OPERATION ENABLED at rest + quick stop (0x605A = 2): braked to standstill, time "
               "to SWITCH ON DISABLED, polled every 1 ms", "ms")
    await ctx.reset()
    await ctx.enable(0)
    link.control(CW_QUICK_STOP)
    await link.sleep(BRAKED_WAIT_S)
    sw = await ctx.statusword()
    got = await ctx.state()
    ok = got == qsa and bool(sw & Status.TARGET_REACHED)
    ctx.record("cia402.quick_stop_option_6", ok, f"{got}, bit 10 {int(bool(sw & Status.TARGET_REACHED))}",
               f"{qsa}, bit 10 1", f"quick stop with 0x605A = 6 (default), after {BRAKED_WAIT_S * 1e3:g} "
               "ms at rest: still braked, standstill shown")
    await ctx.reset()
    await link.write(Ix.QUICK_STOP_OPTION, 0, 0)
    await ctx.enable(0)
    got = await ctx.control(CW_QUICK_STOP)
    ctx.record("cia402.quick_stop_option_0", got == sod, got, f"== {sod}",
               f"quick stop with 0x605A = 0: T11 and T12 within {ctx.settle_s * 1e3:g} ms")
    await ctx.reset()
    await link.write(Ix.QUICK_STOP_OPTION, 0, 2)
    await ctx.enable(0)
    link.nmt(NmtCommand.ENTER_PREOP)
    await link.sleep(ctx.settle_s)
    during = await ctx.state()
    t = await _time_to(ctx, sod, BRAKED_WAIT_S)
    ctx.record("cia402.leave_operational", during == qsa and t is not None, f"{during}, then "
               f"{sod if t is not None else 'no end'}", f"{qsa}, then {sod}",
               "NMT ENTER_PREOP from OPERATION ENABLED (SPEC.md: a quick stop for the drive)")
    await ctx.reset()
    await link.write(Ix.QUICK_STOP_OPTION, 0, 2)
    await ctx.enable(0)
    link.control(CW_QUICK_STOP)
    await link.sleep(ctx.settle_s)
    link.nmt(NmtCommand.START)
    await link.sleep(BRAKED_WAIT_S)
    got = await ctx.state()
    ctx.record("cia402.start_does_not_cancel_stop", got == sod, got, f"== {sod}",
               "NMT START during a quick stop's brake: the stop still ends")


@check("cia402.mode_display", "cia402.statusword.remote", "cia402.statusword.calibrated")
async def modes_and_bits(ctx: Ctx) -> None:
    """0x6061 follows every mode written to 0x6060; statusword bit 9 (remote) is always set; bit
    8 says RotOffset is known (0x2000 written)."""
    link = ctx.link
    await ctx.calibrate()
    await ctx.reset()
    sw_uncal = await ctx.statusword()
    await ctx.calibrate()
    sw_cal = await ctx.statusword()
    shown = []
    want = [m for m in ctx.profile.modes if m != int(Mode.COMMISSIONING)][:2] + [int(Mode.NO_MODE)]
    for mode in want:  # the first two modes 0x6502 names (icddr: 1, -1), then no mode
        await link.write(Ix.MODES, 0, mode)
        shown.append(int(await link.read(Ix.MODES_DISPLAY)))
    ctx.record("cia402.mode_display", shown == want, ", ".join(map(str, shown)),
               "== " + ", ".join(map(str, want)), "0x6061 after each write of 0x6060")
    sws = [sw_uncal, sw_cal]
    for cw in PATH[S.OPERATION_ENABLED]:
        await ctx.start()
        link.control(cw)
        await link.sleep(ctx.settle_s)
        sws.append(await ctx.statusword())
    ctx.record("cia402.statusword.remote", all(sw & Status.REMOTE for sw in sws),
               ", ".join(f"0x{sw:04X}" for sw in sws), "bit 9 set in all",
               "statuswords from SWITCH ON DISABLED to OPERATION ENABLED")
    if Ix.ROT_OFFSET not in ctx.profile.objects:
        ctx.skip("cia402.statusword.calibrated", Ix.ROT_OFFSET)
        return
    ok = not sw_uncal & Status.CALIBRATED and bool(sw_cal & Status.CALIBRATED)
    ctx.record("cia402.statusword.calibrated", ok, f"0x{sw_uncal:04X} -> 0x{sw_cal:04X}",
               "bit 8 clear, then set", "statusword after RESET_NODE, then after 0x2000 written")


@check("cia402.statusword.masks")
async def masks(ctx: Ctx) -> None:
    """In every state a master can reach, bits 0..6 of the statusword match exactly one of CiA
    402's state masks (python-canopen's ``State402.SW_MASK``), and it is the state expected."""
    seen = []
    for state in (*PATH, S.FAULT):
        if state is not S.SWITCH_ON_DISABLED:
            await ctx.reset()
        await _reach(ctx, state)
        sw = await ctx.statusword()
        matches = [n for n, (mask, bits) in State402.SW_MASK.items() if sw & mask == bits]
        seen.append((state, sw, matches))
    good = [s for s, _, ms in seen if ms == [P402_NAME[s]]]
    ctx.record("cia402.statusword.masks", len(good) == len(seen), f"{len(good)}/{len(seen)}",
               f"== {len(seen)}/{len(seen)}",
               "; ".join(f"{P402_NAME[s]} 0x{sw:04X} -> {', '.join(ms) or 'none'}" for s, sw, ms in seen))
