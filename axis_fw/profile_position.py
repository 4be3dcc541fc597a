"""Profile position of the generic profile (CiA 402 mode 1): a trapezoidal velocity profile
(0x6081 profile velocity, 0x6083 acceleration, 0x6084 deceleration) from the present reference to
the set-point, followed by the drive's own position loop (the IJ controller, Eq 5-4).

The handshake (CiA 402, "profile position mode"): a rising edge of controlword bit 4 (new
set-point) takes 0x607A (bit 6: relative to the last set-point's target); statusword bit 12 (set-
point acknowledge) then stays 1 until bit 4 is 0 again. With bit 5 (change set immediately) the
new profile starts at once; without it, a set-point taken while a profile runs waits in a buffer
of one and starts when the running one ends (a second one then is not acknowledged). Statusword
bit 10 (target reached): no profile runs and none waits.

Positions in counts, velocities in counts/s, accelerations in counts/s^2, time in s.
"""

from __future__ import annotations

import math


class Trapezoid:
    """Position along a trapezoidal (or, when too short to cruise, triangular) velocity profile
    from rest at ``start`` to rest at ``end``."""

    def __init__(self, start: float, end: float, velocity: float, acceleration: float,
                 deceleration: float) -> None:
        self.start = start
        self.end = end
        dist = abs(end - start)
        self.sign = 1.0 if end >= start else -1.0
        v = max(velocity, 1e-9)
        a, d = max(acceleration, 1e-9), max(deceleration, 1e-9)
        if v * v / (2 * a) + v * v / (2 * d) > dist:  # triangular: the peak velocity is lower
            v = math.sqrt(2 * dist * a * d / (a + d))
        self.v, self.a, self.d = v, a, d
        self.t_acc = v / a
        self.t_dec = v / d
        cruise = dist - v * v / (2 * a) - v * v / (2 * d)
        self.t_cruise = max(0.0, cruise / v) if v > 0 else 0.0
        self.duration_s = self.t_acc + self.t_cruise + self.t_dec

    def position(self, t_s: float) -> float:
        if t_s <= 0:
            return self.start
        if t_s >= self.duration_s:
            return self.end
        v, a, d = self.v, self.a, self.d
        if t_s < self.t_acc:
            s = 0.5 * a * t_s * t_s
        elif t_s < self.t_acc + self.t_cruise:
            s = 0.5 * v * self.t_acc + v * (t_s - self.t_acc)
        else:
            r = self.duration_s - t_s  # time left
            s = abs(self.end - self.start) - 0.5 * d * r * r
        return self.start + self.sign * s


class ProfilePosition:
    """The set-point handshake and the running profile."""

    def __init__(self, position: float = 0.0) -> None:
        self.reset(position)

    def reset(self, position: float) -> None:
        """Entering the mode or enabling: hold ``position``, nothing pending."""
        self.reference = position  #: present reference [counts]
        self.last_target = position  #: the target of the last set-point taken [counts]
        self.move: Trapezoid | None = None
        self.start_tick = 0
        self.pending: tuple[float, float, float, float] | None = None  #: (target, v, a, d)
        self.acknowledged = False  #: statusword bit 12

    @property
    def target_reached(self) -> bool:
        """Statusword bit 10."""
        return self.move is None and self.pending is None

    def new_setpoint(self, target: float, velocity: float, acceleration: float,
                     deceleration: float, immediate: bool, now: int) -> bool:
        """A rising edge of bit 4: True if the set-point was taken (acknowledged)."""
        if self.move is not None and not immediate:
            if self.pending is not None:
                return False
            self.pending = (target, velocity, acceleration, deceleration)
        else:
            self.pending = None
            self._start(target, velocity, acceleration, deceleration, now)
        self.last_target = target
        self.acknowledged = True
        return True

    def _start(self, target: float, v: float, a: float, d: float, now: int) -> None:
        self.move = Trapezoid(self.reference, target, v, a, d)
        self.start_tick = now

    def update(self, now: int, tick_hz: int) -> float:
        """The reference at tick ``now`` [counts]."""
        mv = self.move
        if mv is not None:
            t = (now - self.start_tick) / tick_hz
            self.reference = mv.position(t)
            if t >= mv.duration_s:
                self.move = None
                if self.pending is not None:
                    self._start(*self.pending, now)
                    self.pending = None
        return self.reference
