"""The optimised paths give the straightforward paths' results exactly.

* The rig's batched 16-slice cycles (``Rig(batched=True)``, ``axis_fw.batch``) against the rig
  ticking every firmware and stepping the plant interval by interval: the same CAN log byte for
  byte, the same plant state bit for bit, the same firmware state, over a script full of the
  events that cut a batch short (frames mid-cycle, faults, a stall, the watchdog, NMT resets).
* A whole lockstep session (commissioning, IJ and FDC movements) both ways: identical logs.
* The cached configuration and the SMPV table against what they stand for.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import can
import pytest

from axis_fw import batch, tasks
from axis_fw.firmware import AxisFirmware
from axis_fw.schedule import SLICE_TABLE
from axis_fw.submodulation import D_MAX, PATTERN, smpvs
from hil import session
from hil.buses import fresh_virtual_channel
from hil.embedded_bus import EmbeddedBus
from hil.physical import RigParams
from hil.rig import Rig
from master.experiment import Experiment, ExperimentConfig
from master.trajectories import MOVEMENTS
from protocol.cia402 import (
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    DriveState,
    Mode,
)
from protocol.dictionary import Ix

Action = Callable[[Rig, can.BusABC], None]


def _frame(can_id: int, data: bytes) -> Action:
    def act(rig: Rig, bus: can.BusABC) -> None:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    return act


def _sdo_write(node: int, index: int, sub: int, value: int, size: int) -> Action:
    cmd = 0x23 | ((4 - size) << 2)
    data = struct.pack("<BHB", cmd, index, sub) + value.to_bytes(size, "little", signed=value < 0)
    return _frame(0x600 + node, data.ljust(8, b"\x00"))


def _control(node: int, cw: int) -> Action:
    return _frame(0x300 + node, struct.pack("<H", cw))


def _board(axis: int, **attrs: bool) -> Action:
    def act(rig: Rig, bus: can.BusABC) -> None:
        for k, v in attrs.items():
            setattr(rig.firmwares[axis].board, k, v)
    return act


def _stall(axis: int, ticks: int) -> Action:
    def act(rig: Rig, bus: can.BusABC) -> None:
        rig.firmwares[axis].inject_stall(ticks)
    return act


def _script() -> list[tuple[int, Action]]:
    """Events on and off the 16-tick grid, so that frames land inside batched cycles and outside;
    the events that leave the axes out of step with each other (a stall, a reset of one node)
    come last, as no cycle is batched after them."""
    s: list[tuple[int, Action]] = [(37, _frame(0x000, bytes([0x01, 0])))]  # NMT START all
    t = 96
    for node in (1, 2):
        s.append((t, _sdo_write(node, Ix.ROT_OFFSET, 0, 0, 2)))
        s.append((t + 40, _sdo_write(node, Ix.MODES, 0, int(Mode.CYCLIC_VOLTAGE), 1)))
        t += 96
    s.append((t, _sdo_write(2, Ix.CONSUMER_HEARTBEAT, 1, (0x7F << 16) | 100, 4)))  # 100 ms
    t += 48
    for cw in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION):
        for node in (1, 2):
            s.append((t, _control(node, cw)))
            t += 7
        t += 50
    counter = 0
    for k in range(44):  # SYNC + DEMAND + master heartbeat every 240 ticks
        counter = counter % 240 + 1
        t0 = 1008 + 240 * k + (8 if k % 2 else 0)
        s.append((t0, _frame(0x080, bytes([counter]))))
        s.append((t0 + 32, _frame(0x201, struct.pack("<hB", 6000 * (-1) ** (k // 5), counter))))
        s.append((t0 + 32, _frame(0x202, struct.pack("<hB", -4000, counter))))
        if k < 20:
            s.append((t0 + 48, _frame(0x77F, b"\x05")))
        if k == 12:
            s.append((t0 + 64, _frame(0x501, b"\x01\x02")))  # unknown function code: EMCY
        if k == 16:
            s.append((t0 + 80, _board(0, external_shutdown=True)))
            s.append((t0 + 160, _board(0, external_shutdown=False)))
        if k == 18:
            s.append((t0 + 5, _control(1, CW_FAULT_RESET)))
            for i, cw in enumerate((CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION)):
                s.append((t0 + 96 + 16 * i, _control(1, cw)))
        if k == 24:  # a quick stop: its hold ends in Application (slice 14), the stage goes off
            s.append((t0 + 48, _control(1, CW_QUICK_STOP)))
    # the master's heartbeat stops at k = 20: node 2's consumer (100 ms) faults it in GetMode
    t = 1008 + 240 * 44
    s.append((t, _frame(0x000, bytes([0x81, 0]))))  # NMT RESET_NODE both, inside a batched cycle
    s.append((t + 400, _stall(1, 20)))  # a hung task, shorter than the watchdog
    s.append((t + 800, _stall(0, 80)))  # the watchdog trips
    s.append((t + 1200, _frame(0x000, bytes([0x81, 2]))))  # NMT RESET_NODE node 2 only
    return s


_states_seen: set[DriveState] = set()


def _run(batched: bool, script: list[tuple[int, Action]], end: int) -> tuple[object, ...]:
    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(3)]
    log: list[tuple[float, int, bytes]] = []
    try:
        dut = Rig(buses[:2], RigParams(), seed=5, batched=batched,
                  log=lambda msg: log.append((msg.timestamp, msg.arbitration_id, bytes(msg.data))))
        for tick, act in sorted(script, key=lambda e: e[0]):
            dut.advance_to(tick)
            _states_seen.update(fw.drive.state for fw in dut.firmwares)
            act(dut, buses[2])
        dut.advance_to(end)
    finally:
        for b in buses:
            b.shutdown()
    fw_state = [(fw.now, fw.tc, fw.position, fw.position16, fw.drive.state, fw.fault, list(fw.rrb),
                 list(fw.board.msrc), fw.board.watchdog_count, fw.board.watchdog_tripped,
                 fw.demand_applied) for fw in dut.firmwares]
    return log, list(dut.plant.state.x), dut.plant.state.t_s, fw_state, dut.slices_batched


def test_batched_rig_matches_tick_by_tick_through_events() -> None:
    """Frames mid-cycle, EMCY, faults (external shutdown, heartbeat lost), a stall, a watchdog trip,
    fault reset, NMT resets of one node and of both: the batched rig gives the per-tick rig's log
    byte for byte and its plant state bit for bit."""
    script = _script()
    end = 1008 + 240 * 44 + 1600
    ref = _run(False, script, end)
    got = _run(True, script, end)
    assert ref[4] == 0 and got[4] > 1600  # the batched run did batch, the reference did not
    log_ref, log_got = ref[0], got[0]
    assert isinstance(log_ref, list) and isinstance(log_got, list)
    assert len(log_ref) > 300
    ids = {cid for _, cid, _ in log_ref}
    assert {0x081, 0x082, 0x181, 0x182, 0x701, 0x702} <= ids  # EMCY, FEEDBACK, heartbeats
    emcy = [d for _, cid, d in log_ref if cid & 0x780 == 0x080 and cid != 0x080]
    assert len(emcy) >= 4
    assert DriveState.QUICK_STOP_ACTIVE in _states_seen
    assert log_got == log_ref
    assert got[1:4] == ref[1:4]


def _run_on_model(batched: bool, script: list[tuple[int, Action]], end: int) -> tuple[object, ...]:
    """The same script on the embedded bus model (``hil.embedded_bus``): bit-timed deliveries."""
    log: list[tuple[float, int, bytes]] = []
    bus = EmbeddedBus(log=lambda msg: log.append((msg.timestamp, msg.arbitration_id, bytes(msg.data))))
    try:
        dut = Rig(bus.axis_buses(), RigParams(), seed=5, batched=batched, bus_model=bus)
        for tick, act in sorted(script, key=lambda e: e[0]):
            dut.advance_to(tick)
            act(dut, bus.master_bus)
        dut.advance_to(end)
    finally:
        bus.shutdown()
    fw_state = [(fw.now, fw.tc, fw.position, fw.drive.state, fw.fault, list(fw.board.msrc),
                 fw.demand_applied, fw.rx_errors) for fw in dut.firmwares]
    return log, list(dut.plant.state.x), dut.plant.state.t_s, fw_state, dut.slices_batched


def test_batched_rig_matches_tick_by_tick_on_the_bus_model() -> None:
    """With the bus model a batch ends before the model's next delivery to an axis: the same
    events give the per-tick rig's log (bit-time stamps) byte for byte and the same plant state."""
    script = _script()
    end = 1008 + 240 * 44 + 1600
    ref = _run_on_model(False, script, end)
    got = _run_on_model(True, script, end)
    assert ref[4] == 0 and got[4] > 1600
    assert isinstance(ref[0], list) and len(ref[0]) > 300
    assert got[:4] == ref[:4]


def test_batched_rig_matches_on_a_moving_arm() -> None:
    """Only the steady state: two axes under voltage demand, no events after enabling."""
    script = [e for e in _script() if e[0] < 1008 + 240 * 10]
    end = 1008 + 240 * 12
    ref, got = _run(False, script, end), _run(True, script, end)
    assert got[4] > 0.9 * end
    assert got[:4] == ref[:4]
    assert abs(got[1][0]) > 1e-3  # type: ignore[index]  # the arm moved


def _session_log(tmp_path: object, batched: bool, monkeypatch: pytest.MonkeyPatch) -> bytes:
    path = f"{tmp_path}/{'b' if batched else 't'}.log"
    cfg = session.SessionConfig(seed=2, log_path=path)
    exp = ExperimentConfig(movements=(MOVEMENTS[0],))

    async def job(mst, rig):  # type: ignore[no-untyped-def]
        return await Experiment(mst, exp).run_all()

    rigs: list[Rig] = []

    def rig(*a, **k):  # type: ignore[no-untyped-def]
        rigs.append(Rig(*a, batched=batched, **k))
        return rigs[-1]

    monkeypatch.setattr(session, "Rig", rig)
    results = session.run_session(cfg, job)
    assert len(results) == 2
    assert (rigs[0].slices_batched > 0.9 * rigs[0].now) if batched else rigs[0].slices_batched == 0
    with open(path, "rb") as f:
        return f.read()


def test_lockstep_session_logs_identical_batched_or_not(tmp_path: object,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """Commissioning, homing, movement I with IJ and with FDC: the same CAN log either way."""
    a = _session_log(tmp_path, False, monkeypatch)
    b = _session_log(tmp_path, True, monkeypatch)
    assert len(a) > 10_000
    assert a == b


def test_segments_cut_after_the_tasks_that_change_outputs() -> None:
    """No segment holds a task that may change the outputs followed by one that reads the plant."""
    assert batch.SEGMENTS[0][0] == 0 and batch.SEGMENTS[-1][1] == len(SLICE_TABLE)
    for (_a, z), (a2, _) in zip(batch.SEGMENTS, batch.SEGMENTS[1:]):
        assert z == a2
    for a, z in batch.SEGMENTS:
        risky = False
        for s in range(a, z):
            group = set(SLICE_TABLE[s])
            assert not (risky and group & batch.READS_PLANT), (a, z, s)
            risky = risky or bool(group & batch.CHANGES_OUTPUTS)
    for group in SLICE_TABLE:  # Actuation leads its slice, as the inlined copy assumes
        assert "actuation" not in group or group[0] == "actuation"


def test_cached_configuration_follows_the_store() -> None:
    """The configuration the cycle's tasks cache is what the store holds, after every write."""
    dut = AxisFirmware(1)
    cfg = tasks.config(dut)
    assert cfg.demand_limit == int(dut.store.get(Ix.DEMAND_LIMIT))
    dut.store.set(Ix.DEMAND_LIMIT, 0, 1234)
    assert tasks.config(dut).demand_limit == 1234
    dut.store.sdo_write(Ix.ROT_OFFSET, 0, (321).to_bytes(2, "little"))
    assert tasks.config(dut).rot_offset == 321
    dut.store.reset()
    assert tasks.config(dut).demand_limit == int(dut.store.get(Ix.DEMAND_LIMIT)) != 1234


def test_smpv_table_is_table_5_2() -> None:
    """Every demand's eight SMPVs: base D >> 3 plus the residual pattern, clamped."""
    for d in range(-5, D_MAX + 6):
        c = min(max(d, 0), D_MAX)
        assert smpvs(d) == tuple((c >> 3) + p for p in PATTERN[c & 7])
