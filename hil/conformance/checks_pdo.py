"""PDO checks: SYNC-to-TPDO latency and the counter echo, the RPDO rules (stale counters, the
demand limit, the demand timeout), the soft position limits (0x607D), RotOffset commissioning and
malformed frames (SPEC.md "Frames", "Timing contract", "Faults")."""

from __future__ import annotations

import struct

from hil.conformance.checks_402 import BRAKED_WAIT_S
from hil.conformance.context import (
    COMMISSIONING_TIMEOUT_S,
    CYCLE_S,
    RX_LATENCY_S,
    SYNC_TO_TPDO_S,
    Ctx,
    p402_state,
)
from hil.conformance.suite import check
from protocol import messages as m
from protocol.cia402 import CW_DISABLE_VOLTAGE, CW_SHUTDOWN, Mode, Status
from protocol.dictionary import DICTIONARY, Ix
from protocol.faults import FAULT_TABLE, FaultCode
from protocol.ids import FunctionCode
from protocol.timing import TICK_S

FB, ST, EMCY = FunctionCode.FEEDBACK, FunctionCode.STATUS, FunctionCode.EMCY


def _us(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1e6, 1)


async def _answer(ctx: Ctx, counter: int | None) -> tuple[float, m.Feedback | None, m.Status | None]:
    """Send a SYNC; (its send time, the FEEDBACK and STATUS that follow within the window)."""
    link = ctx.link
    mark = link.mark()
    t0 = link.sync(counter)
    window = ctx.tol.window_s
    fb = await link.wait_code(mark, FB, window)
    st = await link.wait_code(mark, ST, max(0.0, t0 + window - link.now()))
    f = m.decode(fb.can_id, fb.data) if fb is not None else None
    s = m.decode(st.can_id, st.data) if st is not None else None
    return t0, f if isinstance(f, m.Feedback) else None, s if isinstance(s, m.Status) else None


# ----------------------------------------------------------------------------- timing
@check("timing.sync_to_feedback", "timing.sync_to_status", "timing.counter_echo",
       needs=(Ix.SYNC_ECHO, Ix.AXIS_FLAGS, Ix.DEMAND_APPLIED))
async def sync_latency(ctx: Ctx) -> None:
    """FEEDBACK and STATUS leave at most receive latency + 10 slices after the SYNC, whatever the
    SYNC's phase in the node's 16-slice cycle; FEEDBACK byte 6 echoes the SYNC's counter."""
    link = ctx.link
    await ctx.start()
    counters = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 120, 238, 239, 240, 1, 2]
    fb_lat: list[float] = []
    st_lat: list[float] = []
    echoes: list[int | None] = []
    for counter in counters:
        # each SYNC one tick later in the node's cycle than the one before
        await link.sleep_until(link.now() + ctx.tol.sync_step_s + TICK_S)
        t0 = link.now()
        mark = link.mark()
        link.sync(counter)
        fb = await link.wait_code(mark, FB, ctx.tol.window_s)
        st = await link.wait_code(mark, ST, max(0.0, t0 + ctx.tol.window_s - link.now()))
        if fb is not None:
            fb_lat.append(fb.t - t0)
            echoes.append(fb.data[6] if len(fb.data) > 6 else None)
        else:
            echoes.append(None)
        if st is not None:
            st_lat.append(st.t - t0)
    limit = RX_LATENCY_S + SYNC_TO_TPDO_S + ctx.tol.slack_s
    for name, lat in (("timing.sync_to_feedback", fb_lat), ("timing.sync_to_status", st_lat)):
        worst = max(lat) if lat else None
        ok = len(lat) == len(counters) and worst is not None and worst <= limit
        ctx.record(name, ok, _us(worst), f"<= {_us(limit)}",
                   f"worst of {len(lat)}/{len(counters)} SYNCs over every phase of the cycle (best "
                   f"{_us(min(lat)) if lat else '-'} us); 125 us receive latency + 10 slices "
                   f"+ {_us(ctx.tol.slack_s)} us stamp", "us")
    wrong = [(c, e) for c, e in zip(counters, echoes) if c != e]
    ctx.record("timing.counter_echo", not wrong, f"{len(counters) - len(wrong)}/{len(counters)}",
               f"== {len(counters)}/{len(counters)}",
               "FEEDBACK byte 6 == the SYNC's counter, 1..240 with the wrap"
               + (f"; wrong: {wrong[:4]}" if wrong else ""))


@check("timing.counter_echo_own_count", needs=(Ix.SYNC_ECHO,))
async def own_count(ctx: Ctx) -> None:
    """SYNCs without a counter (0x1019 = 0): the node counts them itself, 1..240, one per SYNC."""
    link = ctx.link
    await link.write(Ix.SYNC_OVERFLOW, 0, 0)
    await ctx.start()
    echoes: list[int | None] = []
    for _ in range(6):
        await link.sleep(ctx.tol.sync_step_s)
        _, fb, _ = await _answer(ctx, None)
        echoes.append(fb.counter if fb is not None else None)
    ok = None not in echoes and all(
        b == a % 240 + 1 for a, b in zip(echoes, echoes[1:]) if a is not None and b is not None)
    ctx.record("timing.counter_echo_own_count", ok, ", ".join(map(str, echoes)),
               "consecutive in 1..240", "FEEDBACK byte 6 for six 0-byte SYNCs")


# ----------------------------------------------------------------------------- RPDO
async def _cyclic(ctx: Ctx) -> bool:
    """Enabled in mode -1, ready for DEMANDs (the timeout runs from here: act within 30 ms)."""
    return await ctx.enable(int(Mode.CYCLIC_VOLTAGE)) == "OPERATION ENABLED"


async def _demand_cycle(ctx: Ctx, counter: int, demands: list[tuple[int, int]]
                        ) -> tuple[m.Feedback | None, m.Status | None]:
    """SYNC ``counter``, then the DEMANDs (voltage, counter) once its TPDOs are in, as a master
    does at the end of its feedback window."""
    link = ctx.link
    await link.sleep(ctx.tol.sync_step_s / 2)
    _, fb, st = await _answer(ctx, counter)
    await link.sleep(ctx.tol.sync_step_s / 4)
    for voltage, c in demands:
        link.demand(voltage, c)
    return fb, st


@check("rpdo.fresh_demand_applied", "rpdo.stale_refused", "rpdo.stale_counted",
       needs=(Ix.VOLTAGE_DEMAND, Ix.DEMAND_COUNTER, Ix.STALE_DEMANDS))
async def stale(ctx: Ctx) -> None:
    """A DEMAND carrying the last SYNC's counter is applied; one with any other counter (the SYNC
    before, or one from the future) is refused and counted at 0x2009."""
    link = ctx.link
    if not await _cyclic(ctx):
        raise RuntimeError("could not enable the drive in mode -1")
    before = await link.read_int(Ix.STALE_DEMANDS)
    await _demand_cycle(ctx, 1, [(3000, 1)])
    _, st = await _demand_cycle(ctx, 2, [(0, 2)])
    applied = st.demand if st is not None else None
    ctx.record("rpdo.fresh_demand_applied", applied == 3000, applied, "== 3000",
               "STATUS demand applied after DEMAND(3000, counter of the last SYNC)", "counts")
    await _demand_cycle(ctx, 3, [(5000, 2), (6000, 103)])
    fb, st = await _demand_cycle(ctx, 4, [(0, 4)])
    applied = st.demand if st is not None else None
    await ctx.control(CW_DISABLE_VOLTAGE)
    ctx.record("rpdo.stale_refused", applied == 0, applied, "== 0",
               "STATUS after SYNC 3 answered by DEMANDs with counters 2 (stale) and 103 (future); "
               "the demand in force was 0", "counts")
    delta = await link.read_int(Ix.STALE_DEMANDS) - before
    ctx.record("rpdo.stale_counted", delta == 2, delta, "== 2", "0x2009 increase")


@check("rpdo.demand_clamp.default", "rpdo.demand_clamp.negative", "rpdo.demand_clamp.internal_limit_bit",
       "rpdo.demand_clamp.configured", needs=(Ix.VOLTAGE_DEMAND, Ix.DEMAND_LIMIT))
async def clamp(ctx: Ctx) -> None:
    """DEMANDs beyond 0x2001 (default 26000) are applied at the limit, either sign, with
    statusword bit 11 (internal limit); a written 0x2001 takes effect."""
    link = ctx.link
    default = int(DICTIONARY.entry(Ix.DEMAND_LIMIT).default_for(ctx.node))
    if not await _cyclic(ctx):
        raise RuntimeError("could not enable the drive in mode -1")
    await _demand_cycle(ctx, 1, [(30000, 1)])
    fb, st = await _demand_cycle(ctx, 2, [(-30000, 2)])
    pos = st.demand if st is not None else None
    bit11 = bool(fb is not None and fb.statusword & Status.INTERNAL_LIMIT)
    fb2, st = await _demand_cycle(ctx, 3, [(0, 3)])
    neg = st.demand if st is not None else None
    await link.write(Ix.DEMAND_LIMIT, 0, 5000)
    await _demand_cycle(ctx, 4, [(8000, 4)])
    _, st = await _demand_cycle(ctx, 5, [(0, 5)])
    conf = st.demand if st is not None else None
    await ctx.control(CW_DISABLE_VOLTAGE)
    ctx.record("rpdo.demand_clamp.default", pos == default, pos, f"== {default}",
               "STATUS demand applied after DEMAND 30000 (0x2001 default)", "counts")
    ctx.record("rpdo.demand_clamp.negative", neg == -default, neg, f"== {-default}",
               "after DEMAND -30000", "counts")
    ctx.record("rpdo.demand_clamp.internal_limit_bit", bit11,
               f"0x{fb.statusword:04X}" if fb is not None else "none", "bit 11 set",
               "FEEDBACK statusword while the demand is clipped")
    ctx.record("rpdo.demand_clamp.configured", conf == 5000, conf, "== 5000",
               "after 0x2001 := 5000 and DEMAND 8000", "counts")


@check("rpdo.demand_timeout", "rpdo.demand_timeout.fault",
       needs=(Ix.VOLTAGE_DEMAND, Ix.DEMAND_COUNTER))
async def demand_timeout(ctx: Ctx) -> None:
    """Mode -1, 0x1006 = 10 ms: one SYNC and one DEMAND, then silence; the axis faults
    (DEMAND_TIMEOUT) after three periods, no sooner, within one cycle and the latencies after."""
    link = ctx.link
    period = 0.010
    await link.write(Ix.CYCLE_PERIOD, 0, int(period * 1e6))
    if not await _cyclic(ctx):
        raise RuntimeError("could not enable the drive in mode -1")
    await _demand_cycle(ctx, 1, [(0, 1)])
    t_demand = link.now()
    mark = link.mark()
    code = FAULT_TABLE[FaultCode.DEMAND_TIMEOUT][0]
    rx = await link.wait_code(mark, EMCY, 3 * period + 0.05, lambda d: d[:2] == struct.pack("<H", code))
    lo = 3 * period
    hi = 3 * period + RX_LATENCY_S + 0.5 * CYCLE_S + CYCLE_S + ctx.tol.slack_s
    dt = None if rx is None else rx.t - t_demand
    ctx.record("rpdo.demand_timeout", dt is not None and lo <= dt <= hi,
               None if dt is None else round(dt * 1e3, 3), f"in [{lo * 1e3:g}, {round(hi * 1e3, 3)}]",
               f"from the DEMAND to EMCY 0x{code:04X}: three periods of 0x1006, + receive latency, "
               "GetData's half cycle and GetMode's cycle", "ms")
    state = await ctx.state()
    fault = await link.read_int(Ix.FAULT_CODE)
    ctx.record("rpdo.demand_timeout.fault", state == "FAULT" and fault == FaultCode.DEMAND_TIMEOUT,
               f"{state}, 0x2006 = {fault}", f"FAULT, 0x2006 = {int(FaultCode.DEMAND_TIMEOUT)}",
               "state and fault code after the timeout")


# ----------------------------------------------------------------------------- position limits
@check("limits.outward_blocked", "limits.inward_allowed", "limits.dangerflag",
       needs=(Ix.VOLTAGE_DEMAND, Ix.DANGER_MARGIN))
async def soft_limits(ctx: Ctx) -> None:
    """Beyond a soft limit (0x607D) a demand driving further out is blocked (bit 11), one driving
    back in is applied; beyond the limit by more than the danger margin (0x2002) the axis faults
    (DANGERFLAG, EMCY 0xFF01)."""
    link = ctx.link
    await ctx.start()
    await ctx.calibrate()
    pos = await link.read_int(Ix.POSITION)
    margin = await link.read_int(Ix.DANGER_MARGIN)
    await link.write(Ix.SOFT_LIMITS, 1, pos - 20000)
    await link.write(Ix.SOFT_LIMITS, 2, pos - margin // 4)
    if not await _cyclic(ctx):
        raise RuntimeError("could not enable the drive in mode -1")
    await _demand_cycle(ctx, 1, [(4000, 1)])
    fb, st = await _demand_cycle(ctx, 2, [(-4000, 2)])
    out = st.demand if st is not None else None
    bit11 = bool(fb is not None and fb.statusword & Status.INTERNAL_LIMIT)
    _, st = await _demand_cycle(ctx, 3, [(0, 3)])
    inward = st.demand if st is not None else None
    await ctx.control(CW_DISABLE_VOLTAGE)
    ctx.record("limits.outward_blocked", out == 0 and bit11, f"{out}, bit 11 {int(bit11)}",
               "0, bit 11 1", f"DEMAND +4000 with the position {margin // 4} counts above 0x607D:2",
               "counts")
    ctx.record("limits.inward_allowed", inward == -4000, inward, "== -4000",
               "DEMAND -4000 (back inside) in the same place", "counts")
    await ctx.reset()
    mark = link.mark()
    pos = await link.read_int(Ix.POSITION)
    await link.write(Ix.SOFT_LIMITS, 1, pos - 20000)
    await link.write(Ix.SOFT_LIMITS, 2, pos - 2 * margin)
    code = FAULT_TABLE[FaultCode.DANGERFLAG][0]
    rx = await link.wait_code(mark, EMCY, 0.01, lambda d: d[:2] == struct.pack("<H", code))
    state = await ctx.state()
    seen = f"0x{struct.unpack_from('<H', rx.data)[0]:04X}" if rx is not None else "none"
    ctx.record("limits.dangerflag", rx is not None and state == "FAULT", f"EMCY {seen}, {state}",
               f"EMCY 0x{code:04X}, FAULT",
               f"position {2 * margin} counts above 0x607D:2 (danger margin {margin})")


# ----------------------------------------------------------------------------- commissioning
@check("commissioning.completes", "commissioning.statusword", needs=(Ix.ROT_OFFSET,))
async def commissioning(ctx: Ctx) -> None:
    """Mode -2 (appendix B): commissioning ends with statusword bit 12 (done), bit 13 clear and
    bit 8 (RotOffset known), and 0x2000 holds the RotOffset found."""
    result = ctx.commissioning
    if result is None:
        result = ctx.commissioning = await ctx.commission()
        if result.done and ctx.rot_offset is None:
            ctx.rot_offset = result.rot_offset
    ctx.record("commissioning.completes", result.done, round(result.duration_s, 3),
               f"<= {COMMISSIONING_TIMEOUT_S:g}",
               f"mode -2 from enabling to statusword bit 12; 0x2000 = {result.rot_offset}", "s")
    sw = result.statusword
    want = Status.MODE_BIT12 | Status.CALIBRATED
    ok = sw & (want | Status.MODE_BIT13) == want
    ctx.record("commissioning.statusword", ok, f"0x{sw:04X}", "bits 12, 8 set; 13 clear",
               f"statusword at the end ({p402_state(sw)})")


# ----------------------------------------------------------------------------- malformed frames
def _malformed(node: int) -> list[tuple[int, bytes, str]]:
    return [
        (0x200 + node, b"\x10\x00", "DEMAND of 2 bytes"),
        (0x300 + node, b"\x06", "CONTROL of 1 byte"),
        (0x400 + node, b"\x00\x00\x00", "MOVE of 3 bytes"),
        (0x600 + node, b"\x40\x00\x10\x00\x00\x00\x00", "SDO of 7 bytes"),
        (0x080, b"\x00", "SYNC counter 0"),
        (0x080, b"\xf1", "SYNC counter 241"),
        (0x000, bytes([0x07, node]), "NMT command 7"),
        (0x000, b"\x01", "NMT of 1 byte"),
    ]


def _unknown(node: int) -> list[tuple[int, bytes, str]]:
    return [(0x100 + node, bytes(8), "0x100 + n"), (0x500 + node, bytes(8), "0x500 + n"),
            (0x680 + node, bytes(8), "0x680 + n")]


@check("malformed.short_frames_counted", "malformed.unknown_ids_counted", "malformed.emcy",
       "malformed.other_nodes_ignored", "malformed.longer_frame_accepted", "malformed.not_fatal",
       needs=(Ix.RX_ERRORS, Ix.SYNC_ECHO))
async def malformed(ctx: Ctx) -> None:
    """Short frames, out-of-protocol values and unknown ids of the node are counted one each
    (0x2005), reported by EMCY 0x8200 (rate-limited) and dropped; frames for other nodes are
    ignored; a longer frame is accepted; the node keeps answering SDO and SYNC."""
    link = ctx.link
    state = await ctx.enable(0)
    c0 = await link.read_int(Ix.RX_ERRORS)
    mark = link.mark()
    t_start = link.now()
    bad = _malformed(ctx.node)
    for can_id, data, _ in bad:
        link.send_raw(can_id, data)
        await link.sleep(CYCLE_S)
    await link.sleep(ctx.settle_s)
    c1 = await link.read_int(Ix.RX_ERRORS)
    ctx.record("malformed.short_frames_counted", c1 - c0 == len(bad), c1 - c0, f"== {len(bad)}",
               "0x2005 increase after: " + ", ".join(d for _, _, d in bad))
    for can_id, data, _ in _unknown(ctx.node):
        link.send_raw(can_id, data)
        await link.sleep(CYCLE_S)
    await link.sleep(ctx.settle_s)
    c2 = await link.read_int(Ix.RX_ERRORS)
    unknown = _unknown(ctx.node)
    ctx.record("malformed.unknown_ids_counted", c2 - c1 == len(unknown), c2 - c1, f"== {len(unknown)}",
               "0x2005 increase after 8-byte frames on " + ", ".join(d for _, _, d in unknown))
    elapsed = link.now() - t_start
    code = FAULT_TABLE[FaultCode.RX_MALFORMED][0]
    emcys = [f for f in link.since(mark, EMCY) if f.data[:2] == struct.pack("<H", code)]
    most = int(elapsed / 0.1) + 1
    ctx.record("malformed.emcy", 1 <= len(emcys) <= most, len(emcys), f"in [1, {most}]",
               f"EMCY 0x{code:04X} over {elapsed * 1e3:.1f} ms (rate limit 10/s)")
    other = 0x7E if ctx.node != 0x7E else 0x7D
    mark = link.mark()
    for can_id, data in ((0x600 + other, bytes(8)), (0x200 + other, b"\x01"), (0x100 + other, bytes(8))):
        link.send_raw(can_id, data)
    await link.sleep(ctx.settle_s)
    c3 = await link.read_int(Ix.RX_ERRORS)
    answered = link.since(mark, FunctionCode.SDO_TX)[:-1]  # the last one answered the read above
    ctx.record("malformed.other_nodes_ignored", c3 == c2 and not answered, c3 - c2, "== 0",
               f"0x2005 increase after frames for node {other} (and no SDO response)")
    link.send_raw(0x300 + ctx.node, struct.pack("<H", CW_SHUTDOWN) + bytes(6))
    await link.sleep(ctx.settle_s)
    end = link.now() + BRAKED_WAIT_S  # 0x605B = 1: T8 follows a brake to standstill
    after = await ctx.state()
    while after == "OPERATION ENABLED" and link.now() < end:
        await link.sleep(0.005)
        after = await ctx.state()
    ctx.record("malformed.longer_frame_accepted", after == "READY TO SWITCH ON", after,
               "== READY TO SWITCH ON", "CONTROL shutdown in 8 bytes from OPERATION ENABLED (T8)")
    _, fb, st = await _answer(ctx, 9)
    alive = fb is not None and st is not None
    ctx.record("malformed.not_fatal", state == "OPERATION ENABLED" and alive,
               f"{'FEEDBACK + STATUS' if alive else 'no answer'} to SYNC 9", "FEEDBACK + STATUS",
               "after all of the above, the node still answers SDO and SYNC")

