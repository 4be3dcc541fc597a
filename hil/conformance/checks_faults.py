"""Fault checks: latching, the EMCY and the error history, reset and recovery, master-heartbeat
loss, and (emulated node only, through the test port) the watchdog and the external shutdown
input (SPEC.md "Faults", "Timing contract: Heartbeats")."""

from __future__ import annotations

import struct
from collections.abc import Callable

from hil.conformance.context import Ctx
from hil.conformance.result import EMULATED
from hil.conformance.suite import check
from protocol.cia402 import CW_ENABLE_OPERATION, CW_FAULT_RESET, CW_SHUTDOWN, CW_SWITCH_ON
from protocol.dictionary import Ix
from protocol.faults import FAULT_TABLE, FaultCode
from protocol.ids import FunctionCode
from protocol.states import NmtCommand
from protocol.timing import TICK_S

EMCY = FunctionCode.EMCY


def _emcy(data: bytes) -> tuple[int, int, int, int]:
    """(error code, error register, fault code, info) of an 8-byte EMCY."""
    return struct.unpack("<HBBI", data[:8].ljust(8, b"\x00"))


def _fmt3(values: tuple[int, ...] | None) -> str:
    """(error code, register, fault code) as the report shows them."""
    if values is None:
        return "none"
    fmts = ("0x{:04X}", "0x{:02X}", "{}")
    return ", ".join(f.format(v) for f, v in zip(fmts, values))


def _has_code(code: int) -> Callable[[bytes], bool]:
    """Accepts an EMCY with this error code."""
    return lambda d: len(d) >= 2 and struct.unpack_from("<H", d)[0] == code


@check("fault.emcy", "fault.error_history", "fault.latching")
async def latching(ctx: Ctx) -> None:
    """A latched fault (the Dangerflag, from soft limits) sends its EMCY, enters the error history
    and 0x603F; NMT START and enable commands leave it in FAULT."""
    link = ctx.link
    err, reg, _, _ = FAULT_TABLE[FaultCode.DANGERFLAG]
    await ctx.enable(0)
    mark = link.mark()
    state = await ctx.provoke_fault()
    frames = [_emcy(f.data) for f in link.since(mark, EMCY)]
    want = (err, reg, int(FaultCode.DANGERFLAG))
    got = frames[0][:3] if frames else None
    ctx.record("fault.emcy", got == want and state == "FAULT",
               _fmt3(got), _fmt3(want),
               f"first EMCY after the fault (error code, register, fault code); state {state}")
    hist = await link.read_int(Ix.ERROR_HISTORY, 1)
    count = await link.read_int(Ix.ERROR_HISTORY, 0)
    code603f = await link.read_int(Ix.ERROR_CODE)
    ok = hist & 0xFFFFFF == err | int(FaultCode.DANGERFLAG) << 16 and count >= 1 and code603f == err
    ctx.record("fault.error_history", ok, f"0x1003:01 0x{hist:08X}, 0x603F 0x{code603f:04X}",
               f"0x1003:01 0x{err | int(FaultCode.DANGERFLAG) << 16:08X}, 0x603F 0x{err:04X}",
               "bits 0-15 error code, 16-23 fault code, newest first")
    link.nmt(NmtCommand.START)
    await link.sleep(ctx.settle_s)
    after = await ctx.control(CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION)
    still = await link.read_int(Ix.ERROR_CODE)
    ctx.record("fault.latching", after == "FAULT" and still == err, f"{after}, 0x603F 0x{still:04X}",
               f"FAULT, 0x603F 0x{err:04X}", "after NMT START and shutdown, switch on, enable")


@check("fault.reset", "fault.error_reset_emcy", "fault.recovery")
async def reset_and_recovery(ctx: Ctx) -> None:
    """A latched fault (the Dangerflag) is cleared by a fault reset (bit 7 edge, T15) with the
    error-reset EMCY; the drive can then be enabled again."""
    link = ctx.link
    await ctx.enable(0)
    await ctx.provoke_fault()
    mark = link.mark()
    after = await ctx.control(0x0000, CW_FAULT_RESET)
    code603f = await link.read_int(Ix.ERROR_CODE)
    register = await link.read_int(Ix.ERROR_REGISTER)
    ctx.record("fault.reset", after == "SWITCH ON DISABLED" and code603f == 0 and register == 0,
               f"{after}, 0x603F 0x{code603f:04X}, 0x1001 0x{register:02X}",
               "SWITCH ON DISABLED, 0x603F 0x0000, 0x1001 0x00", "controlword 0x0000, then 0x0080 (T15)")
    resets = [_emcy(f.data) for f in link.since(mark, EMCY)]
    ctx.record("fault.error_reset_emcy", bool(resets) and resets[-1][:2] == (0, 0),
               _fmt3(resets[-1][:2] if resets else None), "0x0000, 0x00",
               "the EMCY after the fault reset (CiA 301 error reset)")
    after = await ctx.control(CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION)
    ctx.record("fault.recovery", after == "OPERATION ENABLED", after, "== OPERATION ENABLED",
               "shutdown, switch on, enable after the reset")


@check("fault.heartbeat_lost.detect", "fault.heartbeat_lost.stop", "fault.heartbeat_lost.code",
       needs=(Ix.STOP_HOLD_MS, Ix.FAULT_CODE))
async def heartbeat_lost(ctx: Ctx) -> None:
    """Master heartbeats stop with the drive enabled: EMCY 0x8130 after the consumer timeout
    (0x1016), then the controlled stop holds 0x200A ms and ends in FAULT; each within one heartbeat
    period of its due time."""
    link = ctx.link
    hold_s = 0.1
    await link.write(Ix.STOP_HOLD_MS, 0, int(hold_s * 1000))
    await ctx.enable(0)
    timeout_s = (await link.read_int(Ix.CONSUMER_HEARTBEAT, 1) & 0xFFFF) / 1000.0
    await link.sleep(0.25)
    link.heartbeat = False
    t_last = link.last_heartbeat_s
    mark = link.mark()
    code = FAULT_TABLE[FaultCode.HEARTBEAT_LOST][0]
    rx = await link.wait_code(mark, EMCY, timeout_s + 2 * link.heartbeat_s, _has_code(code))
    period = link.heartbeat_s
    dt = None if rx is None else rx.t - t_last
    ctx.record("fault.heartbeat_lost.detect", dt is not None and timeout_s <= dt <= timeout_s + period,
               None if dt is None else round(dt * 1e3, 3),
               f"in [{timeout_s * 1e3:g}, {(timeout_s + period) * 1e3:g}]",
               f"last master heartbeat to EMCY 0x{code:04X}: 0x1016 timeout, + one heartbeat period",
               "ms")
    t_fault = None
    end = link.now() + hold_s + 2 * period
    while link.now() < end:
        if await ctx.state() == "FAULT":
            t_fault = link.now()
            break
        await link.sleep(0.001)
    lo = timeout_s + hold_s
    ds = None if t_fault is None else t_fault - t_last
    ctx.record("fault.heartbeat_lost.stop", ds is not None and lo <= ds <= lo + period,
               None if ds is None else round(ds * 1e3, 3), f"in [{lo * 1e3:g}, {(lo + period) * 1e3:g}]",
               "last master heartbeat to FAULT (polled every 1 ms): the timeout, then the "
               "controlled stop's hold of 0x200A = 100 ms", "ms")
    fault = await link.read_int(Ix.FAULT_CODE)
    ctx.record("fault.heartbeat_lost.code", fault == FaultCode.HEARTBEAT_LOST, fault,
               f"== {int(FaultCode.HEARTBEAT_LOST)}", "0x2006 after the stop")


@check("fault.heartbeat_lost.not_enabled")
async def heartbeat_lost_disabled(ctx: Ctx) -> None:
    """Master heartbeats stop with the drive not enabled: EMCY 0x8130 only, no FAULT."""
    link = ctx.link
    await ctx.start()
    timeout_s = (await link.read_int(Ix.CONSUMER_HEARTBEAT, 1) & 0xFFFF) / 1000.0
    await link.sleep(0.15)
    link.heartbeat = False
    mark = link.mark()
    code = FAULT_TABLE[FaultCode.HEARTBEAT_LOST][0]
    rx = await link.wait_code(mark, EMCY, timeout_s + 2 * link.heartbeat_s, _has_code(code),
                              step_s=0.001)
    state = await ctx.state()
    ctx.record("fault.heartbeat_lost.not_enabled", rx is not None and state == "SWITCH ON DISABLED",
               f"EMCY {'seen' if rx else 'none'}, {state}", "EMCY seen, SWITCH ON DISABLED",
               "consumer armed by the master's heartbeat, drive switched on disabled")


@check("fault.watchdog.short_stall", "fault.watchdog.trip_time", "fault.watchdog.latched",
       requires=EMULATED)
async def watchdog(ctx: Ctx) -> None:
    """The task table stalls (test port): a stall 2 ticks shorter than the watchdog is tolerated;
    a longer one trips the watchdog at its configured time, and the node latches WATCHDOG."""
    port = ctx.port
    assert port is not None
    link = ctx.link
    timeout_s = port.watchdog_timeout_s()
    ticks = int(round(timeout_s / TICK_S))
    await ctx.enable(0)
    port.stall(ticks - 2)
    await link.listen(timeout_s + 0.001)
    state = await ctx.state()
    ctx.record("fault.watchdog.short_stall", not port.watchdog_tripped() and state == "OPERATION ENABLED",
               f"tripped {port.watchdog_tripped()}, {state}", "tripped False, OPERATION ENABLED",
               f"a stall of {ticks - 2} ticks")
    mark = link.mark()
    t0 = link.now()
    port.stall(ticks + 10)
    t_trip = None
    while link.now() - t0 < 2 * timeout_s:
        await link.sleep_until(link.now() + TICK_S)
        if port.watchdog_tripped():
            t_trip = link.now()
            break
    dt = None if t_trip is None else t_trip - t0
    ctx.record("fault.watchdog.trip_time", dt is not None and abs(dt - timeout_s) <= TICK_S,
               None if dt is None else round(dt * 1e3, 4),
               f"in [{(timeout_s - TICK_S) * 1e3:.4f}, {(timeout_s + TICK_S) * 1e3:.4f}]",
               f"stall of {ticks + 10} ticks to the trip, against the board's {timeout_s * 1e3:g} ms "
               "(test port)", "ms")
    code = FAULT_TABLE[FaultCode.WATCHDOG][0]
    rx = await link.wait_code(mark, EMCY, 0.01, _has_code(code))
    state = await ctx.state()
    ctx.record("fault.watchdog.latched", rx is not None and state == "FAULT",
               f"EMCY {_fmt3(_emcy(rx.data)[:1] if rx else None)}, {state}", f"EMCY 0x{code:04X}, FAULT",
               "once the task table runs again")


@check("fault.external_shutdown.latched", "fault.external_shutdown.reset_refused",
       "fault.external_shutdown.reset_after_release", requires=EMULATED)
async def external_shutdown(ctx: Ctx) -> None:
    """The external shutdown input (test port) latches EXTERNAL_SHUTDOWN within a slice or two;
    a fault reset is refused while it stands and accepted once it is released."""
    port = ctx.port
    assert port is not None
    link = ctx.link
    await ctx.enable(0)
    mark = link.mark()
    t0 = link.now()
    port.set_external_shutdown(True)
    code = FAULT_TABLE[FaultCode.EXTERNAL_SHUTDOWN][0]
    rx = await link.wait_code(mark, EMCY, 0.01, _has_code(code))
    dt = None if rx is None else rx.t - t0
    ctx.record("fault.external_shutdown.latched", dt is not None and dt <= 2 * TICK_S + ctx.tol.slack_s,
               None if dt is None else round(dt * 1e3, 4), f"<= {(2 * TICK_S + ctx.tol.slack_s) * 1e3:.4f}",
               f"input asserted to EMCY 0x{code:04X} (Safety runs every slice)", "ms")
    after = await ctx.control(0x0000, CW_FAULT_RESET)
    ctx.record("fault.external_shutdown.reset_refused", after == "FAULT", after, "== FAULT",
               "fault reset with the input still asserted")
    port.set_external_shutdown(False)
    after = await ctx.control(0x0000, CW_FAULT_RESET)
    ctx.record("fault.external_shutdown.reset_after_release", after == "SWITCH ON DISABLED", after,
               "== SWITCH ON DISABLED", "fault reset once the input is released")
