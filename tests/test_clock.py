"""The real-time clock paces the rig to the wall clock (faked here: tests never sleep)."""

from __future__ import annotations

import asyncio

import can
import pytest

import hil.clock
from hil.buses import fresh_virtual_channel
from hil.clock import RealTimeClock
from hil.rig import Rig
from master.rtstats import WorkMeter
from protocol.errors import ClockOverrunError
from protocol.timing import TICK_S


class FakeWall:
    def __init__(self) -> None:
        self.t = 0.0
        self.compute_cost = 0.0  # wall time each rig chunk "takes"

    def monotonic(self) -> float:
        return self.t

    async def sleep(self, dt: float) -> None:
        self.t += max(dt, 0.0)

    def sleep_sync(self, dt: float) -> None:
        self.t += max(dt, 0.0)

    def spin_until(self, t_s: float) -> None:
        self.t = max(self.t, t_s)


@pytest.fixture
def rig():  # type: ignore[no-untyped-def]
    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
    yield Rig(buses)
    for b in buses:
        b.shutdown()


def test_realtime_clock_sleeps_until_the_wall_catches_up(rig: Rig, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    wall = FakeWall()
    monkeypatch.setattr(hil.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(hil.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(hil.clock.time, "sleep", wall.sleep_sync)
    monkeypatch.setattr(hil.clock, "spin_until", wall.spin_until)
    clock = RealTimeClock(rig)
    asyncio.run(clock.sleep_until(0.05))
    assert clock.now() == pytest.approx(0.05, abs=1e-4)
    assert wall.t == pytest.approx(0.05, abs=1e-3)  # virtual time never ran ahead of the wall


def test_realtime_clock_raises_when_too_slow(rig: Rig, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    wall = FakeWall()
    monkeypatch.setattr(hil.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(hil.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(hil.clock.time, "sleep", wall.sleep_sync)
    monkeypatch.setattr(hil.clock, "spin_until", wall.spin_until)
    clock = RealTimeClock(rig, max_lag_s=0.01)
    original = rig.advance_to

    def slow(tick: int) -> None:
        original(tick)
        wall.t += 0.005  # every 1 ms chunk costs 5 ms of wall time

    monkeypatch.setattr(rig, "advance_to", slow)
    with pytest.raises(ClockOverrunError, match="too slow for real time"):
        asyncio.run(clock.sleep_until(0.1))


def test_realtime_clock_collects_garbage_in_its_idle_time(rig: Rig, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Within paced(), the collector runs only where the clock would sleep, and the wall clock
    starts after the collector's start-up collection."""
    import gc

    wall = FakeWall()
    monkeypatch.setattr(hil.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(hil.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(hil.clock.time, "sleep", wall.sleep_sync)
    monkeypatch.setattr(hil.clock, "spin_until", wall.spin_until)
    clock = RealTimeClock(rig)
    original = rig.advance_to

    def littering(tick: int) -> None:
        original(tick)
        for _ in range(300):  # reference cycles: only a collection frees them
            a: list[object] = []
            a.append(a)

    monkeypatch.setattr(rig, "advance_to", littering)
    wall.t = 7.0  # the wall clock moved on before the run started
    with clock.paced():
        assert not gc.isenabled()
        asyncio.run(clock.sleep_until(0.05))
    assert gc.isenabled()
    assert clock.gc.collections >= 10  # one per 1 ms chunk with garbage waiting
    assert clock.stats.missed_deadlines == 0 and clock.stats.max_lag_s == 0.0


def test_realtime_clock_starts_when_the_master_first_waits(rig: Rig, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Within paced(), the wall clock starts at the first sleep, not on entering: 5 ms spent
    between the two (the event loop's creation, the master's first step; faked here) are no
    lag and no missed deadline. Anchored on entering, the first chunk would end 5 ms behind,
    past the 0.67 ms deadline, with the CPU time of that start-up counted as the rig's work."""
    wall = FakeWall()
    monkeypatch.setattr(hil.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(hil.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(hil.clock.time, "sleep", wall.sleep_sync)
    monkeypatch.setattr(hil.clock, "spin_until", wall.spin_until)
    clock = RealTimeClock(rig)
    cpu = [0.0]  # the loop's CPU time [s], moved with the faked start-up
    clock.meter = WorkMeter(cpu_s=lambda: cpu[0])
    with clock.paced():
        wall.t += 0.005  # start-up work after entering, before the master first waits
        cpu[0] += 0.005
        asyncio.run(clock.sleep_until(0.01))
    assert clock.stats.missed_deadlines == 0 and clock.stats.max_lag_s == 0.0
    assert clock.now() == pytest.approx(0.01, abs=1e-4)


def test_a_collection_that_spends_the_slack_is_the_emulations_work(rig: Rig, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The collector runs in the clock's slack (``gc.idle``). One that takes 5 ms of CPU where
    1 ms was left makes the next chunks late; that is the emulation's own work, so those misses
    are ``missed_work`` and none the host's (counted from the instant before the collection,
    not from one after it as if the loop had slept on time)."""
    wall = FakeWall()
    monkeypatch.setattr(hil.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(hil.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(hil.clock.time, "sleep", wall.sleep_sync)
    monkeypatch.setattr(hil.clock, "spin_until", wall.spin_until)
    clock = RealTimeClock(rig)
    cpu = [0.0]
    clock.meter = WorkMeter(cpu_s=lambda: cpu[0])
    runs = []

    def collecting(slack_s: float) -> None:
        runs.append(slack_s)
        if len(runs) == 1:  # the first one is slow
            wall.t += 0.005
            cpu[0] += 0.005

    with clock.paced():
        monkeypatch.setattr(clock.gc, "idle", collecting)
        asyncio.run(clock.sleep_until(0.02))
    assert clock.stats.missed_deadlines > 0
    assert clock.stats.missed_work == clock.stats.missed_deadlines


def test_the_masters_wall_clock_is_not_on_time_after_spending_its_slack(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``master.clock.WallClock`` (a master facing an external rig): after a sleep it is on time
    from the instant it slept until (waking late is the host's), unless the collection in its
    slack overran the instant, which is its own work: then the meter still counts from before."""
    import master.clock

    wall = FakeWall()
    monkeypatch.setattr(master.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(master.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(master.clock.time, "sleep", wall.sleep_sync)
    clock = master.clock.WallClock()
    cpu = [0.0]
    clock.meter = WorkMeter(cpu_s=lambda: cpu[0])
    cost = [0.0]  # what the collection in the slack takes [s of wall and CPU time]

    def collecting(slack_s: float) -> None:
        wall.t += cost[0]
        cpu[0] += cost[0]

    with clock.paced():
        monkeypatch.setattr(clock.gc, "idle", collecting)
        asyncio.run(clock.sleep_until(0.010))  # a quick collection: on time at 10 ms
        assert clock.meter.overrun_s(0.010) == 0.0
        cost[0] = 0.005
        asyncio.run(clock.sleep_until(0.012))  # 5 ms of collection for a 2 ms wait: not on time
        assert clock.meter.overrun_s(0.012) == pytest.approx(0.005 - 0.002)


def test_realtime_clock_waits_hot_not_asleep(rig: Rig, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The clock waits for the wall clock on the CPU (``spin_until``), never asleep in the
    thread: after each 1 ms chunk up to the rig's present time, and is on time from there."""
    wall = FakeWall()
    slept: list[float] = []
    spun: list[float] = []

    def sleep_sync(dt: float) -> None:
        slept.append(dt)
        wall.sleep_sync(dt)

    def spin_until(t_s: float) -> None:
        spun.append(t_s)
        wall.spin_until(t_s)
    monkeypatch.setattr(hil.clock.time, "monotonic", wall.monotonic)
    monkeypatch.setattr(hil.clock.asyncio, "sleep", wall.sleep)
    monkeypatch.setattr(hil.clock.time, "sleep", sleep_sync)
    monkeypatch.setattr(hil.clock, "spin_until", spin_until)
    clock = RealTimeClock(rig)
    t0 = rig.now * TICK_S
    asyncio.run(clock.sleep_until(t0 + 0.005))
    assert slept == []
    # the wall clock started at 0 with the rig at t0: each chunk's slack until the rig's time
    assert spun == pytest.approx([0.001, 0.002, 0.003, 0.004, 0.005])
    assert wall.t == pytest.approx(0.005)
    assert clock.meter._due_s == pytest.approx(t0 + 0.005)
    assert clock.stats.missed_deadlines == 0


def test_spin_until_returns_once_the_wall_clock_is_there(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``spin_until`` reads the wall clock until it reaches the instant (a fake clock that moves
    0.1 ms a reading: 10 readings to 1 ms), and returns at once for an instant past."""
    readings = []

    def monotonic() -> float:
        readings.append(len(readings) * 1e-4)
        return readings[-1]
    monkeypatch.setattr(hil.clock.time, "monotonic", monotonic)
    hil.clock.spin_until(0.001 - 1e-9)
    assert len(readings) == 11
    readings.clear()
    hil.clock.spin_until(-1.0)
    assert len(readings) == 1
