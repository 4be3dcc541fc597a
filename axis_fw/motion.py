"""What the Application task runs in each mode: profile position (the local IJ on its cycloid,
Eq 5-3 and Eq 5-4), the position hold of a controlled stop, and the cyclic voltage demand.

Positions are RDC counts (unwrapped), demands are voltage counts, times are MSRC ticks.
"""

from __future__ import annotations

from axis_fw.local_control import Cycloid, IjCoefficients, IjController, cycloid, ij_demand
from protocol.timing import TICK_HZ


def profile_step(on_cycloid: bool, start: float, delta: float, duration_s: float,
                 start_tick: int, now: int, target: float, position: int, b1: float, a1: float,
                 a2: float, a3: float, u_prev: float, e1: float,
                 e2: float) -> tuple[float, bool, int, float, float]:
    """One 1.5 kHz step of profile position at tick ``now``: the reference (the cycloid's, Eq 5-3,
    while one runs from ``start_tick``, else ``target`` held) [counts], whether the cycloid has
    ended, the IJ demand on the error (Eq 5-4, rounded to counts) and the controller's new E(k-1)
    and E(k-2). ``LocalMotion.update`` runs it, and the compiled quiet slices run it compiled
    (``axis_fw.quiet_cycle._application`` and ``refuses``)."""
    ended = False
    if on_cycloid:
        t_s = (now - start_tick) / TICK_HZ
        target = cycloid(start, delta, duration_s, t_s)
        ended = t_s >= duration_s
    e = target - position
    u = ij_demand(b1, a1, a2, a3, u_prev, e, e1, e2)
    return target, ended, int(round(u)), e, e1


class LocalMotion:
    """Profile position and position hold: a cycloid target followed by the IJ controller."""

    def __init__(self, coeffs: IjCoefficients) -> None:
        self.ij = IjController(coeffs)
        self.target: float = 0.0  #: present reference [counts]
        self.cycloid: Cycloid | None = None
        self.start_tick = 0
        #: a move waiting for its SYNC: (counter, target [counts], duration [ms])
        self.armed: tuple[int, int, int] | None = None
        self.done = True  #: the last move has ended (statusword bit 10)

    def hold(self, position: float, coeffs: IjCoefficients) -> None:
        """Stop here: hold ``position`` from now on, with a fresh controller."""
        self.ij = IjController(coeffs)
        self.target = position
        self.cycloid = None
        self.armed = None
        self.done = True

    def request(self, target: int, duration_ms: int, start_counter: int, now: int) -> None:
        """A new move: at once (start counter 0) or when the SYNC with that counter arrives."""
        if start_counter == 0:
            self.start(target, duration_ms, now)
        else:
            self.armed = (start_counter, target, duration_ms)
            self.done = False

    def on_sync(self, counter: int, tick: int) -> None:
        armed = self.armed
        if armed is not None and armed[0] == counter:
            self.start(armed[1], armed[2], tick)

    def start(self, target: int, duration_ms: int, tick: int) -> None:
        self.armed = None
        self.cycloid = Cycloid(self.target, float(target), duration_ms / 1000.0)
        self.start_tick = tick
        self.done = False

    def update(self, now: int, position: int) -> int:
        """One 1.5 kHz step (:func:`profile_step`): advance the reference, return the IJ demand
        [counts]."""
        cyc = self.cycloid
        ij = self.ij
        c = ij.coeffs
        if cyc is None:
            self.target, _, u, ij.e1, ij.e2 = profile_step(
                False, 0.0, 0.0, 0.0, 0, now, self.target, position, c.b1, c.a1, c.a2, c.a3,
                ij.u_prev, ij.e1, ij.e2)
            return u
        self.target, ended, u, ij.e1, ij.e2 = profile_step(
            True, cyc.start, cyc.delta, cyc.duration_s, self.start_tick, now, self.target,
            position, c.b1, c.a1, c.a2, c.a3, ij.u_prev, ij.e1, ij.e2)
        if ended:
            self.cycloid = None
            self.done = True
        return u


class CyclicDemand:
    """Mode -1: the master's DEMAND, accepted only for the SYNC the last FEEDBACK answered.

    Between two SYNCs the axis applies the last DEMAND it accepted; when none came in a period (the
    frame was lost, or refused as stale) it holds the one before. The FEEDBACK that answers a SYNC
    tells the master so for the last two periods (0x2011 bits DEMAND_HELD and DEMAND_HELD_BEFORE),
    so that one lost FEEDBACK or SYNC does not hide it. A period is the span between two SYNCs;
    when SYNCs were lost (the counter skipped), the last period is the 0x1006 period before this
    SYNC and the one before is the rest of the span (the master sent its DEMANDs of those periods
    with the counter of the last SYNC answered, so only their arrival tells them apart).

    Before the first DEMAND accepted in the mode nothing is held (the 0 V of entering the mode is
    no master's demand); a SYNC repeated with the same counter (a duplicate) is the same period."""

    def __init__(self) -> None:
        self.sync_counter = -1  #: counter of the last SYNC processed
        self.voltage = 0  #: the demand in force [counts]
        self.last_accepted = 0  #: tick of the last accepted DEMAND (or of entering the mode)
        self.followed = False  #: a DEMAND was accepted since the last SYNC (statusword bit 12)
        self.stale = 0  #: DEMANDs refused for a counter that is not the last SYNC's
        self.held = False  #: no DEMAND was accepted in the last period (0x2011 bit 4)
        self.held_before = False  #: nor in the one before it (0x2011 bit 5)
        self._accepted: list[int] = []  #: ticks of the DEMANDs accepted since the last SYNC
        self._engaged = False  #: a DEMAND was accepted before the last SYNC: there is one to hold

    def restart(self, now: int) -> None:
        self.voltage = 0
        self.last_accepted = now
        self.followed = False
        self.held = self.held_before = self._engaged = False
        self._accepted = []

    def on_sync(self, counter: int, now: int = 0, period_ticks: int = 0, overflow: int = 240) -> None:
        """A SYNC with ``counter`` at tick ``now``; ``period_ticks`` is 0x1006, ``overflow`` 0x1019."""
        if counter != self.sync_counter:
            gap = (counter - self.sync_counter) % overflow if self.sync_counter > 0 else 1
            acc = self._accepted
            if gap <= 1:
                self.held_before = self.held
                self.held = self._engaged and not acc
            else:  # SYNCs lost in between: split the span one period before this SYNC
                split = now - period_ticks
                early = any(t < split for t in acc)
                self.held_before = self._engaged and not early
                self.held = (self._engaged or early) and not any(t >= split for t in acc)
            self._engaged = self._engaged or bool(acc)
            self._accepted = []
        self.sync_counter = counter
        self.followed = False

    def on_demand(self, counter: int, voltage: int, now: int) -> bool:
        if counter != self.sync_counter:
            self.stale += 1
            return False
        self.voltage = voltage
        self.last_accepted = now
        self.followed = True
        self._accepted.append(now)
        return True

    def timed_out(self, now: int, period_ticks: int) -> bool:
        """No accepted DEMAND for more than three cycle periods (0x1006)."""
        return now - self.last_accepted > 3 * period_ticks
