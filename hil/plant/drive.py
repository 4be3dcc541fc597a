"""A simple axis drive for plant-only runs: commutated duties from demand counts.

Not the firmware (axis_fw does the real thing, with the sine table and the 16-bit resolver angle):
this drive commutates ideally from the exact rotor angle. It serves the plant tests, which check
the plant rather than the firmware, with the chapter 5 excitation (square waves, section 5.2).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hil.plant.motor import Motor

#: PWM hold intervals per 16-slice cycle (Actuation every two slices).
INTERVALS_PER_CYCLE: int = 8
#: One PWM hold interval [s]: two MSRC ticks at 24 kHz.
INTERVAL_S: float = 2.0 / 24000.0

_TWO_THIRDS_PI = 2.0 * math.pi / 3.0


def ideal_duties(motor: Motor, A_rad: float, u_counts: float, kappa: float) -> tuple[float, float, float]:
    """Phase duties [0..1] putting the field 90° electrical ahead of the rotor at ``A_rad`` with
    amplitude κ U (ideal commutation, hil/plant/motor.py: gives Eq 2-62)."""
    th = motor.theta_e(A_rad) + math.pi / 2
    a = kappa * u_counts / motor.Vs
    return (0.5 + a * math.sin(th), 0.5 + a * math.sin(th - _TWO_THIRDS_PI),
            0.5 + a * math.sin(th - 2 * _TWO_THIRDS_PI))


def square_wave(level_counts: float, freq_hz: float, phase: float = 0.0) -> Callable[[float], float]:
    """U(t) = ±level, a square wave of ``freq_hz`` (excitation type I, section 3.5.1 and 5.2)."""
    def u(t: float) -> float:
        return level_counts if math.sin(2 * math.pi * freq_hz * t + phase) >= 0.0 else -level_counts
    return u
