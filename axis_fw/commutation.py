"""Field angle and three-phase voltage demands (thesis 5.1.2, Eq 5-1, appendix B).

Angles are 16-bit (65536 per turn). The field angle follows the 5.1.2 algorithm: subtract RotOffset
from the rotor position and multiply by the number of pole pairs (6, errata 5), modulo one turn.
In integer arithmetic that is ``(6 * (position - RotOffset)) mod 65536``.

With a correct RotOffset the field angle is 90 deg electrical ahead of the rotor's balance point, so
phase voltages ``V_x = V_d sin(theta_f - x * 120 deg)`` (Eq 5-1 with delta = -120 deg) put the field
90 deg ahead of the rotor for a positive demand; a negative demand flips all three phases, which is
the field 90 deg behind.

Voltage path: the signed 16-bit demand is truncated to 11 bits (``>> 5``: -1024..1023), multiplied
by the Q15 sine and offset to 1024 (0 V), giving an 11-bit offset-binary phase demand per phase.
A demand of 32768 counts would therefore be a phase amplitude of half the supply.
"""

from __future__ import annotations

from collections.abc import Sequence

from axis_fw.sine_table import TABLE, sine16
from axis_fw.submodulation import D_MAX, D_ZERO

#: Pole pairs of the RBE 03006 (12 poles; errata 5).
POLE_PAIRS: int = 6
#: 120 and 240 deg in 16-bit angle units.
DEG120: int = 21845
DEG240: int = 43691
#: 90 deg in 16-bit angle units.
DEG90: int = 16384
#: One electrical period in RDC counts (65536 / 6).
ELECTRICAL_PERIOD_COUNTS: float = 65536 / POLE_PAIRS


def field_angle(position16: int, rot_offset: int, pole_pairs: int = POLE_PAIRS) -> int:
    """16-bit field angle from a 16-bit rotor position (5.1.2 algorithm)."""
    return (pole_pairs * (position16 - rot_offset)) & 0xFFFF


def phase_demands(demand: int, angle16: int,
                  table: Sequence[int] = TABLE) -> tuple[int, int, int]:
    """Three 11-bit offset-binary phase demands for a signed demand at field angle ``angle16``
    (``table``: the sine ROM, ``sine_table.TABLE`` or the same as an array)."""
    amp11 = demand >> 5
    da = D_ZERO + ((amp11 * sine16(angle16, table)) >> 15)
    db = D_ZERO + ((amp11 * sine16(angle16 - DEG120, table)) >> 15)
    dc = D_ZERO + ((amp11 * sine16(angle16 - DEG240, table)) >> 15)
    return (clamp_code(da), clamp_code(db), clamp_code(dc))


def clamp_code(d: int) -> int:
    """An 11-bit phase demand within 0..D_MAX (the SMPVs of ``D_MAX`` still fit 8 bits)."""
    return 0 if d < 0 else (D_MAX if d > D_MAX else d)


def offset_from_equilibrium(position16: float, applied_angle16: int,
                            pole_pairs: int = POLE_PAIRS) -> float:
    """RotOffset candidate [counts, 0 <= r < one electrical period] from one field equilibrium.

    Appendix B: with phases driven at a fixed field angle A_f the rotor settles where the field angle
    reads A_f + 90 deg; RotOffset = reading - R[A_f + 90 deg], reduced modulo R[360 deg electrical].
    """
    r = position16 - (applied_angle16 + DEG90) / pole_pairs
    period = 65536 / pole_pairs
    return r % period
