"""Real-time misses classified (``master.rtstats``): each missed deadline is the host's (the
process woken late or preempted) or the emulation's own work (its CPU time alone over the
budget), and the two counts add up to the misses in ``--json``. The CPU clock is a fake one the
test advances by hand, so the verdicts are exact."""

from __future__ import annotations

from master.rtstats import RtStats, WorkMeter


class FakeCpu:
    """A process CPU clock [s] the test moves."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_a_late_wake_up_is_the_hosts_an_overrun_is_the_works() -> None:
    """On time at 1.000 s with a 0.667 ms budget to 1.001 s: waking 5 ms late and working 0.2 ms
    of CPU leaves 0.8 ms of work less than the clock time, the host's miss; 6 ms of CPU since
    1.000 s is 5 ms over: the work's. A time scale of 0.1 counts CPU seconds a tenth."""
    cpu = FakeCpu()
    meter = WorkMeter(cpu_s=cpu)
    meter.on_time(1.000)  # woke (late, by however much: no CPU was used meanwhile)
    cpu.t += 0.0002
    assert abs(meter.overrun_s(1.001) - (0.0002 - 0.001)) < 1e-12
    assert meter.overrun_s(1.001) < 0.000667  # the host's
    cpu.t += 0.0058
    assert abs(meter.overrun_s(1.001) - 0.005) < 1e-12  # 6 ms of CPU for 1 ms of clock
    assert meter.overrun_s(1.001) > 0.000667  # the work's
    meter.on_time(2.0)  # slept again: a fresh start
    assert meter.overrun_s(2.0) == 0.0
    slow = WorkMeter(scale=0.1, cpu_s=cpu)
    slow.on_time(0.0)
    cpu.t += 0.006
    assert abs(slow.overrun_s(0.001) - (0.0006 - 0.001)) < 1e-12


def test_misses_add_up_and_reach_the_json_keys() -> None:
    """``miss`` counts each miss once, in ``rt_missed_deadlines`` and in one of its two causes."""
    rt = RtStats()
    for work in (False, True, False, False):
        rt.miss(work)
    doc = rt.summary("rt_")
    assert (doc["rt_missed_deadlines"], doc["rt_missed_host"], doc["rt_missed_work"]) == (4, 3, 1)
    assert "3 the host's, 1 the emulation's own work" in rt.describe("master")


def _burn(cpu_s: float) -> None:
    """Spend ``cpu_s`` [s] of this thread's CPU time (its own clock, not the wall's)."""
    import time

    t0 = time.thread_time()
    while time.thread_time() - t0 < cpu_s:
        pass


def test_cpu_of_another_thread_is_not_the_loops_work() -> None:
    """The meter's own part is the loop's thread's CPU time: 50 ms burnt by another thread of
    the process while the loop waits for it (``join``: no CPU) adds nothing to it (with the
    process's CPU time it would be 50 ms over, a work miss); 50 ms burnt by the loop itself add
    at least 50 ms. The clock is not advanced (``overrun_s`` at the on-time instant), so the
    own part is the CPU time alone."""
    import threading

    meter = WorkMeter()  # the real CPU clock
    meter.on_time(5.0)
    other = threading.Thread(target=_burn, args=(0.05,))
    other.start()
    other.join()
    assert meter.overrun_s(5.0) < 0.01
    _burn(0.05)
    assert meter.overrun_s(5.0) >= 0.05
