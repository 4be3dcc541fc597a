"""The plant's equations, each written once, and the one RK4 kernel that integrates them.

Every function here is a plain Python function of floats (and of the constants ``k`` of
``Plant._init_fast``, by index). Python calls it as it is (``Plant._deriv``, ``Rig._check_stops``,
the kernels with ``Plant(jit=False)``); numba compiles the very same function into the compiled
callers, inlined (``protocol.compiled.jitable_inline``: :data:`STATIC_JIT`, :data:`INDUCTIVE_JIT`,
``hil.quiet_run``). There is no second body anywhere, so a change here changes every path.
The kernel and everything it inlines live in this one file because numba's on-disk cache of a
compiled function is invalidated only by a change to the function's own file.

* **Motor** (hil/plant/motor.py describes the per-phase model). Under constant phase voltages v_k
  over an interval (:func:`drive`, star point floating), with c_k = cos(θe − φ_k), the three phases
  reduce to their Clarke sums Vα = Σ v_k cos φ_k, Vβ = Σ v_k sin φ_k:

  - static (no inductance, i_k = (v_k − ke Ȧ c_k)/R), :func:`static_motor`:
    T = Y − (3/2)(kt ke/R) Ȧ, Y = (kt/R)(Vα cos θe + Vβ sin θe); P_in = Σv²/R − (ke/kt) Ȧ Y,
    P_cu = Σv²/R − 2 (ke/kt) Ȧ Y + (3/2)(ke²/R) Ȧ² (:func:`static_ledger`). With ideal
    commutation T = Ch U − bh Ȧ, Eq 2-62.
  - with inductance, the currents carried as iα = Σ i_k cos φ_k, iβ = Σ i_k sin φ_k,
    :func:`inductive_motor`: L diα/dt = Vα − R iα − (3/2) ke Ȧ cos θe (β with sin),
    T = kt (iα cos θe + iβ sin θe); P_in = (2/3)(Vα iα + Vβ iβ), P_cu = (2/3) R (iα² + iβ²).
    The electrical pole R/L is far inside RK4's stability region at the 83 µs PWM interval.
  - power stage off: no torque and no power; the currents decay with time constant 0.1 ms, as
    one factor ``foff`` per interval (``Plant._foff``).
* **Arm**, Eq 2-53 in actuator angles with the rotor inertias (errata 1: Eq 2-65 after dividing by
  Ch), :func:`arm_rates`: mass matrix [[P1+Jr1, P2 C], [P2 C, P3+Jr2]], Coriolis ±P2 S Ȧ², viscous
  friction P4, P5 (errata 4), smoothed Coulomb friction (:func:`coulomb`, as built; not in Eq 2-53)
  and the hard stops (:func:`stop_engaged`, :func:`stop_torque`).
* **RK4**, classical, over ``n`` constant-duty intervals (:func:`rk4`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, MutableSequence, Sequence
from typing import Any, TypeVar

from protocol.compiled import jitable_inline, njit

F = TypeVar("F", bound=Callable[..., Any])

cos = math.cos
sin = math.sin
tanh = math.tanh
_R3 = math.sqrt(3.0) / 2.0

#: Values per interval in ``seq1`` and ``seq2``: one motor's three phase duties [0..1].
SEQ_STRIDE: int = 3
#: Duties that mean "power stage off" in a sequence (a negative first duty).
OFF: tuple[float, float, float] = (-1.0, 0.0, 0.0)


#: ``fn`` itself for Python callers; compiled and inlined into compiled callers (the project's one
#: way: ``protocol.compiled.jitable_inline``).
shared = jitable_inline


# ---------------------------------------------------------------------------------- hard stops
@shared
def stop_engaged(A1_rad: float, q2_rad: float, lo1_rad: float, hi1_rad: float, loq_rad: float,
                 hiq_rad: float) -> bool:
    """Whether a hard stop is in contact: the shoulder angle A1 or the elbow's relative angle
    q2 = A2 − A1 strictly past its stop (exactly at a stop angle is not a contact)."""
    return A1_rad < lo1_rad or A1_rad > hi1_rad or q2_rad < loq_rad or q2_rad > hiq_rad


@shared
def contact_begins(inside: bool, was_inside: bool) -> bool:
    """Whether a check of :func:`stop_engaged` counts a new hard-stop contact: when one begins,
    not at every check while it lasts."""
    return inside and not was_inside


@shared
def stop_torque(q_rad: float, w_rad_s: float, lo_rad: float, hi_rad: float, ks: float,
                cs: float) -> float:
    """Generalised torque [N m] of one hard stop on the angle ``q``: a stiff spring ``ks`` [N m/rad]
    past the stop, and a damper ``cs`` [N m s/rad] that acts only while moving further in."""
    if q_rad < lo_rad:
        return -ks * (q_rad - lo_rad) - cs * min(w_rad_s, 0.0)
    if q_rad > hi_rad:
        return -ks * (q_rad - hi_rad) - cs * max(w_rad_s, 0.0)
    return 0.0


# ---------------------------------------------------------------------------------- arm
@shared
def coulomb(w_rad_s: float, Tc_Nm: float, iw0_s_rad: float) -> float:
    """Smoothed Coulomb friction Tc tanh(Ȧ / w0) [N m] (``iw0`` = 1/w0)."""
    return Tc_Nm * tanh(w_rad_s * iw0_s_rad)


@shared
def arm_rates(a1: float, a2: float, w1: float, w2: float, T1: float, T2: float, k: Any,
              coul: bool) -> tuple[float, float, float, float]:
    """Eq 2-53 for motor torques T1, T2 [N m] at actuator angles a1, a2 [rad] and rates w1, w2
    [rad/s]: (Ä1, Ä2 [rad/s²], friction power [W], power into the hard stops [W]).

        [P1+Jr1   P2 C ] [Ä1]   [T1 - P4 Ȧ1 + P2 S Ȧ2² - Tc1(Ȧ1) + stops]
        [P2 C   P3+Jr2 ] [Ä2] = [T2 - P5 Ȧ2 - P2 S Ȧ1² - Tc2(Ȧ2) + stops],  C, S of A2 - A1

    A generalised stop force tq on q2 = A2 - A1 acts as -tq on A1 and +tq on A2 (virtual work)."""
    P2 = k[6]
    P4 = k[7]
    P5 = k[8]
    d = a2 - a1
    C = cos(d)
    S = sin(d)
    r1 = T1 - P4 * w1 + P2 * S * w2 * w2
    r2 = T2 - P5 * w2 - P2 * S * w1 * w1
    fr = P4 * w1 * w1 + P5 * w2 * w2
    if coul:
        f1 = coulomb(w1, k[15], k[17])
        f2 = coulomb(w2, k[16], k[17])
        r1 -= f1
        r2 -= f2
        fr += f1 * w1 + f2 * w2
    sp = 0.0
    if stop_engaged(a1, d, k[9], k[10], k[11], k[12]):
        t1 = stop_torque(a1, w1, k[9], k[10], k[13], k[14])
        tq = stop_torque(d, w2 - w1, k[11], k[12], k[13], k[14])
        r1 += t1 - tq
        r2 += tq
        sp = -((t1 - tq) * w1 + tq * w2)
    M11 = k[4]
    M22 = k[5]
    m12 = P2 * C
    det = M11 * M22 - m12 * m12
    return (M22 * r1 - m12 * r2) / det, (M11 * r2 - m12 * r1) / det, fr, sp


# ---------------------------------------------------------------------------------- motors
@shared
def drive(seq: Any, o: int, Vs_V: float, g: float) -> tuple[float, float, float, float]:
    """Phase duties ``seq[o:o+3]`` [0..1] (or :data:`OFF`) on a floating star point, v_k = Vs (d_k
    − mean d): (1.0 on / 0.0 off, g Vα, g Vβ, Σ v_k² [V²])."""
    da = seq[o]
    if da < 0.0:
        return 0.0, 0.0, 0.0, 0.0
    db = seq[o + 1]
    dc = seq[o + 2]
    m = (da + db + dc) / 3.0
    v0 = Vs_V * (da - m)
    v1 = Vs_V * (db - m)
    v2 = Vs_V * (dc - m)
    return 1.0, g * (v0 - 0.5 * (v1 + v2)), g * _R3 * (v1 - v2), v0 * v0 + v1 * v1 + v2 * v2


@shared
def static_motor(ga: float, gb: float, b: float, th: float, w: float) -> tuple[float, float]:
    """No inductance, at electrical angle ``th`` [rad] and rate ``w`` [rad/s], with (ga, gb) =
    (kt/R)(Vα, Vβ) and b = (3/2) kt ke / R: (torque T [N m], Y [N m])."""
    y = ga * cos(th) + gb * sin(th)
    return y - b * w, y


@shared
def static_ledger(pv: float, rho: float, h: float, h6: float, sQ: float,
                  sB: float) -> tuple[float, float]:
    """The static motors' energy in and copper loss [J] over ``h`` [s]: ``pv`` = Σv²/R [W] (held),
    ``rho`` = ke/kt, ``h6 sQ`` = ∫ Σ Ȧ Y dt, ``h6 sB`` = ∫ Σ b Ȧ² dt (h = h6 = 1: the rates [W])."""
    return h * pv - rho * h6 * sQ, h * pv - 2.0 * rho * h6 * sQ + rho * h6 * sB


@shared
def inductive_motor(on: float, va: float, vb: float, ia: float, ib: float, th: float, w: float,
                    k: Any) -> tuple[float, float, float]:
    """With inductance: (torque T [N m], diα/dt, diβ/dt [A/s]) for (va, vb) = (Vα, Vβ)/L and the
    Clarke currents (ia, ib) [A] at electrical angle ``th`` [rad] and rate ``w`` [rad/s]."""
    c = cos(th)
    s = sin(th)
    dia = on * (va - k[20] * ia - k[21] * w * c)
    dib = on * (vb - k[20] * ib - k[21] * w * s)
    return on * k[19] * (ia * c + ib * s), dia, dib


# ---------------------------------------------------------------------------------- the plant
@shared
def rates(inductive: bool, a1: float, a2: float, w1: float, w2: float, i1a: float, i1b: float,
          i2a: float, i2b: float, on1: float, g1a: float, g1b: float, on2: float, g2a: float,
          g2b: float, k: Any, coul: bool
          ) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """The plant's derivative for motor drives (on, g Vα, g Vβ) from :func:`drive`: (Ä1, Ä2,
    diα1, diβ1, diα2, diβ2, e1, e2, friction power, stop power). With inductance e1, e2 are the
    power in and the copper loss [W]; without, Σ Ȧ Y and Σ b Ȧ² for :func:`static_ledger`."""
    th1 = k[0] * a1 + k[1]
    th2 = k[2] * a2 + k[3]
    if inductive:
        T1, d1a, d1b = inductive_motor(on1, g1a, g1b, i1a, i1b, th1, w1, k)
        T2, d2a, d2b = inductive_motor(on2, g2a, g2b, i2a, i2b, th2, w2, k)
        e1 = k[22] * (g1a * i1a + g1b * i1b + g2a * i2a + g2b * i2b)
        e2 = on1 * k[23] * (i1a * i1a + i1b * i1b) + on2 * k[23] * (i2a * i2a + i2b * i2b)
    else:
        T1, y1 = static_motor(g1a, g1b, on1 * k[26], th1, w1)
        T2, y2 = static_motor(g2a, g2b, on2 * k[26], th2, w2)
        d1a = d1b = d2a = d2b = 0.0
        e1 = w1 * y1 + w2 * y2
        e2 = on1 * k[26] * w1 * w1 + on2 * k[26] * w2 * w2
    acc1, acc2, fr, sp = arm_rates(a1, a2, w1, w2, T1, T2, k, coul)
    return acc1, acc2, d1a, d1b, d2a, d2b, e1, e2, fr, sp


@shared
def constants(k: Any) -> tuple[float, ...]:
    """``k`` (``Plant._init_fast``'s 29 constants) as a tuple: in the compiled kernel, values held
    in registers rather than loads from memory that a call to ``tanh`` in the loop would force to
    be repeated."""
    return (k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9], k[10], k[11], k[12], k[13],
            k[14], k[15], k[16], k[17], k[18], k[19], k[20], k[21], k[22], k[23], k[24], k[25],
            k[26], k[27], k[28])


@shared
def rk4(inductive: bool, x: Any, k: Any, seq1: Any, seq2: Any, n: int, h: float, foff: float,
        pos: Any) -> None:
    """Classical RK4 over ``n`` intervals of ``h`` [s], each with its duties held.

    ``x`` = [A1, A2, Ȧ1, Ȧ2, iα1, iβ1, iα2, iβ2, E_in, E_cu, E_fric, E_stop] (updated in place;
    without inductance the currents are left alone); ``k`` the constants of ``Plant._init_fast``;
    ``seq1``, ``seq2`` the duties of motor 1 and 2 (:data:`SEQ_STRIDE` per interval, :data:`OFF`
    for a stage that is off); over an interval with a stage off its currents decay by ``foff``.
    ``pos[2j], pos[2j+1]`` get A1, A2 at the end of interval j."""
    A1, A2, W1, W2, I1a, I1b, I2a, I2b = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    Ein, Ecu, Efr, Est = x[8], x[9], x[10], x[11]
    kc = constants(k)
    Vs = kc[24]
    g = kc[28] if inductive else kc[25]
    iR = kc[27]
    coul = kc[15] != 0.0 or kc[16] != 0.0
    hh = 0.5 * h
    h6 = h / 6.0
    for j in range(n):
        o = SEQ_STRIDE * j
        on1, g1a, g1b, v1sq = drive(seq1, o, Vs, g)
        on2, g2a, g2b, v2sq = drive(seq2, o, Vs, g)
        a1, a2, w1, w2, i1a, i1b, i2a, i2b = A1, A2, W1, W2, I1a, I1b, I2a, I2b
        sA1 = sA2 = sW1 = sW2 = s1a = s1b = s2a = s2b = sE1 = sE2 = sF = sS = 0.0
        for st in range(4):
            acc1, acc2, d1a, d1b, d2a, d2b, e1, e2, fr, sp = rates(
                inductive, a1, a2, w1, w2, i1a, i1b, i2a, i2b, on1, g1a, g1b, on2, g2a, g2b, kc, coul)
            wt = 1.0 if st == 0 or st == 3 else 2.0
            sA1 += wt * w1
            sA2 += wt * w2
            sW1 += wt * acc1
            sW2 += wt * acc2
            sE1 += wt * e1
            sE2 += wt * e2
            sF += wt * fr
            sS += wt * sp
            c = hh if st < 2 else h
            a1 = A1 + c * w1
            a2 = A2 + c * w2
            w1 = W1 + c * acc1
            w2 = W2 + c * acc2
            if inductive:
                s1a += wt * d1a
                s1b += wt * d1b
                s2a += wt * d2a
                s2b += wt * d2b
                i1a = I1a + c * d1a
                i1b = I1b + c * d1b
                i2a = I2a + c * d2a
                i2b = I2b + c * d2b
        A1 += h6 * sA1
        A2 += h6 * sA2
        W1 += h6 * sW1
        W2 += h6 * sW2
        if inductive:
            f1 = 1.0 if on1 else foff
            f2 = 1.0 if on2 else foff
            I1a = (I1a + h6 * s1a) * f1
            I1b = (I1b + h6 * s1b) * f1
            I2a = (I2a + h6 * s2a) * f2
            I2b = (I2b + h6 * s2b) * f2
            Ein += h6 * sE1
            Ecu += h6 * sE2
        else:
            e_in, e_cu = static_ledger(iR * v1sq + iR * v2sq, kc[18], h, h6, sE1, sE2)
            Ein += e_in
            Ecu += e_cu
        Efr += h6 * sF
        Est += h6 * sS
        pos[2 * j] = A1
        pos[2 * j + 1] = A2
    x[0], x[1], x[2], x[3] = A1, A2, W1, W2
    if inductive:
        x[4], x[5], x[6], x[7] = I1a, I1b, I2a, I2b
    x[8], x[9], x[10], x[11] = Ein, Ecu, Efr, Est


def static_kernel(x: MutableSequence[float], k: Sequence[float], seq1: Sequence[float],
                  seq2: Sequence[float], n: int, h: float, foff: float, pos: MutableSequence[float]) -> None:
    """:func:`rk4` for the static motor model (no inductance; ``foff`` unused)."""
    rk4(False, x, k, seq1, seq2, n, h, foff, pos)


def inductive_kernel(x: MutableSequence[float], k: Sequence[float], seq1: Sequence[float],
                     seq2: Sequence[float], n: int, h: float, foff: float,
                     pos: MutableSequence[float]) -> None:
    """:func:`rk4` with the winding inductance (currents as Clarke sums)."""
    rk4(True, x, k, seq1, seq2, n, h, foff, pos)


Kernel = Callable[[Any, Any, Any, Any, int, float, float, Any], None]


def jit_available() -> bool:
    """Whether the compiled kernels are to be used (HIL_PLANT_JIT not 0)."""
    if os.environ.get("HIL_PLANT_JIT", "1") == "0":
        return False
    return True


#: The kernels compiled by numba (on first call; ``protocol.compiled.njit``): what the plant uses
#: unless HIL_PLANT_JIT=0, and what ``hil.quiet_run`` calls inside its compiled cycles.
STATIC_JIT: Kernel = njit(static_kernel)
INDUCTIVE_JIT: Kernel = njit(inductive_kernel)
