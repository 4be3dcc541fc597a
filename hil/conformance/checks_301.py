"""CiA 301 checks: boot-up, identity, heartbeat producer, NMT states and services, SDO and its
abort codes (SPEC.md "NMT (CiA 301)", "SDO (CiA 301)", "Timing contract")."""

from __future__ import annotations

import struct

from hil.conformance.context import CYCLE_S, Ctx
from hil.conformance.link import abort_code
from hil.conformance.suite import check
from protocol import sdo
from protocol.cia402 import CW_SHUTDOWN
from protocol.dictionary import DEVICE_TYPE, DICTIONARY, Ix
from protocol.faults import FAULT_TABLE, FaultCode
from protocol.ids import FunctionCode
from protocol.od import Access
from protocol.states import NmtCommand, NmtState
from protocol.timing import DISCOVERY_TIMEOUT_S, SDO_TIMEOUT_S, TICK_S

HB = FunctionCode.HEARTBEAT
TPDO_CODES = (FunctionCode.FEEDBACK, FunctionCode.STATUS)
#: The server's segmented-transfer timeout (SPEC.md, SDO: 0x05040000 after 1 s).
SDO_SERVER_TIMEOUT_S = 1.0


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1e3, 3)


# ----------------------------------------------------------------------------- boot-up
@check("nmt.boot_up.reset_node", "nmt.boot_up.reset_comm", "heartbeat.after_boot_up")
async def boot_up(ctx: Ctx) -> None:
    """NMT reset node / reset communication: the boot-up message 0x700+n [00] within the discovery
    timeout, then heartbeats carrying PRE-OPERATIONAL (0x7F)."""
    for command, name in ((NmtCommand.RESET_NODE, "nmt.boot_up.reset_node"),
                          (NmtCommand.RESET_COMM, "nmt.boot_up.reset_comm")):
        delay = await ctx.reset(command)
        ctx.record(name, delay is not None, _ms(delay), f"<= {DISCOVERY_TIMEOUT_S * 1e3:g}",
                   f"boot-up 0x{0x700 + ctx.node:03X} [00] after NMT {command.name} "
                   "(protocol.timing.DISCOVERY_TIMEOUT_S)", "ms")
    link = ctx.link
    mark = link.mark()
    period = await link.read_int(Ix.PRODUCER_HEARTBEAT) / 1000.0
    await link.sleep(2.5 * period)
    states = sorted({f.data[0] for f in link.since(mark, HB) if f.data})
    ctx.record("heartbeat.after_boot_up", states == [int(NmtState.PRE_OPERATIONAL)],
               ", ".join(f"0x{s:02X}" for s in states) or "none", "== 0x7F",
               f"heartbeat states over {2.5 * period * 1e3:g} ms after the boot-up (CiA 301)")


# ----------------------------------------------------------------------------- identity
@check("identity.device_type", "identity.protocol_major", "identity.record")
async def identity(ctx: Ctx) -> None:
    """0x1000 is a CiA 402 servo drive, 0x1018:03 carries our protocol major, 0x1018 is a record
    of four readable sub-indices."""
    link = ctx.link
    dtype = await link.read_int(Ix.DEVICE_TYPE)
    ctx.record("identity.device_type", dtype == DEVICE_TYPE, f"0x{dtype:08X}", f"== 0x{DEVICE_TYPE:08X}",
               "0x1000: profile 402, servo drive (SPEC.md, Object dictionary)")
    rev = await link.read_int(Ix.IDENTITY, 3)
    major = ctx.profile.revision >> 16  # the EDS's RevisionNumber
    ctx.record("identity.protocol_major", rev >> 16 == major, rev >> 16,
               f"== {major}", f"0x1018:03 = 0x{rev:08X} (major << 16 | minor; the EDS's major)")
    count = await link.read_int(Ix.IDENTITY, 0)
    values = [await link.read_int(Ix.IDENTITY, k) for k in (1, 2, 3, 4)]
    ctx.record("identity.record", count == 4, count, "== 4",
               "0x1018:00 highest sub-index; vendor, product, revision, serial = "
               + ", ".join(f"0x{v:08X}" for v in values))


# ----------------------------------------------------------------------------- heartbeat
async def _intervals(ctx: Ctx, beats: int) -> list[float]:
    """Intervals between the node's next ``beats`` + 1 heartbeats [s] (stamps within one tick)."""
    link = ctx.link
    period = await link.read_int(Ix.PRODUCER_HEARTBEAT) / 1000.0
    mark = link.mark()
    await link.listen((beats + 1.5) * period)
    stamps = [f.t for f in link.since(mark, HB)]
    return [b - a for a, b in zip(stamps, stamps[1:])]


@check("heartbeat.period", "heartbeat.jitter", "heartbeat.period_follows_0x1017")
async def heartbeat(ctx: Ctx) -> None:
    """The producer's mean period is 0x1017, its intervals differ by at most one task cycle
    (lockstep) and a new 0x1017 takes effect."""
    link = ctx.link
    tol = ctx.tol
    want = await link.read_int(Ix.PRODUCER_HEARTBEAT) / 1000.0
    iv = await _intervals(ctx, 8)
    mean = sum(iv) / len(iv) if iv else None
    lim = want * 0.001 + tol.slack_s
    ctx.record("heartbeat.period", mean is not None and abs(mean - want) <= lim, _ms(mean),
               f"in [{_ms(want - lim)}, {_ms(want + lim)}]",
               f"mean of {len(iv)} intervals against 0x1017 = {want * 1e3:g} ms, +-0.1 % + slack", "ms")
    jitter = max(iv) - min(iv) if iv else None
    ctx.record("heartbeat.jitter", jitter is not None and jitter <= tol.jitter_s + tol.slack_s,
               _ms(jitter), f"<= {_ms(tol.jitter_s + tol.slack_s)}",
               "longest minus shortest interval; the producer runs in the SendData slots (one "
               "cycle)", "ms")
    await link.write(Ix.PRODUCER_HEARTBEAT, 0, 50)
    await link.sleep(0.06)
    iv = await _intervals(ctx, 6)
    mean = sum(iv) / len(iv) if iv else None
    lim = 0.05 * 0.001 + tol.slack_s
    ctx.record("heartbeat.period_follows_0x1017", mean is not None and abs(mean - 0.05) <= lim,
               _ms(mean), f"in [{_ms(0.05 - lim)}, {_ms(0.05 + lim)}]",
               "mean interval after writing 0x1017 = 50 ms", "ms")


# ----------------------------------------------------------------------------- NMT
async def _tpdos_after_sync(ctx: Ctx, counter: int = 1) -> int:
    """TPDOs the node sends within 2 ms of a SYNC."""
    link = ctx.link
    mark = link.mark()
    link.sync(counter)
    await link.sleep(0.002)
    return sum(len(link.since(mark, c)) for c in TPDO_CODES)


async def _heartbeat_state(ctx: Ctx) -> int | None:
    """The state in the node's next heartbeat."""
    link = ctx.link
    mark = link.mark()
    rx = await link.wait_code(mark, HB, 0.25, step_s=0.0005)
    return rx.data[0] if rx is not None and rx.data else None


async def _sdo_answers(ctx: Ctx) -> bool:
    return await ctx.link.sdo_raw(sdo.initiate_upload_request(Ix.DEVICE_TYPE, 0)) is not None


def _hex(v: int | None) -> str:
    return "none" if v is None else f"0x{v:02X}"


@check("nmt.preop.services", "nmt.preop.rpdo_ignored", "nmt.start.operational", "nmt.stop.stopped",
       "nmt.stop.services", "nmt.enter_preop.from_stopped", "nmt.enter_preop.from_operational")
async def nmt_states(ctx: Ctx) -> None:
    """Which services answer in each NMT state (SPEC.md's table): SDO and SYNC without TPDO in
    PRE-OPERATIONAL; TPDOs in OPERATIONAL; neither SDO nor TPDO in STOPPED; heartbeats always,
    carrying the state."""
    link = ctx.link
    tpdos = await _tpdos_after_sync(ctx)
    answers = await _sdo_answers(ctx)
    ctx.record("nmt.preop.services", tpdos == 0 and answers, f"TPDOs {tpdos}, SDO "
               f"{'answered' if answers else 'silent'}", "TPDOs 0, SDO answered",
               "a SYNC and an SDO upload of 0x1000 in PRE-OPERATIONAL")
    link.control(CW_SHUTDOWN)
    await link.sleep(ctx.settle_s)
    st = await ctx.state()
    ctx.record("nmt.preop.rpdo_ignored", st == "SWITCH ON DISABLED", st, "== SWITCH ON DISABLED",
               "CONTROL (RPDO2) shutdown in PRE-OPERATIONAL is dropped (CiA 301: no PDO)")
    link.nmt(NmtCommand.START)
    hb = await _heartbeat_state(ctx)
    tpdos = await _tpdos_after_sync(ctx, 2)
    want = ctx.profile.sync_tpdos
    ctx.record("nmt.start.operational", hb == NmtState.OPERATIONAL and tpdos == want,
               f"heartbeat {_hex(hb)}, TPDOs {tpdos}", f"heartbeat 0x05, TPDOs {want}",
               "NMT START: the next heartbeat and a SYNC's synchronous TPDOs (the EDS's: "
               "FEEDBACK + STATUS in the icddr profile)")
    link.nmt(NmtCommand.STOP)
    hb = await _heartbeat_state(ctx)
    ctx.record("nmt.stop.stopped", hb == NmtState.STOPPED, _hex(hb), "== 0x04",
               "the heartbeat after NMT STOP")
    tpdos = await _tpdos_after_sync(ctx, 3)
    answers = await _sdo_answers(ctx)
    ctx.record("nmt.stop.services", tpdos == 0 and not answers, f"TPDOs {tpdos}, SDO "
               f"{'answered' if answers else 'silent'}", "TPDOs 0, SDO silent",
               f"a SYNC and an SDO upload in STOPPED (no response within {SDO_TIMEOUT_S * 1e3:g} ms)")
    link.nmt(NmtCommand.ENTER_PREOP)
    hb = await _heartbeat_state(ctx)
    answers = await _sdo_answers(ctx)
    ctx.record("nmt.enter_preop.from_stopped", hb == NmtState.PRE_OPERATIONAL and answers,
               f"heartbeat {_hex(hb)}, SDO {'answered' if answers else 'silent'}",
               "heartbeat 0x7F, SDO answered", "NMT ENTER_PREOP from STOPPED")
    await ctx.start()
    link.nmt(NmtCommand.ENTER_PREOP)
    hb = await _heartbeat_state(ctx)
    tpdos = await _tpdos_after_sync(ctx, 4)
    ctx.record("nmt.enter_preop.from_operational", hb == NmtState.PRE_OPERATIONAL and tpdos == 0,
               f"heartbeat {_hex(hb)}, TPDOs {tpdos}", "heartbeat 0x7F, TPDOs 0",
               "NMT ENTER_PREOP from OPERATIONAL: TPDOs stop")


@check("nmt.stop.emcy_suppressed", "nmt.preop.emcy")
async def emcy_by_state(ctx: Ctx) -> None:
    """EMCY is not a service of STOPPED: a malformed frame there sends none; in PRE-OPERATIONAL
    the same frame sends EMCY 0x8200 (RX_MALFORMED)."""
    link = ctx.link
    bad = (0x000, bytes([0x07, ctx.node]))  # NMT command 7: malformed (SPEC.md, Faults)
    link.nmt(NmtCommand.STOP)
    await link.sleep(ctx.settle_s)
    mark = link.mark()
    link.send_raw(*bad)
    await link.sleep(0.01)
    stopped = len(link.since(mark, FunctionCode.EMCY))
    ctx.record("nmt.stop.emcy_suppressed", stopped == 0, stopped, "== 0",
               "EMCYs within 10 ms of an NMT command 7 in STOPPED")
    link.nmt(NmtCommand.ENTER_PREOP)
    await link.sleep(0.15)  # past the 100 ms spacing of warning EMCYs
    mark = link.mark()
    link.send_raw(*bad)
    await link.sleep(0.01)
    codes = [struct.unpack_from("<H", f.data)[0] for f in link.since(mark, FunctionCode.EMCY)
             if len(f.data) >= 2]
    want = FAULT_TABLE[FaultCode.RX_MALFORMED][0]
    ctx.record("nmt.preop.emcy", codes == [want], ", ".join(f"0x{c:04X}" for c in codes) or "none",
               f"== 0x{want:04X}", "EMCYs within 10 ms of the same frame in PRE-OPERATIONAL")


@check("nmt.reset_comm.defaults", "nmt.reset_node.defaults", needs=(Ix.DEMAND_LIMIT,))
async def nmt_resets(ctx: Ctx) -> None:
    """RESET_COMM restores 0x1000..0x1FFF only (0x1017 back, 0x2001 kept); RESET_NODE restores
    every object (0x2001 back)."""
    link = ctx.link
    hb_default = int(DICTIONARY.entry(Ix.PRODUCER_HEARTBEAT).default_for(ctx.node))
    lim_default = int(DICTIONARY.entry(Ix.DEMAND_LIMIT).default_for(ctx.node))
    await link.write(Ix.PRODUCER_HEARTBEAT, 0, 50)
    await link.write(Ix.DEMAND_LIMIT, 0, 1000)
    await ctx.reset(NmtCommand.RESET_COMM)
    hb, lim = await link.read_int(Ix.PRODUCER_HEARTBEAT), await link.read_int(Ix.DEMAND_LIMIT)
    ctx.record("nmt.reset_comm.defaults", hb == hb_default and lim == 1000,
               f"0x1017 {hb}, 0x2001 {lim}", f"0x1017 {hb_default}, 0x2001 1000",
               "0x1017 := 50 and 0x2001 := 1000, then NMT RESET_COMM (SPEC.md, NMT)")
    await ctx.reset(NmtCommand.RESET_NODE)
    lim = await link.read_int(Ix.DEMAND_LIMIT)
    ctx.record("nmt.reset_node.defaults", lim == lim_default, lim, f"== {lim_default}",
               "0x2001 after NMT RESET_NODE")


# ----------------------------------------------------------------------------- SDO transfers
def _upload(index: int, subindex: int = 0) -> bytes:
    return struct.pack("<BHB", 0x40, index, subindex) + bytes(4)


@check("sdo.expedited_upload", "sdo.expedited_download", "sdo.segmented_upload",
       "sdo.segmented_download")
async def sdo_transfers(ctx: Ctx) -> None:
    """Expedited upload and download with the index echoed; the segmented upload of 0x1008 and a
    segmented download, byte for byte as CiA 301 frames them."""
    link = ctx.link
    resp = await link.sdo_raw(_upload(Ix.DEVICE_TYPE))
    want = struct.pack("<BHBI", 0x43, Ix.DEVICE_TYPE, 0, DEVICE_TYPE)
    ctx.record("sdo.expedited_upload", resp == want, resp.hex(" ") if resp else "none",
               f"== {want.hex(' ')}", "upload 0x1000: command 0x43 (expedited, 4 bytes), index echoed")
    resp = await link.sdo_raw(struct.pack("<BHBH2x", 0x2B, Ix.PRODUCER_HEARTBEAT, 0, 70))
    back = await link.read_int(Ix.PRODUCER_HEARTBEAT)
    want = struct.pack("<BHB4x", 0x60, Ix.PRODUCER_HEARTBEAT, 0)
    ctx.record("sdo.expedited_download", resp == want and back == 70,
               f"{resp.hex(' ') if resp else 'none'}; read back {back}", f"{want.hex(' ')}; read back 70",
               "download 0x1017 = 70 (command 0x2B, 2 bytes)")
    name = str(ctx.profile.dictionary.entry(Ix.DEVICE_NAME).default_for(ctx.node)).encode("ascii")
    got, detail = await _segmented_upload(ctx, Ix.DEVICE_NAME)
    ctx.record("sdo.segmented_upload", got == name, len(got) if got is not None else None,
               f"== {len(name)}", f"0x1008 in 7-byte segments, toggle alternating: {detail}", "bytes")
    ok, detail = await _segmented_download(ctx, Ix.PRODUCER_HEARTBEAT, struct.pack("<H", 80))
    back = await link.read_int(Ix.PRODUCER_HEARTBEAT)
    ctx.record("sdo.segmented_download", ok and back == 80, back, "== 80",
               f"0x1017 = 80 as a segmented download of 2 bytes: {detail}")


async def _segmented_upload(ctx: Ctx, index: int) -> tuple[bytes | None, str]:
    link = ctx.link
    resp = await link.sdo_raw(_upload(index))
    if resp is None or resp[0] != 0x41 or resp[1:4] != struct.pack("<HB", index, 0):
        return None, f"initiate answered {resp.hex(' ') if resp else 'nothing'}"
    (size,) = struct.unpack_from("<I", resp, 4)
    value = bytearray()
    toggle = 0
    for _ in range(1 + size // 7):
        seg = await link.sdo_raw(sdo.upload_segment_request(toggle))
        if seg is None or seg[0] & 0xE0 != 0 or (seg[0] >> 4) & 1 != toggle:
            return None, f"segment {toggle} answered {seg.hex(' ') if seg else 'nothing'}"
        value += seg[1:8 - ((seg[0] >> 1) & 7)]
        if seg[0] & 1:
            break
        toggle ^= 1
    return bytes(value), f"size {size} indicated, {len(value)} received"


async def _segmented_download(ctx: Ctx, index: int, value: bytes) -> tuple[bool, str]:
    link = ctx.link
    resp = await link.sdo_raw(struct.pack("<BHBI", 0x21, index, 0, len(value)))
    if resp is None or resp[0] != 0x60:
        return False, f"initiate answered {resp.hex(' ') if resp else 'nothing'}"
    seg = await link.sdo_raw(sdo.download_segment_request(0, value, True))
    if seg is None or seg[0] != 0x20:
        return False, f"segment answered {seg.hex(' ') if seg else 'nothing'}"
    return True, "initiate 0x21 (size indicated), one last segment"


# ----------------------------------------------------------------------------- SDO aborts
def _write_only(ctx: Ctx) -> tuple[int, int] | None:
    for e in ctx.profile.dictionary.entries():
        if e.access is Access.WO:
            return e.index, e.subindex
    return None


async def _abort_of(ctx: Ctx, request: bytes) -> tuple[int | None, str]:
    resp = await ctx.link.sdo_raw(request)
    return abort_code(resp), resp.hex(" ") if resp else "none"


def _record_abort(ctx: Ctx, name: str, got: tuple[int | None, str], want: int, how: str) -> None:
    code, raw = got
    ctx.record(name, code == want, "none" if code is None else f"0x{code:08X}", f"== 0x{want:08X}",
               f"{how}; response {raw} (SPEC.md SDO table: {sdo.describe_abort(want)})")


def _download(index: int, subindex: int, value: bytes) -> bytes:
    return sdo.initiate_download_request(index, subindex, value)


@check("sdo.abort.toggle", "sdo.abort.command", "sdo.abort.block_size", "sdo.abort.no_transfer",
       "sdo.abort.write_only", "sdo.abort.read_only", "sdo.abort.no_object", "sdo.abort.length_high",
       "sdo.abort.length_low", "sdo.abort.no_subindex", "sdo.abort.value", "sdo.abort.range_high",
       "sdo.abort.range_low", "sdo.abort.device_state")
async def sdo_aborts(ctx: Ctx) -> None:
    """Every abort code of SPEC.md's SDO table that a client can provoke, each by the request that
    SPEC.md names for it (the server timeout has a check of its own)."""
    link = ctx.link
    await link.sdo_raw(_upload(Ix.DEVICE_NAME))
    _record_abort(ctx, "sdo.abort.toggle", await _abort_of(ctx, sdo.upload_segment_request(1)),
                  sdo.ABORT_TOGGLE, "segmented upload of 0x1008, first segment with toggle 1")
    _record_abort(ctx, "sdo.abort.command", await _abort_of(ctx, struct.pack("<BHB4x", 0xE0, 0x1000, 0)),
                  sdo.ABORT_COMMAND, "command specifier 7")
    _record_abort(ctx, "sdo.abort.block_size",
                  await _abort_of(ctx, struct.pack("<BHB4x", 0xA0, Ix.DEVICE_NAME, 0)),
                  sdo.ABORT_BLOCK_SIZE, "block upload initiate (ccs 5) with block size 0")
    _record_abort(ctx, "sdo.abort.no_transfer", await _abort_of(ctx, sdo.upload_segment_request(0)),
                  sdo.ABORT_COMMAND, "an upload segment with no transfer in progress")
    wo = _write_only(ctx)
    if wo is None:
        ctx.record("sdo.abort.write_only", True, None, f"== 0x{sdo.ABORT_WRITE_ONLY:08X}",
                   "skipped: not provokable, the dictionary has no write-only object", skipped=True)
    else:
        _record_abort(ctx, "sdo.abort.write_only", await _abort_of(ctx, _upload(*wo)),
                      sdo.ABORT_WRITE_ONLY, f"upload of write-only 0x{wo[0]:04X}:{wo[1]:02X}")
    _record_abort(ctx, "sdo.abort.read_only",
                  await _abort_of(ctx, _download(Ix.DEVICE_TYPE, 0, bytes(4))),
                  sdo.ABORT_READ_ONLY, "download to 0x1000 (read-only)")
    missing = next(i for i in range(0x5FFF, 0x1FFF, -1) if i not in ctx.profile.dictionary)
    _record_abort(ctx, "sdo.abort.no_object", await _abort_of(ctx, _upload(missing)),
                  sdo.ABORT_NO_OBJECT, f"upload of 0x{missing:04X} (not in the dictionary)")
    _record_abort(ctx, "sdo.abort.length_high",
                  await _abort_of(ctx, _download(Ix.PRODUCER_HEARTBEAT, 0, struct.pack("<I", 100))),
                  sdo.ABORT_LENGTH_HIGH, "4 bytes to 0x1017 (UNSIGNED16)")
    _record_abort(ctx, "sdo.abort.length_low",
                  await _abort_of(ctx, _download(Ix.PRODUCER_HEARTBEAT, 0, b"\x64")),
                  sdo.ABORT_LENGTH_LOW, "1 byte to 0x1017 (UNSIGNED16)")
    _record_abort(ctx, "sdo.abort.no_subindex", await _abort_of(ctx, _upload(Ix.IDENTITY, 9)),
                  sdo.ABORT_NO_SUBINDEX, "upload of 0x1018:09")
    _record_abort(ctx, "sdo.abort.value", await _abort_of(ctx, _download(Ix.MODES, 0, b"\x05")),
                  sdo.ABORT_RANGE, "0x6060 = 5 (not a mode of this drive)")
    hi = int(ctx.profile.dictionary.entry(Ix.CYCLE_PERIOD).maximum or 0) + 1
    _record_abort(ctx, "sdo.abort.range_high",
                  await _abort_of(ctx, _download(Ix.CYCLE_PERIOD, 0, struct.pack("<I", hi))),
                  sdo.ABORT_RANGE_HIGH, f"0x1006 = {hi} us (above its maximum)")
    lo = int(ctx.profile.dictionary.entry(Ix.CYCLE_PERIOD).minimum or 0) - 1
    _record_abort(ctx, "sdo.abort.range_low",
                  await _abort_of(ctx, _download(Ix.CYCLE_PERIOD, 0, struct.pack("<I", lo))),
                  sdo.ABORT_RANGE_LOW, f"0x1006 = {lo} us (below its minimum)")
    if Ix.ROT_OFFSET in ctx.profile.objects:
        _record_abort(ctx, "sdo.abort.device_state",
                      await _abort_of(ctx, _download(Ix.MODES, 0, b"\x01")),
                      sdo.ABORT_DEVICE_STATE, "0x6060 = 1 (profile position) on an uncalibrated axis "
                      "(after NMT RESET_NODE)")
    else:  # a drive without RotOffset: switching on by SDO in PRE-OPERATIONAL
        await link.write(Ix.CONTROLWORD, 0, CW_SHUTDOWN)
        await link.sleep(ctx.settle_s)
        _record_abort(ctx, "sdo.abort.device_state",
                      await _abort_of(ctx, _download(Ix.CONTROLWORD, 0, b"\x07\x00")),
                      sdo.ABORT_DEVICE_STATE, "0x6040 = 0x0007 (switch on) by SDO in "
                      "PRE-OPERATIONAL, after shutdown")


@check("sdo.abort.server_timeout")
async def sdo_server_timeout(ctx: Ctx) -> None:
    """A segmented upload started and left: the server aborts with 0x05040000 after 1 s (the
    server timeout), no sooner, within one task cycle plus the receive latency."""
    link = ctx.link
    mark = link.mark()
    resp = await link.sdo_raw(_upload(Ix.DEVICE_NAME))
    t_last = link.now() if resp is None else link.rx[-1].t
    # the node measures its timeout from the request's arrival; the request left before its
    # response: the response's stamp is an upper bound of the request's send time
    t_sent = link.since(mark, FunctionCode.SDO_TX)[0].t if resp is not None else t_last
    rx = await link.wait_code(mark, FunctionCode.SDO_TX, SDO_SERVER_TIMEOUT_S + 0.1,
                              lambda d: abort_code(d) == sdo.ABORT_TIMEOUT, step_s=2 * TICK_S)
    lo = SDO_SERVER_TIMEOUT_S - CYCLE_S - ctx.tol.slack_s
    hi = SDO_SERVER_TIMEOUT_S + 2 * CYCLE_S + ctx.tol.slack_s
    delay = None if rx is None else rx.t - t_sent
    ctx.record("sdo.abort.server_timeout", delay is not None and lo <= delay <= hi, _ms(delay),
               f"in [{_ms(lo)}, {_ms(hi)}]",
               "from the initiate response to the abort 0x05040000 (1 s server timeout, checked "
               "once per cycle)", "ms")
