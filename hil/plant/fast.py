"""The plant's fast path: RK4 over runs of constant-duty intervals, with the motor in closed form.

Same physics and the same classical RK4 as the reference path (:meth:`Plant._deriv`), arranged so
that each stage costs a few dozen scalar operations and no Python call:

* **Static motor** (no inductance). Under constant phase voltages v_k over an interval, with
  c_k = cos(θe − φ_k) and i_k = (v_k − ke Ȧ c_k)/R (hil/plant/motor.py), Σ c_k² = 3/2 gives

      T = (kt/R)(Vα cos θe + Vβ sin θe) − (3/2)(kt ke/R) Ȧ,   Vα = Σ v_k cos φ_k, Vβ = Σ v_k sin φ_k,

  and the powers follow from the same sum Y = (kt/R)(Vα cos θe + Vβ sin θe):
  P_in = Σv²/R − (ke/kt) Ȧ Y,  P_cu = Σv²/R − 2 (ke/kt) Ȧ Y + (3/2)(ke²/R) Ȧ².
  With ideal commutation this is Eq 2-62, T = Ch U − bh Ȧ.
* **With inductance** the phase currents are carried as their Clarke sums iα = Σ i_k cos φ_k,
  iβ = Σ i_k sin φ_k (star point floating, so Σ i_k = 0):
  L diα/dt = Vα − R iα − (3/2) ke Ȧ cos θe (and β with sin), T = kt (iα cos θe + iβ sin θe),
  P_in = (2/3)(Vα iα + Vβ iβ), P_cu = (2/3) R (iα² + iβ²). The electrical pole R/L (1/5.2 ms for
  the design) is far inside RK4's stability region at the 83 µs PWM hold interval.
* Power stage off (duties None): no torque and no power; the currents decay as in the reference
  path (time constant 0.1 ms), as one factor per interval: RK4's own factor where RK4 is stable,
  else the exact exponential (steps longer than 1.5 time constants).

The kernels take plain sequences (``x`` state, ``k`` constants, ``seq`` per-interval coefficients,
``pos`` positions out) so the same source runs compiled by numba or, as the compiled kernels'
reference (``Plant(jit=False)``), as Python.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, MutableSequence, Sequence
from typing import Any

from axis_fw.compiled import njit

cos = math.cos
sin = math.sin
tanh = math.tanh
_R3 = math.sqrt(3.0) / 2.0

#: Values per interval in ``seq1`` and ``seq2``: one motor's three phase duties [0..1].
SEQ_STRIDE: int = 3
#: Duties that mean "power stage off" in a sequence (a negative first duty).
OFF: tuple[float, float, float] = (-1.0, 0.0, 0.0)


def static_kernel(x: MutableSequence[float], k: Sequence[float], seq1: Sequence[float],
                  seq2: Sequence[float], n: int, h: float, foff: float, pos: MutableSequence[float]) -> None:
    """RK4 over ``n`` intervals of ``h`` [s] for the static motor model (no inductance).

    ``x`` = [A1, A2, Ȧ1, Ȧ2, iα1, iβ1, iα2, iβ2, E_in, E_cu, E_fric, E_stop] (updated in place;
    the currents are left alone); ``k`` the constants of ``Plant._init_fast``; ``seq1``, ``seq2``
    the duties of motor 1 and 2 (:data:`SEQ_STRIDE` per interval, :data:`OFF` for a stage that is
    off); ``foff`` is unused here. ``pos[2j], pos[2j+1]`` get A1, A2 at the end of interval j."""
    A1 = x[0]
    A2 = x[1]
    W1 = x[2]
    W2 = x[3]
    Ein = x[8]
    Ecu = x[9]
    Efr = x[10]
    Est = x[11]
    pp1 = k[0]
    al1 = k[1]
    pp2 = k[2]
    al2 = k[3]
    M11 = k[4]
    M22 = k[5]
    P2 = k[6]
    P4 = k[7]
    P5 = k[8]
    lo1 = k[9]
    hi1 = k[10]
    loq = k[11]
    hiq = k[12]
    ks = k[13]
    cs = k[14]
    Tc1 = k[15]
    Tc2 = k[16]
    iw0 = k[17]
    rho = k[18]
    Vs = k[24]
    gk = k[25]
    bk = k[26]
    iR = k[27]
    coul = Tc1 != 0.0 or Tc2 != 0.0
    hh = 0.5 * h
    h6 = h / 6.0
    for j in range(n):
        o = SEQ_STRIDE * j
        pv = 0.0
        da = seq1[o]
        if da < 0.0:
            ga1 = 0.0
            gb1 = 0.0
            b1 = 0.0
        else:
            db = seq1[o + 1]
            dc = seq1[o + 2]
            m = (da + db + dc) / 3.0
            v0 = Vs * (da - m)
            v1 = Vs * (db - m)
            v2 = Vs * (dc - m)
            ga1 = gk * (v0 - 0.5 * (v1 + v2))
            gb1 = gk * _R3 * (v1 - v2)
            b1 = bk
            pv += iR * (v0 * v0 + v1 * v1 + v2 * v2)
        da = seq2[o]
        if da < 0.0:
            ga2 = 0.0
            gb2 = 0.0
            b2 = 0.0
        else:
            db = seq2[o + 1]
            dc = seq2[o + 2]
            m = (da + db + dc) / 3.0
            v0 = Vs * (da - m)
            v1 = Vs * (db - m)
            v2 = Vs * (dc - m)
            ga2 = gk * (v0 - 0.5 * (v1 + v2))
            gb2 = gk * _R3 * (v1 - v2)
            b2 = bk
            pv += iR * (v0 * v0 + v1 * v1 + v2 * v2)
        a1 = A1
        a2 = A2
        w1 = W1
        w2 = W2
        sA1 = 0.0
        sA2 = 0.0
        sW1 = 0.0
        sW2 = 0.0
        sQ = 0.0
        sB = 0.0
        sF = 0.0
        sS = 0.0
        for st in range(4):
            th = pp1 * a1 + al1
            y1 = ga1 * cos(th) + gb1 * sin(th)
            th = pp2 * a2 + al2
            y2 = ga2 * cos(th) + gb2 * sin(th)
            d = a2 - a1
            C = cos(d)
            S = sin(d)
            r1 = y1 - b1 * w1 - P4 * w1 + P2 * S * w2 * w2
            r2 = y2 - b2 * w2 - P5 * w2 - P2 * S * w1 * w1
            fr = P4 * w1 * w1 + P5 * w2 * w2
            if coul:
                f1 = Tc1 * tanh(w1 * iw0)
                f2 = Tc2 * tanh(w2 * iw0)
                r1 -= f1
                r2 -= f2
                fr += f1 * w1 + f2 * w2
            sp = 0.0
            if a1 < lo1 or a1 > hi1 or d < loq or d > hiq:  # a hard stop is engaged
                t1 = 0.0
                if a1 < lo1:
                    t1 = -ks * (a1 - lo1) - cs * (w1 if w1 < 0.0 else 0.0)
                elif a1 > hi1:
                    t1 = -ks * (a1 - hi1) - cs * (w1 if w1 > 0.0 else 0.0)
                wq = w2 - w1
                tq = 0.0
                if d < loq:
                    tq = -ks * (d - loq) - cs * (wq if wq < 0.0 else 0.0)
                elif d > hiq:
                    tq = -ks * (d - hiq) - cs * (wq if wq > 0.0 else 0.0)
                r1 += t1 - tq
                r2 += tq
                sp = -((t1 - tq) * w1 + tq * w2)
            m12 = P2 * C
            det = M11 * M22 - m12 * m12
            acc1 = (M22 * r1 - m12 * r2) / det
            acc2 = (M11 * r2 - m12 * r1) / det
            q = w1 * y1 + w2 * y2
            bb = b1 * w1 * w1 + b2 * w2 * w2
            if st == 0 or st == 3:
                sA1 += w1
                sA2 += w2
                sW1 += acc1
                sW2 += acc2
                sQ += q
                sB += bb
                sF += fr
                sS += sp
            else:
                sA1 += 2.0 * w1
                sA2 += 2.0 * w2
                sW1 += 2.0 * acc1
                sW2 += 2.0 * acc2
                sQ += 2.0 * q
                sB += 2.0 * bb
                sF += 2.0 * fr
                sS += 2.0 * sp
            c = hh if st < 2 else h
            a1 = A1 + c * w1
            a2 = A2 + c * w2
            w1 = W1 + c * acc1
            w2 = W2 + c * acc2
        A1 += h6 * sA1
        A2 += h6 * sA2
        W1 += h6 * sW1
        W2 += h6 * sW2
        Ein += h * pv - rho * h6 * sQ
        Ecu += h * pv - 2.0 * rho * h6 * sQ + rho * h6 * sB
        Efr += h6 * sF
        Est += h6 * sS
        pos[2 * j] = A1
        pos[2 * j + 1] = A2
    x[0] = A1
    x[1] = A2
    x[2] = W1
    x[3] = W2
    x[8] = Ein
    x[9] = Ecu
    x[10] = Efr
    x[11] = Est


def inductive_kernel(x: MutableSequence[float], k: Sequence[float], seq1: Sequence[float],
                     seq2: Sequence[float], n: int, h: float, foff: float,
                     pos: MutableSequence[float]) -> None:
    """RK4 over ``n`` intervals of ``h`` [s] with the winding inductance (currents as Clarke sums).

    As :func:`static_kernel`, but ``x[4:8]`` = iα1, iβ1, iα2, iβ2 [A] are integrated, and over an
    interval with the stage off a motor's currents decay by the factor ``foff``."""
    A1 = x[0]
    A2 = x[1]
    W1 = x[2]
    W2 = x[3]
    I1a = x[4]
    I1b = x[5]
    I2a = x[6]
    I2b = x[7]
    Ein = x[8]
    Ecu = x[9]
    Efr = x[10]
    Est = x[11]
    pp1 = k[0]
    al1 = k[1]
    pp2 = k[2]
    al2 = k[3]
    M11 = k[4]
    M22 = k[5]
    P2 = k[6]
    P4 = k[7]
    P5 = k[8]
    lo1 = k[9]
    hi1 = k[10]
    loq = k[11]
    hiq = k[12]
    ks = k[13]
    cs = k[14]
    Tc1 = k[15]
    Tc2 = k[16]
    iw0 = k[17]
    kt = k[19]
    rl = k[20]
    el = k[21]
    l23 = k[22]
    rc23 = k[23]
    Vs = k[24]
    iL = k[28]
    coul = Tc1 != 0.0 or Tc2 != 0.0
    hh = 0.5 * h
    h6 = h / 6.0
    for j in range(n):
        o = SEQ_STRIDE * j
        da = seq1[o]
        if da < 0.0:
            va1 = 0.0
            vb1 = 0.0
            on1 = 0.0
            f1 = foff
        else:
            db = seq1[o + 1]
            dc = seq1[o + 2]
            m = (da + db + dc) / 3.0
            v0 = Vs * (da - m)
            v1 = Vs * (db - m)
            v2 = Vs * (dc - m)
            va1 = iL * (v0 - 0.5 * (v1 + v2))
            vb1 = iL * _R3 * (v1 - v2)
            on1 = 1.0
            f1 = 1.0
        da = seq2[o]
        if da < 0.0:
            va2 = 0.0
            vb2 = 0.0
            on2 = 0.0
            f2 = foff
        else:
            db = seq2[o + 1]
            dc = seq2[o + 2]
            m = (da + db + dc) / 3.0
            v0 = Vs * (da - m)
            v1 = Vs * (db - m)
            v2 = Vs * (dc - m)
            va2 = iL * (v0 - 0.5 * (v1 + v2))
            vb2 = iL * _R3 * (v1 - v2)
            on2 = 1.0
            f2 = 1.0
        kt1 = on1 * kt
        kt2 = on2 * kt
        rc1 = on1 * rc23
        rc2 = on2 * rc23
        a1 = A1
        a2 = A2
        w1 = W1
        w2 = W2
        i1a = I1a
        i1b = I1b
        i2a = I2a
        i2b = I2b
        sA1 = 0.0
        sA2 = 0.0
        sW1 = 0.0
        sW2 = 0.0
        s1a = 0.0
        s1b = 0.0
        s2a = 0.0
        s2b = 0.0
        sI = 0.0
        sC = 0.0
        sF = 0.0
        sS = 0.0
        for st in range(4):
            th = pp1 * a1 + al1
            c1 = cos(th)
            n1 = sin(th)
            th = pp2 * a2 + al2
            c2 = cos(th)
            n2 = sin(th)
            d1a = on1 * (va1 - rl * i1a - el * w1 * c1)
            d1b = on1 * (vb1 - rl * i1b - el * w1 * n1)
            d2a = on2 * (va2 - rl * i2a - el * w2 * c2)
            d2b = on2 * (vb2 - rl * i2b - el * w2 * n2)
            d = a2 - a1
            C = cos(d)
            S = sin(d)
            r1 = kt1 * (i1a * c1 + i1b * n1) - P4 * w1 + P2 * S * w2 * w2
            r2 = kt2 * (i2a * c2 + i2b * n2) - P5 * w2 - P2 * S * w1 * w1
            fr = P4 * w1 * w1 + P5 * w2 * w2
            if coul:
                u1 = Tc1 * tanh(w1 * iw0)
                u2 = Tc2 * tanh(w2 * iw0)
                r1 -= u1
                r2 -= u2
                fr += u1 * w1 + u2 * w2
            sp = 0.0
            if a1 < lo1 or a1 > hi1 or d < loq or d > hiq:  # a hard stop is engaged
                t1 = 0.0
                if a1 < lo1:
                    t1 = -ks * (a1 - lo1) - cs * (w1 if w1 < 0.0 else 0.0)
                elif a1 > hi1:
                    t1 = -ks * (a1 - hi1) - cs * (w1 if w1 > 0.0 else 0.0)
                wq = w2 - w1
                tq = 0.0
                if d < loq:
                    tq = -ks * (d - loq) - cs * (wq if wq < 0.0 else 0.0)
                elif d > hiq:
                    tq = -ks * (d - hiq) - cs * (wq if wq > 0.0 else 0.0)
                r1 += t1 - tq
                r2 += tq
                sp = -((t1 - tq) * w1 + tq * w2)
            m12 = P2 * C
            det = M11 * M22 - m12 * m12
            acc1 = (M22 * r1 - m12 * r2) / det
            acc2 = (M11 * r2 - m12 * r1) / det
            pin = l23 * (va1 * i1a + vb1 * i1b + va2 * i2a + vb2 * i2b)
            pcu = rc1 * (i1a * i1a + i1b * i1b) + rc2 * (i2a * i2a + i2b * i2b)
            wt = 1.0 if st == 0 or st == 3 else 2.0
            sA1 += wt * w1
            sA2 += wt * w2
            sW1 += wt * acc1
            sW2 += wt * acc2
            s1a += wt * d1a
            s1b += wt * d1b
            s2a += wt * d2a
            s2b += wt * d2b
            sI += wt * pin
            sC += wt * pcu
            sF += wt * fr
            sS += wt * sp
            c = hh if st < 2 else h
            a1 = A1 + c * w1
            a2 = A2 + c * w2
            w1 = W1 + c * acc1
            w2 = W2 + c * acc2
            i1a = I1a + c * d1a
            i1b = I1b + c * d1b
            i2a = I2a + c * d2a
            i2b = I2b + c * d2b
        A1 += h6 * sA1
        A2 += h6 * sA2
        W1 += h6 * sW1
        W2 += h6 * sW2
        I1a = (I1a + h6 * s1a) * f1
        I1b = (I1b + h6 * s1b) * f1
        I2a = (I2a + h6 * s2a) * f2
        I2b = (I2b + h6 * s2b) * f2
        Ein += h6 * sI
        Ecu += h6 * sC
        Efr += h6 * sF
        Est += h6 * sS
        pos[2 * j] = A1
        pos[2 * j + 1] = A2
    x[0] = A1
    x[1] = A2
    x[2] = W1
    x[3] = W2
    x[4] = I1a
    x[5] = I1b
    x[6] = I2a
    x[7] = I2b
    x[8] = Ein
    x[9] = Ecu
    x[10] = Efr
    x[11] = Est


Kernel = Callable[[Any, Any, Any, Any, int, float, float, Any], None]


def jit_available() -> bool:
    """Whether the compiled kernels are to be used (HIL_PLANT_JIT not 0)."""
    if os.environ.get("HIL_PLANT_JIT", "1") == "0":
        return False
    return True


#: The kernels compiled by numba (on first call; ``axis_fw.compiled.njit``): what the plant uses
#: unless HIL_PLANT_JIT=0, and what ``hil.quiet_run`` calls inside its compiled cycles.
STATIC_JIT: Kernel = njit(static_kernel)
INDUCTIVE_JIT: Kernel = njit(inductive_kernel)
