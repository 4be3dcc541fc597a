"""Real-time measurements, kept by both sides of a real-time run (master and rig).

All times are protocol time: wall time multiplied by the run's time scale (``--time-scale``),
so that they compare with the protocol's own (the 1 ms feedback window, the 0.42 ms answer of an
axis) whatever the scale; at scale 1 they are wall time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0..100, nearest rank) of ``values``; NaN when there are none."""
    if not values:
        return math.nan
    s = sorted(values)
    k = max(0, min(len(s) - 1, int(math.ceil(q / 100.0 * len(s))) - 1))
    return s[k]


@dataclass
class RtStats:
    """What a real-time run measured. Lists hold seconds of protocol time."""

    #: deadlines missed (master: a SYNC sent later than the feedback window after its grid
    #: instant, or a FEEDBACK missing at the end of the window; rig: a FEEDBACK sent later than
    #: the feedback window after its SYNC arrived; embedded rig: a chunk ending more than one
    #: task-table cycle behind the wall clock)
    missed_deadlines: int = 0
    #: of those, the ones the host made (the process woken late, or preempted while it worked;
    #: a FEEDBACK missing because the other process was late): with the host punctual, the
    #: process's own work would have met the deadline (:class:`WorkMeter`)
    missed_host: int = 0
    #: of those, the ones the emulation's own work made: its loop's CPU time alone overran the
    #: budget
    missed_work: int = 0
    latency_s: list[float] = field(default_factory=list)  #: SYNC to FEEDBACK, per FEEDBACK
    jitter_s: list[float] = field(default_factory=list)  #: SYNC period minus nominal, per period
    lag_s: list[float] = field(default_factory=list)  #: behind the wall clock, per wake-up
    max_lag_s: float = 0.0  #: worst lag behind the wall clock

    def miss(self, work: bool) -> None:
        """One missed deadline: the emulation's own work (``work``), else the host's."""
        self.missed_deadlines += 1
        if work:
            self.missed_work += 1
        else:
            self.missed_host += 1

    def lag(self, lag_s: float) -> None:
        self.lag_s.append(lag_s)
        if lag_s > self.max_lag_s:
            self.max_lag_s = lag_s

    def summary(self, prefix: str = "rt_") -> dict[str, float | int | None]:
        """The ``--json`` keys: counts, and p50/p99/max in milliseconds (None: nothing measured)."""
        out: dict[str, float | int | None] = {f"{prefix}missed_deadlines": self.missed_deadlines,
                                              f"{prefix}missed_host": self.missed_host,
                                              f"{prefix}missed_work": self.missed_work}
        for name, vals in (("latency", self.latency_s), ("jitter", [abs(j) for j in self.jitter_s]),
                           ("lag", self.lag_s)):
            out[f"{prefix}{name}_count"] = len(vals)
            for q in (50, 99):
                out[f"{prefix}{name}_p{q}_ms"] = _ms(percentile(vals, q))
            out[f"{prefix}{name}_max_ms"] = _ms(max(vals) if vals else math.nan)
        return out

    def describe(self, who: str) -> str:
        """One line for the console."""
        s = {k: ("-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v))
             for k, v in self.summary("").items()}
        return (f"{who}: {s['missed_deadlines']} missed deadlines ({s['missed_host']} the host's, "
                f"{s['missed_work']} the emulation's own work); SYNC-to-FEEDBACK latency p50 "
                f"{s['latency_p50_ms']} p99 {s['latency_p99_ms']} max {s['latency_max_ms']} ms "
                f"(n={s['latency_count']}); period jitter p99 {s['jitter_p99_ms']} max "
                f"{s['jitter_max_ms']} ms; lag behind the wall clock p99 {s['lag_p99_ms']} max "
                f"{s['lag_max_ms']} ms")


def _ms(v: float) -> float | None:
    return round(v * 1000.0, 4) if math.isfinite(v) else None


def loop_cpu_s() -> float:
    """The CPU time of the calling thread [s]: a paced loop's own work (:class:`WorkMeter`)."""
    return time.thread_time()


class WorkMeter:
    """Tells whose a missed deadline is: the host's or the emulation's own work.

    A paced loop is on time whenever it sleeps until an instant (``on_time(due_s)``: it may wake
    late, which is the host's doing). From then on its lag behind a later deadline at ``t_s`` is
    the host's part (waking late, and any time the process was preempted while it worked) plus
    its own: the CPU time it spent since in excess of the clock time from ``due_s`` to ``t_s``.
    :meth:`overrun_s` is that own part: a miss whose own part alone exceeds the deadline's
    allowance would have happened on a punctual host (``rt_missed_work``); any other miss is the
    host's (``rt_missed_host``). Clock seconds are protocol seconds: CPU seconds count ``scale``
    times (``--time-scale``).

    The CPU time is the loop's thread's (:func:`loop_cpu_s`), not the process's
    (``time.process_time``, which sums all its threads): another thread's work (a rig served in
    the background by ``hil.serve``, a ``can.Notifier``'s thread, a test tool in the same
    process, ``hil rig``'s control server) runs beside the loop, on the other core or while the
    loop waits for the interpreter lock; to the loop that is time taken from it, as by a
    preemption, not work of its own. A meter is used from the loop's thread only (``on_time`` and
    ``overrun_s``): one thread's CPU times do not compare with another's."""

    def __init__(self, scale: float = 1.0, cpu_s: Callable[[], float] = loop_cpu_s) -> None:
        self.scale = scale
        self._cpu = cpu_s  #: the loop's thread's CPU time [s]
        self._due_s = 0.0  #: the last instant the loop slept until [clock s]
        self._cpu_s = cpu_s()  #: the CPU time when it woke from it [s]

    def on_time(self, due_s: float) -> None:
        """The loop has slept until ``due_s`` [clock s] and runs again now."""
        self._due_s = due_s
        self._cpu_s = self._cpu()

    def overrun_s(self, t_s: float) -> float:
        """The own part of the lag at ``t_s`` [clock s]: CPU time since the last on-time instant
        beyond the clock time from it to ``t_s`` (negative: the work alone was early)."""
        return (self._cpu() - self._cpu_s) * self.scale - (t_s - self._due_s)

