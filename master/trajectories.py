"""Joint trajectories: cycloid (Eq 5-3), cubic (Eq 4-1), splined cubic (Eqs 4-2..4-6, errata 13),
and the test movements of Table 5.5."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Movement:
    """A test movement of Table 5.5: from home (0, 0) to ``target_deg`` in ``duration_s``."""

    name: str
    target_deg: tuple[float, float]
    duration_s: float


#: Table 5.5 (errata 17: cycloids from the stretched home).
MOVEMENTS: tuple[Movement, ...] = (
    Movement("I", (-90.0, 40.0), 0.60),
    Movement("II", (40.0, -90.0), 0.56),
    Movement("III", (90.0, 45.0), 0.60),
    Movement("IV", (90.0, 150.0), 0.72),
)


def cycloid(t_s: np.ndarray | float, start: float, delta: float, duration_s: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq 5-3: position, velocity, acceleration at times ``t_s`` (held at the ends)."""
    t = np.clip(np.asarray(t_s, dtype=float), 0.0, duration_s)
    x = t / duration_s
    w = 2.0 * math.pi / duration_s
    pos = start + delta * (x - np.sin(2 * math.pi * x) / (2 * math.pi))
    inside = (np.asarray(t_s) > 0) & (np.asarray(t_s) < duration_s)
    vel = np.where(inside, delta / duration_s * (1 - np.cos(2 * math.pi * x)), 0.0)
    acc = np.where(inside, delta / duration_s * w * np.sin(2 * math.pi * x), 0.0)
    return pos, vel, acc


def cubic(t_s: np.ndarray | float, start: float, delta: float, duration_s: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq 4-1 with v_s = v_f = 0: S = J_s + 3δτ² - 2δτ³."""
    tr = duration_s
    tau = np.clip(np.asarray(t_s, dtype=float) / tr, 0.0, 1.0)
    inside = (np.asarray(t_s) >= 0) & (np.asarray(t_s) <= tr)
    pos = start + 3 * delta * tau**2 - 2 * delta * tau**3
    vel = np.where(inside, (6 * delta * tau - 6 * delta * tau**2) / tr, 0.0)
    acc = np.where(inside, (6 * delta - 12 * delta * tau) / tr**2, 0.0)
    return pos, vel, acc


def splined_cubic(t_s: np.ndarray | float, start: float, delta: float, duration_s: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs 4-2..4-6 (errata 13) with v_s = v_f = a_s = a_f = 0: quartic lift-up, cubic middle,
    quartic set-down, each lasting t_r/3 with τ normalised per segment; δ1 = δ3 = 5δ/24, δ2 = 7δ/12."""
    tr = duration_s
    h = tr / 3.0
    d1 = d3 = 5.0 * delta / 24.0
    d2 = 7.0 * delta / 12.0
    vs = vf = as_ = af = 0.0
    sigma = 0.25 * (11 * d1 - 2 * d2 + d3) - tr / 24 * (19 * vs + vf) - tr**2 / 216 * (29 * as_ - 3 * af)
    v1 = 3 / tr * (4 * d1 - sigma) - 3 * vs - as_ * tr / 3
    a1 = 54 / tr**2 * (2 * d1 - sigma) - 36 * vs / tr - 5 * as_
    v2 = 9 * d2 / tr - 2 * v1 - a1 * tr / 6
    a2 = 54 * d2 / tr**2 - 18 * v1 / tr - 2 * a1
    # polynomial coefficients in τ per segment (highest first)
    seg1 = [(d1 - sigma) - vs * tr / 3 - as_ * tr**2 / 18, sigma, as_ * tr**2 / 18, vs * tr / 3, start]
    J1 = start + d1
    seg2 = [0.0, d2 - v1 * tr / 3 - a1 * tr**2 / 18, a1 * tr**2 / 18, v1 * tr / 3, J1]
    J2 = J1 + d2
    seg3 = [9 * d3 - tr / 3 * (4 * v2 + 5 * vf) - tr**2 / 18 * (a2 - af),
            -8 * d3 + tr / 3 * (3 * v2 + 5 * vf) - tr**2 / 18 * af,
            a2 * tr**2 / 18, v2 * tr / 3, J2]
    t = np.clip(np.asarray(t_s, dtype=float), 0.0, tr)
    pos = np.empty_like(t)
    vel = np.empty_like(t)
    acc = np.empty_like(t)
    for i, seg in enumerate((seg1, seg2, seg3)):
        lo = i * h
        mask = (t >= lo) & ((t < lo + h) if i < 2 else (t <= tr))
        tau = (t[mask] - lo) / h
        c = np.poly1d(seg)
        pos[mask] = c(tau)
        vel[mask] = c.deriv(1)(tau) / h
        acc[mask] = c.deriv(2)(tau) / h**2
    outside = (np.asarray(t_s) < 0) | (np.asarray(t_s) > tr)
    vel = np.where(outside, 0.0, vel)
    acc = np.where(outside, 0.0, acc)
    return pos, vel, acc


@dataclass(frozen=True)
class Motion:
    """A chapter-4 test motion (errata 16: the figures are lost; these angles are our choice)."""

    name: str
    start_deg: tuple[float, float]
    delta_deg: tuple[float, float]
    duration_s: float = 0.45


#: Motion I: the joints turn in opposite directions by 60 deg; motion II: the same direction by
#: 75 deg, so it is slightly faster. Both start at posture A of Table 3.13 (0, 45 deg) and last
#: 0.45 s (errata 16). With them the IJ tip errors (about 7 and 17 to 23 mm) are of the size of
#: Table 4.3's.
MOTIONS: dict[str, Motion] = {
    "I": Motion("I", (0.0, 45.0), (60.0, -60.0)),
    "II": Motion("II", (0.0, 45.0), (75.0, 75.0)),
}

TRAJECTORIES = {"cubic": cubic, "splined": splined_cubic, "cycloid": cycloid}


def joint_trajectory(motion: Motion, kind: str, t_s: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired A, Ȧ, Ä (each (len(t), 2)) [rad, rad/s, rad/s²] of a motion."""
    if kind not in TRAJECTORIES:
        raise ValueError(f"trajectory must be one of {', '.join(TRAJECTORIES)}, got {kind!r}")
    f = TRAJECTORIES[kind]
    out = [f(t_s, math.radians(motion.start_deg[j]), math.radians(motion.delta_deg[j]),
             motion.duration_s) for j in range(2)]
    return (np.stack([out[0][0], out[1][0]], axis=1), np.stack([out[0][1], out[1][1]], axis=1),
            np.stack([out[0][2], out[1][2]], axis=1))
