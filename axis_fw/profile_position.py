"""Profile position of the generic profile (CiA 402 mode 1): a trapezoidal velocity profile
(0x6081 profile velocity, 0x6083 acceleration, 0x6084 deceleration) from the present reference to
the set-point, followed by the drive's own position loop (the IJ controller, Eq 5-4).

The handshake (CiA 402, "profile position mode"): a rising edge of controlword bit 4 (new
set-point) takes 0x607A (bit 6: relative to the last set-point's target); statusword bit 12 (set-
point acknowledge) then stays 1 until bit 4 is 0 again. With bit 5 (change set immediately) the
new profile starts at once; without it, a set-point taken while a profile runs waits in a buffer
of one and starts when the running one ends (a second one then is not acknowledged). A profile
starts from the present reference at its present velocity, so a set-point changed at once does not
stop the axis first. Statusword bit 10 (target reached): no profile runs and none waits.

Positions in counts, velocities in counts/s, accelerations in counts/s^2, time in s.
"""

from __future__ import annotations

import math


class Trapezoid:
    """Position along a trapezoidal (or, when too short to cruise, triangular) velocity profile
    from ``start`` moving at ``v0`` [counts/s] to rest at ``end``: phases of constant
    acceleration. Moving away from the target, or too fast to stop before it, the profile first
    brakes to rest (at ``deceleration``) and goes on from there; faster than ``velocity`` it
    first slows to it."""

    def __init__(self, start: float, end: float, velocity: float, acceleration: float,
                 deceleration: float, v0: float = 0.0) -> None:
        self.start = start
        self.end = end
        self.v0 = v0
        vmax = max(velocity, 1e-9)
        a, d = max(acceleration, 1e-9), max(deceleration, 1e-9)
        #: (duration [s], acceleration [counts/s^2]) in order
        self.phases: list[tuple[float, float]] = []
        pos, v = start, v0
        s = 1.0 if end >= start else -1.0
        u = v * s  # velocity towards the target
        if u < 0 or u * u / (2 * d) > abs(end - start):  # away from it, or cannot stop before it
            t = abs(v) / d
            acc = -d if v > 0 else d
            self.phases.append((t, acc))
            pos += v * t + 0.5 * acc * t * t
            v = 0.0
            s = 1.0 if end >= pos else -1.0
            u = 0.0
        dist = abs(end - pos)
        if u > vmax:  # slow to the profile velocity first
            vp = vmax
            first = ((u - vmax) / d, -d * s)
            d_first = (u * u - vmax * vmax) / (2 * d)
        else:
            vp = min(vmax, math.sqrt(max(0.0, (dist + u * u / (2 * a)) * 2 * a * d / (a + d))))
            first = ((vp - u) / a, a * s)
            d_first = (vp * vp - u * u) / (2 * a)
        cruise = max(0.0, dist - d_first - vp * vp / (2 * d))
        self.phases += [first, (cruise / vp if vp > 0 else 0.0, 0.0), (vp / d, -d * s)]
        self.duration_s = sum(t for t, _ in self.phases)

    def state(self, t_s: float) -> tuple[float, float]:
        """(position [counts], velocity [counts/s]) at ``t_s`` after the start."""
        if t_s >= self.duration_s:
            return self.end, 0.0
        pos, v = self.start, self.v0
        left = max(0.0, t_s)
        for dt, acc in self.phases:
            h = min(dt, left)
            pos += v * h + 0.5 * acc * h * h
            v += acc * h
            left -= h
            if left <= 0:
                break
        return pos, v

    def position(self, t_s: float) -> float:
        return self.state(t_s)[0]


class ProfilePosition:
    """The set-point handshake and the running profile."""

    def __init__(self, position: float = 0.0) -> None:
        self.reset(position)

    def reset(self, position: float) -> None:
        """Entering the mode or enabling: hold ``position``, nothing pending."""
        self.reference = position  #: present reference [counts]
        self.last_target = position  #: the target of the last set-point taken [counts]
        self.move: Trapezoid | None = None
        self.velocity = 0.0  #: of the reference [counts/s]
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
        """A new profile from the present reference and its velocity (bit 5: no stop between)."""
        self.move = Trapezoid(self.reference, target, v, a, d, self.velocity)
        self.start_tick = now

    def update(self, now: int, tick_hz: int) -> float:
        """The reference at tick ``now`` [counts]."""
        mv = self.move
        if mv is not None:
            t = (now - self.start_tick) / tick_hz
            self.reference, self.velocity = mv.state(t)
            if t >= mv.duration_s:
                self.move = None
                if self.pending is not None:
                    self._start(*self.pending, now)
                    self.pending = None
        return self.reference
