"""The compiled quiet slices (``axis_fw.quiet_cycle``, ``hil.quiet_run``) against the task table.

* One axis, one cycle, in every kind of state the compiled cycle models (profile position on a
  cycloid and at its end, cyclic voltage, disabled, commissioning on a ramp and at a window's
  start, demand clipping, the soft limit and Dangerflag, the following error counting up): the
  task table run tick by tick with the same four resolver readings leaves the same firmware state.
  A cycle that would fault on the following error is refused (the rig runs it tick by tick).
* The boundaries, each with the outcome counted by hand on the reference too (so that a change to
  the one implementation both paths share is caught): a demand at its limit and one past it, a
  position at a soft limit and one past it, at the danger margin and one past it, a following
  error at its window and one past it, a following error lasting exactly its timeout (quiet) and
  one tick more (refused: the fault), a drive in FAULT, the last cycle of a settling window and
  of the dwell limit (quiet), and the cycles that end them (refused).
* A lockstep session with and without quiet cycles: the same CAN log byte for byte, and most
  cycles ran compiled (the session tests of ``tests/test_fast_paths.py`` compare it with the rig
  ticking every slice).
"""

from __future__ import annotations

import random
from collections.abc import Callable

import numpy as np
import pytest

from axis_fw import quiet_cycle as qc
from axis_fw.calibration import Calibrator
from axis_fw.firmware import AxisFirmware
from axis_fw.local_control import Cycloid
from axis_fw.submodulation import SMPV_TABLE
from hil import session
from hil.rig import Rig
from master.experiment import Experiment, ExperimentConfig
from master.trajectories import MOVEMENTS
from protocol.cia402 import DriveState, Mode
from protocol.dictionary import Ix
from protocol.faults import FaultCode

Setup = Callable[[AxisFirmware], None]


def _firmware(setup: Setup, readings: list[int]) -> AxisFirmware:
    """An axis at slice 0 of a cycle, its resolver returning ``readings`` in turn."""
    fw = AxisFirmware(1)
    fw.store.set(Ix.PRODUCER_HEARTBEAT, 0, 0)  # no heartbeat due in the cycle
    fw.store.set(Ix.ROT_OFFSET, 0, 1234)
    fw.board.outputs_enabled = True
    fw.step(16 * 4)  # whole cycles: tc = 0
    fw.position = fw.position16 = 30000
    fw.rrb[:] = [30000] * 4
    setup(fw)
    fw.tx.clear()  # the boot-up message: a rig would have sent it
    it = iter(readings)
    fw.board.rdc = lambda: next(it)
    return fw


def _run_cycle(fi: np.ndarray, ff: np.ndarray, readings: list[int]) -> bool:
    """The 16 slices of a cycle, compiled, with the four readings; False where one refuses."""
    return bool(qc.run_cycles(fi, ff, np.array(readings, dtype=np.int64), qc.SINE_ARRAY, 1))


def _state(fw: AxisFirmware) -> tuple[object, ...]:
    mot, cal = fw.motion, fw.calibrator
    return (fw.now, fw.tc, fw.position, fw.position16, list(fw.rrb), fw.demand_request,
            fw.demand_applied, fw.limit_active, fw.demand_clipped, fw.dangerflag,
            fw.following_error, fw._following_since, fw._smb_front, fw._smb_back,
            list(fw.board.msrc), fw.board.watchdog_count, mot.target, mot.cycloid is None,
            mot.done, mot.ij.u_prev, mot.ij.e1, mot.ij.e2, fw._fixed_angle,
            (cal.step, cal.cycles, cal._window_sum, cal._window_ref) if cal else None,
            fw.drive.state, fw.fault, fw.tx)


def _enable(mode: Mode) -> Setup:
    def setup(fw: AxisFirmware) -> None:
        fw.drive.state = DriveState.OPERATION_ENABLED
        fw.drive.mode = mode
        fw.cyclic.last_accepted = fw.now
    return setup


def _profile(start: float, target: float, duration_s: float, ticks_in: int,
             **store: int) -> Setup:
    def setup(fw: AxisFirmware) -> None:
        _enable(Mode.PROFILE_POSITION)(fw)
        fw.motion.target = start
        fw.motion.cycloid = Cycloid(start, target, duration_s)
        fw.motion.start_tick = fw.now - ticks_in
        fw.motion.done = False
        fw.motion.ij.u_prev, fw.motion.ij.e1, fw.motion.ij.e2 = 900.0, 31.0, 27.5
        for key, value in store.items():
            index, sub = {"window": (Ix.FOLLOWING_WINDOW, 0), "limit": (Ix.DEMAND_LIMIT, 0),
                          "soft_max": (Ix.SOFT_LIMITS, 2),
                          "timeout_ms": (Ix.FOLLOWING_TIMEOUT, 0)}[key]
            fw.store.set(index, sub, value)
    return setup


def _cyclic(voltage: int) -> Setup:
    def setup(fw: AxisFirmware) -> None:
        _enable(Mode.CYCLIC_VOLTAGE)(fw)
        fw.cyclic.voltage = voltage
    return setup


def _calibrating(step: int, cycles: int) -> Setup:
    def setup(fw: AxisFirmware) -> None:
        _enable(Mode.COMMISSIONING)(fw)
        cal = fw.calibrator = Calibrator()
        cal.step, cal.cycles = step, cycles
        cal._window_ref, cal._window_sum = 29990, 1234.0
        fw._fixed_angle = 896
    return setup


def _following_for(elapsed_at_check: int) -> Setup:
    """Profile position whose following error (1 ms = 24 ticks allowed) will have lasted
    ``elapsed_at_check`` ticks at the cycle's check (slice 14, which sees ``now`` 15 ticks on)."""
    def setup(fw: AxisFirmware) -> None:
        _profile(30000.0, 60000.0, 0.2, 2000, window=50, timeout_ms=1)(fw)
        fw._following_since = fw.now + 15 - elapsed_at_check
    return setup


CASES: dict[str, Setup] = {
    "disabled": lambda fw: None,
    "profile, mid-cycloid": _profile(30000.0, 52000.0, 0.5, 4000),
    "profile, cycloid ends": _profile(30000.0, 52000.0, 0.5, 11990),
    "profile, cycloid not begun": _profile(30000.0, 40000.0, 0.5, -100),
    "profile, demand clipped": _profile(30000.0, 90000.0, 0.1, 1200, limit=3000),
    "profile, soft limit": _profile(30000.0, 30500.0, 0.1, 100, soft_max=29000),
    "profile, Dangerflag": _profile(30000.0, 30500.0, 0.1, 100, soft_max=20000),
    "profile, following error counts": _profile(30000.0, 60000.0, 0.2, 2000, window=50),
    "profile, following error lasts exactly its timeout": _following_for(24),
    "cyclic voltage": _cyclic(-7321),
    "cyclic voltage, reversed": _cyclic(15000),
    "commissioning, first angle": _calibrating(0, 17),
    "commissioning, ramp": _calibrating(1, 300),
    "commissioning, a window begins": _calibrating(2, 450),
    "commissioning, the last cycle of a window": _calibrating(1, 448),
    "commissioning, the last cycle before the dwell limit": _calibrating(1, 11998),
    "fault": lambda fw: setattr(fw.drive, "state", DriveState.FAULT),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_compiled_cycle_is_the_task_table(name: str) -> None:
    setup = CASES[name]
    rnd = random.Random(name)
    for _ in range(5):
        readings = [(30000 + rnd.randint(-400, 400)) & 0xFFFF for _ in range(4)]
        ref = _firmware(setup, readings)
        assert qc.quiet_limit(ref) >= ref.now, "the case is a quiet cycle"
        fw = _firmware(setup, readings)
        before = _state(ref)
        ref.step(16)
        fi, ff = qc.pack(fw)
        assert _run_cycle(fi, ff, readings)
        qc.unpack(fw, fi, ff)
        assert _state(fw) == _state(ref)
        assert _state(ref) != before


@pytest.mark.parametrize("setup", [_following_for(25), _following_for(60)],
                         ids=["one tick past", "long past"])
def test_a_cycle_that_faults_on_the_following_error_is_refused(setup: Setup) -> None:
    """The timeout runs out in this cycle (one tick past it: the boundary; or long ago): the task
    table faults, the compiled cycle declines. One tick less is a quiet case of ``CASES``."""
    readings = [30000] * 4
    ref = _firmware(setup, readings)
    ref.step(16)
    assert ref.fault is FaultCode.FOLLOWING_ERROR
    fw = _firmware(setup, readings)
    fi, ff = qc.pack(fw)
    assert not _run_cycle(fi, ff, readings)


def _store(**values: int) -> Setup:
    def setup(fw: AxisFirmware) -> None:
        for key, value in values.items():
            index, sub = {"limit": (Ix.DEMAND_LIMIT, 0), "soft_min": (Ix.SOFT_LIMITS, 1),
                          "soft_max": (Ix.SOFT_LIMITS, 2), "margin": (Ix.DANGER_MARGIN, 0),
                          "window": (Ix.FOLLOWING_WINDOW, 0)}[key]
            fw.store.set(index, sub, value)
    return setup


def _held(target: float, **store: int) -> Setup:
    """Profile position holding ``target`` (no cycloid): the following error is target - 30000."""
    def setup(fw: AxisFirmware) -> None:
        _enable(Mode.PROFILE_POSITION)(fw)
        fw.motion.target = target
        _store(**store)(fw)
    return setup


def _both(*setups: Setup) -> Setup:
    def setup(fw: AxisFirmware) -> None:
        for one in setups:
            one(fw)
    return setup


Boundary = tuple[Setup, Callable[[AxisFirmware], bool]]


def _clip(voltage: int, applied: int, clipped: bool) -> Boundary:
    """A cyclic demand against a demand limit of 3000: the demand applied, and whether clipped."""
    return (_both(_cyclic(voltage), _store(limit=3000)),
            lambda fw: fw.demand_applied == applied and fw.demand_clipped is clipped)


def _soft(voltage: int, held: bool, **limits: int) -> Boundary:
    """A cyclic demand at position 30000 against a soft limit: zeroed (held) or applied."""
    return (_both(_cyclic(voltage), _store(**limits)),
            lambda fw: fw.demand_applied == (0 if held else voltage) and fw.limit_active is held)


def _danger(danger: bool, **limits: int) -> Boundary:
    """Position 30000 against a soft limit with a danger margin of 100: Dangerflag or not."""
    return (_both(_cyclic(0), _store(margin=100, **limits)), lambda fw: fw.dangerflag is danger)


#: name: (setup, what the reference must show after the cycle) at position 30000 throughout (all
#: four readings 30000); each pair one step apart across a boundary of SPEC.md's limits.
BOUNDARIES: dict[str, Boundary] = {
    "demand at its limit": _clip(3000, 3000, False),
    "demand one past its limit": _clip(3001, 3000, True),
    "demand at minus its limit": _clip(-3000, -3000, False),
    "demand one past minus its limit": _clip(-3001, -3000, True),
    "at the upper soft limit": _soft(500, False, soft_max=30000),
    "one past the upper soft limit": _soft(500, True, soft_max=29999),
    "inward past the upper soft limit": _soft(-500, False, soft_max=29999),
    "at the lower soft limit": _soft(-500, False, soft_min=30000),
    "one past the lower soft limit": _soft(-500, True, soft_min=30001),
    "at the danger margin above": _danger(False, soft_max=29900),
    "one past the danger margin above": _danger(True, soft_max=29899),
    "at the danger margin below": _danger(False, soft_min=30100),
    "one past the danger margin below": _danger(True, soft_min=30101),
    "following error at its window": (_held(30050.0, window=50),
                                      lambda fw: fw.following_error == 50
                                      and fw._following_since == -1),
    "following error one past its window": (_held(29949.0, window=50),
                                            lambda fw: fw.following_error == -51
                                            and fw._following_since == fw.now - 1),
    "following error lasts exactly its timeout": (
        _following_for(24), lambda fw: fw.fault is FaultCode.NONE and fw._following_since >= 0),
}


@pytest.mark.parametrize("name", sorted(BOUNDARIES))
def test_boundaries_compiled_and_task_table(name: str) -> None:
    """Each boundary case is a quiet cycle; the task table run tick by tick shows the hand-counted
    outcome, and the compiled cycle leaves the same firmware state."""
    setup, outcome = BOUNDARIES[name]
    readings = [30000] * 4
    ref = _firmware(setup, readings)
    assert qc.quiet_limit(ref) >= ref.now, "the case is a quiet cycle"
    ref.step(16)
    assert outcome(ref)
    fw = _firmware(setup, readings)
    fi, ff = qc.pack(fw)
    assert _run_cycle(fi, ff, readings)
    qc.unpack(fw, fi, ff)
    assert _state(fw) == _state(ref)


def _refused_cases() -> dict[str, tuple[Setup, Callable[[AxisFirmware], bool]]]:
    from axis_fw.calibration import MAX_DWELL_CYCLES, SETTLE_WINDOW_CYCLES
    return {
        "a settling window ends": (_calibrating(1, SETTLE_WINDOW_CYCLES - 1),
                                   lambda fw: fw.calibrator is not None
                                   and fw.calibrator._prev_mean > -1e9),
        "the dwell limit": (_calibrating(1, MAX_DWELL_CYCLES - 1),
                            lambda fw: fw.fault is FaultCode.CALIBRATION_FAILED),
    }


@pytest.mark.parametrize("name", sorted(_refused_cases()))
def test_the_end_of_a_commissioning_window_is_refused(name: str) -> None:
    """The cycle that ends a settling window (its mean recorded) or reaches the dwell limit (the
    CALIBRATION_FAILED fault) is left to the task table; the cycle before it is a quiet case of
    ``CASES``."""
    setup, outcome = _refused_cases()[name]
    readings = [30000] * 4
    ref = _firmware(setup, readings)
    ref.step(16)
    assert outcome(ref)
    fw = _firmware(setup, readings)
    fi, ff = qc.pack(fw)
    assert not _run_cycle(fi, ff, readings)


def test_states_the_compiled_slices_do_not_model_are_not_quiet() -> None:
    fw = _firmware(lambda fw: None, [])
    fw.tx.append((0x181, b"\x00"))  # a frame to send: the tick loop sends it
    assert qc.quiet_limit(fw) == -1
    cases: list[Setup] = [
        lambda fw: setattr(fw, "dangerflag", True),
        lambda fw: setattr(fw.drive, "state", DriveState.QUICK_STOP_ACTIVE),
        lambda fw: fw.inject_stall(3),
    ]
    for setup in cases:
        assert qc.quiet_limit(_firmware(setup, [])) == -1


def test_frames_waiting_bound_the_quiet_slices_at_their_task() -> None:
    """A SYNC waits for GetData (slices 0 and 8), an NMT command for GetMode (slice 3), a FEEDBACK
    owed for SendData (slices 2 and 10): the quiet slices end before that task's slice."""
    cases: list[tuple[Setup, tuple[int, ...]]] = [
        (lambda fw: fw.mail.fast.append((fw.now, 0x080, b"\x01")), (0, 8)),
        (lambda fw: fw.mail.slow.append((fw.now, 0x000, b"\x01\x00")), (3,)),
        (lambda fw: setattr(fw, "_sync_pending", (1, 0)), (2, 10)),
    ]
    for setup, slices in cases:
        for tc in range(16):
            fw = _firmware(setup, [])
            fw.tc = tc
            last = qc.quiet_limit(fw)
            ran = [(tc + i) % 16 for i in range(last - fw.now)]  # the slices up to ``last``
            assert not set(ran) & set(slices)
            assert (tc + last - fw.now) % 16 in slices  # the next slice is the task's


def _first_tick(fw: AxisFirmware, happened: Callable[[AxisFirmware], bool]) -> int:
    while not happened(fw):
        fw.tick()
    return fw.now


def test_timers_bound_the_quiet_slices() -> None:
    """The next heartbeat (SendData) and the demand timeout (GetMode, three periods of 0x1006
    after the last DEMAND): the task table run tick by tick sends the heartbeat / faults after the
    last quiet tick, and less than a cycle after it."""
    def beat(fw: AxisFirmware) -> None:
        fw.store.set(Ix.PRODUCER_HEARTBEAT, 0, 100)
        fw.hb.next_due = fw.now + 100
    for setup, happened in ((beat, lambda fw: bool(fw.tx)),
                            (_cyclic(100), lambda fw: fw.fault is FaultCode.DEMAND_TIMEOUT)):
        fw = _firmware(setup, [])
        fw.board.rdc = lambda: 30000
        last = qc.quiet_limit(fw)
        assert last > fw.now
        tick = _first_tick(fw, happened)
        assert last < tick <= last + 16


@pytest.mark.parametrize("name", sorted(CASES))
def test_pack_then_unpack_changes_nothing_and_leaves_python_numbers(name: str) -> None:
    """The declared layout round-trips: packing a firmware and writing the arrays back unchanged
    leaves its state as it was, every value a python int, float, bool or None (no numpy scalar
    reaches a frame)."""
    fw = _firmware(CASES[name], [])
    before = _state(fw)
    fi, ff = qc.pack(fw)
    assert fi.shape == (qc.N_FI,) and ff.shape == (qc.N_FF,)
    qc.unpack(fw, fi, ff)
    assert _state(fw) == before

    def leaves(x: object) -> list[object]:
        if isinstance(x, (list, tuple)):
            return [y for v in x for y in leaves(v)]
        return [x]
    for value in leaves(_state(fw)[:-3]):
        assert value is None or type(value) in (int, float, bool), (name, value, type(value))


def test_smpv_codes_cover_the_buffers() -> None:
    """Every SMPV set the firmware writes has its 11-bit code (the buffers' compiled form)."""
    fw = AxisFirmware(1)
    fi, _ = qc.pack(fw)
    assert [SMPV_TABLE[c] for c in fi[qc.FRONT:qc.FRONT + 3]] == fw._smb_front


def _session(tmp_path: object, quiet: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[bytes, Rig]:
    path = f"{tmp_path}/{'q' if quiet else 'b'}.log"
    rigs: list[Rig] = []

    def rig(*a, **k):  # type: ignore[no-untyped-def]
        rigs.append(Rig(*a, **k))
        rigs[-1]._quiet = rigs[-1]._quiet and quiet
        return rigs[-1]

    monkeypatch.setattr(session, "Rig", rig)

    async def job(mst, rig):  # type: ignore[no-untyped-def]
        return await Experiment(mst, ExperimentConfig(movements=(MOVEMENTS[1],))).run_all()

    session.run_session(session.SessionConfig(seed=3, log_path=path), job)
    with open(path, "rb") as f:
        return f.read(), rigs[0]


def test_session_log_identical_with_or_without_quiet_cycles(tmp_path: object,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Commissioning, homing, movement II with IJ and FDC: byte-identical logs, and in the run with
    quiet cycles nearly all the slices ran compiled: a SYNC's cycle leaves Python after its
    SendData slice (``rig._BUSY_END``; 97.8 % compiled, 92.2 % when that cycle ran whole in
    Python)."""
    a, rig_a = _session(tmp_path, False, monkeypatch)
    b, rig_b = _session(tmp_path, True, monkeypatch)
    assert len(a) > 10_000 and a == b
    assert rig_a.quiet_slices == 0
    assert rig_b.quiet_slices > 0.95 * rig_b.now


def test_a_replaced_task_or_tick_is_not_compiled(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fault injection replaces a firmware's tick or a task (``hil.faults``, tests): such a
    firmware is left to the Python loop."""
    assert qc.runs_the_task_table(AxisFirmware(1))
    fw = AxisFirmware(1)
    fw.tick = lambda: None  # type: ignore[method-assign]
    assert not qc.runs_the_task_table(fw)
    monkeypatch.setattr("axis_fw.tasks.set_limits", lambda fw: None)
    assert not qc.runs_the_task_table(AxisFirmware(1))
