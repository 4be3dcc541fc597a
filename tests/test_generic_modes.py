"""The generic profile's modes on the rig (the plant moving), in virtual time: a scripted master
on the in-process bus sends literal CiA 301/402 frames (SDO, NMT, SYNC, RPDO1) and reads the
TPDOs, as a vendor-neutral master would. Expected outcomes come from CiA 402 (the handshake bits)
and the rig's truth (the plant's joint angles), not from the firmware's code."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterator

import can
import pytest

from axis_fw.commutation import POLE_PAIRS
from hil.buses import fresh_virtual_channel, node_buses
from hil.physical import RigParams
from hil.plant.resolver import COUNTS_PER_RAD
from hil.rig import Rig
from hil.scenario import factory_rot_offsets
from protocol.timing import TICK_HZ

MS = TICK_HZ // 1000
SYNC_MS = 10


class Bench:
    """Rig (generic profile, nodes 1 and 2) + a master bus; virtual time only."""

    def __init__(self, buses: list[can.BusABC], master: can.BusABC, transition_ms: int = 10,
                 boot_ms: int = 0, batched: bool = True,
                 log: Callable[[can.Message], None] | None = None) -> None:
        self.rig = Rig(buses, seed=0, profile="generic", boot_ms=boot_ms,
                       transition_ms=transition_ms, batched=batched, log=log)
        self.master = master
        self.frames: list[tuple[int, int, bytes]] = []  #: (tick, id, data) received by the master
        self.sync_on = False
        self._next_sync = 0

    def send(self, can_id: int, data: bytes) -> None:
        self.master.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def run_ms(self, ms: float) -> None:
        end = self.rig.now + int(ms * MS)
        while self.rig.now < end:
            step = min(end, self.rig.now + MS)
            if self.sync_on and self.rig.now >= self._next_sync:
                self.send(0x080, b"")
                self._next_sync = self.rig.now + SYNC_MS * MS
            if self.rig.now % (100 * MS) < MS:
                self.send(0x77F, b"\x05")  # the master's heartbeat (0x1016 watches node 127)
            self.rig.advance_to(step)
            while (msg := self.master.recv(timeout=0)) is not None:
                self.frames.append((self.rig.now, msg.arbitration_id, bytes(msg.data)))

    def sdo(self, node: int, request: bytes) -> bytes:
        self.frames.clear()
        self.send(0x600 + node, request)
        self.run_ms(2)
        resp = [d for _, c, d in self.frames if c == 0x580 + node]
        assert len(resp) == 1, resp
        return resp[0]

    def write(self, node: int, index: int, sub: int, data: bytes) -> int:
        cmd = 0x23 | ((4 - len(data)) << 2)
        resp = self.sdo(node, struct.pack("<BHB", cmd, index, sub) + data.ljust(4, b"\x00"))
        return int(struct.unpack_from("<I", resp, 4)[0]) if resp[0] == 0x80 else 0

    def read(self, node: int, index: int, sub: int, fmt: str) -> int:
        resp = self.sdo(node, struct.pack("<BHB", 0x40, index, sub) + bytes(4))
        assert resp[0] & 0xF0 == 0x40, resp.hex()
        return int(struct.unpack_from(fmt, resp, 4)[0])

    def statusword(self, node: int = 1) -> int:
        return self.read(node, 0x6041, 0, "<H")

    def angle_counts(self, axis: int) -> float:
        """The plant's joint angle (the rig's truth) [counts]."""
        return float(self.rig.plant.state.x[axis]) * COUNTS_PER_RAD

    def enable(self, node: int, mode: int) -> float:
        """Mode, NMT start, shutdown / switch on / enable by RPDO1; waits for OPERATION ENABLED
        (the first enable finds the commutation offset). Returns the virtual seconds the enable
        command (T4) took to OPERATION ENABLED."""
        assert self.write(node, 0x6060, 0, bytes([mode])) == 0
        self.send(0x000, bytes([0x01, node]))
        self.run_ms(5)
        # each command once the one before is done, as a CiA 402 master does (a shutdown from
        # OPERATION ENABLED brakes to standstill first: 0x605B = 1)
        for cw, state, polls in ((0x06, 0x21, 150), (0x07, 0x23, 20), (0x0F, 0x27, 200)):
            t0 = self.rig.now  # the enable (T4) proper is timed: the search runs there
            self.send(0x200 + node, struct.pack("<H", cw))
            for _ in range(polls):
                self.run_ms(20 if cw != 0x0F else 50)
                if self.statusword(node) & 0x6F == state:
                    break
            else:
                raise AssertionError(f"controlword 0x{cw:04X}: statusword "
                                     f"0x{self.statusword(node):04X}, not 0x..{state:02X}")
        return (self.rig.now - t0) / TICK_HZ


@pytest.fixture
def bench() -> Iterator[Bench]:
    channel = fresh_virtual_channel()
    with node_buses("virtual", channel, 2) as buses:
        master = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        try:
            yield Bench(buses, master)
        finally:
            master.shutdown()


def test_first_enable_finds_the_commutation_offset_then_cst_torque_moves(bench: Bench) -> None:
    """The first enable shows SWITCHED ON (0x..23) until the offset is found, then OPERATION
    ENABLED; in cst a positive target torque (0x6071, per mille) turns joint 1 positive, and 0x6077
    reports it; a later enable is quick (no new search)."""
    bench.send(0x201, b"")  # a malformed RPDO in PRE-OPERATIONAL is not processed
    bench.send(0x000, bytes([0x01, 1]))
    bench.run_ms(5)
    bench.send(0x201, struct.pack("<H", 0x06))
    bench.run_ms(20)
    bench.send(0x201, struct.pack("<H", 0x0F))
    bench.run_ms(200)
    assert bench.statusword() & 0x6F == 0x23  # still searching: shown as SWITCHED ON
    took = bench.enable(1, 10)
    assert 0.5 < took < 20.0
    found = int(bench.rig.firmwares[0].store.get(0x2000))  # inside the drive: not on the wire
    diff = (found - factory_rot_offsets(RigParams())[0]) % (65536 // POLE_PAIRS)
    assert min(diff, 65536 // POLE_PAIRS - diff) * POLE_PAIRS * 360 / 65536 < 0.5  # deg electrical
    bench.sync_on = True
    start = bench.angle_counts(0)
    assert bench.write(1, 0x6071, 0, struct.pack("<h", 150)) == 0
    bench.run_ms(300)
    assert bench.angle_counts(0) - start > 200
    assert bench.read(1, 0x6077, 0, "<h") == 150
    bench.send(0x201, struct.pack("<H", 0x06))  # shutdown, enable again: no second search
    bench.run_ms(30)
    assert bench.enable(1, 10) < 0.2


def test_csp_follows_the_target_taken_at_each_sync(bench: Bench) -> None:
    """csp: a target 2000 counts away, written by SDO, is held by the drive's own loop (the plant
    ends within 100 counts of it); the position actual value reports it."""
    bench.enable(1, 8)
    bench.sync_on = True
    target = int(round(bench.angle_counts(0))) + 2000
    assert bench.write(1, 0x607A, 0, struct.pack("<i", target)) == 0
    bench.run_ms(1500)
    assert abs(bench.angle_counts(0) - target) < 100
    assert abs(bench.read(1, 0x6064, 0, "<i") - target) < 100
    assert bench.statusword() & 0x1000  # bit 12: the drive follows the target


def test_profile_position_handshake_and_target_reached(bench: Bench) -> None:
    """pp: bit 4 rising takes 0x607A (bit 12 acknowledges, cleared with bit 4), bit 10 clears while
    the trapezoid runs and is set at its end, with the arm at the target; bit 6 moves relative."""
    bench.enable(1, 1)
    here = int(round(bench.angle_counts(0)))
    assert bench.write(1, 0x6081, 0, struct.pack("<I", 20000)) == 0  # counts/s
    assert bench.write(1, 0x607A, 0, struct.pack("<i", here + 3000)) == 0
    assert bench.statusword() & 0x0400  # no set-point yet: target reached
    bench.send(0x201, struct.pack("<H", 0x1F))
    bench.run_ms(15)
    sw = bench.statusword()
    assert sw & 0x1000 and not sw & 0x0400, hex(sw)
    bench.send(0x201, struct.pack("<H", 0x0F))
    bench.run_ms(15)
    assert not bench.statusword() & 0x1000
    bench.run_ms(1500)
    assert bench.statusword() & 0x0400
    assert abs(bench.angle_counts(0) - (here + 3000)) < 150
    assert bench.write(1, 0x607A, 0, struct.pack("<i", -1000)) == 0
    bench.send(0x201, struct.pack("<H", 0x5F))  # relative
    bench.run_ms(1500)
    assert abs(bench.angle_counts(0) - (here + 2000)) < 150


@pytest.mark.parametrize("method, offset", [(-1, 0), (-1, 100), (37, 500)])
def test_homing_sets_the_reference(bench: Bench, method: int, offset: int) -> None:
    """Homing: the arm first moved 3000 counts away in csp; in mode 6 before the start bits 12/10
    = 0/1; after bit 4, attained (bits 12 and 10), and 0x6064 = the plant's joint angle + 0x607C
    (method -1, the icddr reference) or 0x607C (37)."""
    assert bench.write(1, 0x6098, 0, struct.pack("<b", method)) == 0
    assert bench.write(1, 0x607C, 0, struct.pack("<i", offset)) == 0
    bench.enable(1, 8)
    bench.sync_on = True
    away = int(round(bench.angle_counts(0))) + 3000
    assert bench.write(1, 0x607A, 0, struct.pack("<i", away)) == 0
    bench.run_ms(1500)
    assert abs(bench.angle_counts(0) - away) < 100
    assert bench.write(1, 0x6060, 0, b"\x06") == 0
    bench.run_ms(20)
    assert bench.statusword() & 0x3400 == 0x0400
    bench.send(0x201, struct.pack("<H", 0x1F))
    bench.run_ms(20)
    assert bench.statusword() & 0x3400 == 0x1400
    truth = bench.angle_counts(0)
    want = truth + offset if method == -1 else offset
    assert abs(bench.read(1, 0x6064, 0, "<i") - want) < 30


def test_unsupported_homing_method_is_refused(bench: Bench) -> None:
    """0x6098 takes -1, 35, 37 only: 1 (a limit-switch method) answers 0x06090030."""
    assert bench.write(1, 0x6098, 0, struct.pack("<b", 1)) == 0x0609_0030
    assert math.isfinite(bench.angle_counts(1))


def _scripted_log(batched: bool) -> tuple[list[tuple[float, int, bytes]], int]:
    channel = fresh_virtual_channel()
    log: list[tuple[float, int, bytes]] = []
    with node_buses("virtual", channel, 2) as buses:
        master = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        try:
            b = Bench(buses, master, boot_ms=200, batched=batched,
                      log=lambda msg: log.append((msg.timestamp, msg.arbitration_id, bytes(msg.data))))
            b.run_ms(250)
            assert b.write(1, 0x1800, 1, struct.pack("<I", 0x8000_0181)) == 0  # TPDO1: sw + pos
            assert b.write(1, 0x1A00, 0, b"\x00") == 0
            assert b.write(1, 0x1A00, 1, struct.pack("<I", 0x6041_0010)) == 0
            assert b.write(1, 0x1A00, 2, struct.pack("<I", 0x6064_0020)) == 0
            assert b.write(1, 0x1A00, 0, b"\x02") == 0
            assert b.write(1, 0x1800, 1, struct.pack("<I", 0x181)) == 0
            assert b.write(1, 0x6060, 0, b"\x0a") == 0
            b.send(0x000, bytes([0x01, 0]))
            b.sync_on = True
            for cw in (0x06, 0x07, 0x0F):
                b.send(0x201, struct.pack("<H", cw))
                b.send(0x202, struct.pack("<H", cw))
                b.run_ms(20)
            b.run_ms(1200)  # the commutation search runs (fixed field angles)
        finally:
            master.shutdown()
    return log, b.rig.slices_batched


def test_batched_cycles_give_the_tick_by_tick_log() -> None:
    """The generic profile runs the rig's batched cycles (never the compiled quiet path): the same
    script gives the same CAN log, frame for frame and stamp for stamp, as tick by tick."""
    (batched, n_batched), (ticked, n_ticked) = _scripted_log(True), _scripted_log(False)
    assert n_batched > 10_000 and n_ticked == 0
    assert len(batched) > 300
    assert batched == ticked


def test_event_rpdo_acts_at_once_sync_rpdo_at_the_next_sync(bench: Bench) -> None:
    """cst: 0x6071 in an event-driven RPDO (RPDO4, type 254) acts on receipt; in a synchronous one
    (RPDO3 remapped to 0x6040 + 0x6071, type 1) only at the next SYNC (CiA 301)."""
    w = bench.write
    assert w(1, 0x1403, 1, struct.pack("<I", 0x501)) == 0  # RPDO4 valid, as shipped: type 254
    assert w(1, 0x1402, 2, b"\x01") == 0
    assert w(1, 0x1602, 0, b"\x00") == 0
    assert w(1, 0x1602, 2, struct.pack("<I", 0x6071_0010)) == 0
    assert w(1, 0x1602, 0, b"\x02") == 0
    assert w(1, 0x1402, 1, struct.pack("<I", 0x401)) == 0
    bench.enable(1, 10)
    bench.send(0x501, struct.pack("<Hh", 0x0F, 100))
    bench.run_ms(3)
    assert bench.read(1, 0x6077, 0, "<h") == 100
    bench.send(0x401, struct.pack("<Hh", 0x0F, 200))
    bench.run_ms(20)
    assert bench.read(1, 0x6077, 0, "<h") == 100  # no SYNC yet
    bench.send(0x080, b"")
    bench.run_ms(3)
    assert bench.read(1, 0x6077, 0, "<h") == 200
