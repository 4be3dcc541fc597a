"""Tuning of the axis-local IJ controller (Eq 5-4) as section 5.3 describes it, automated.

The thesis: "Each joint is tested independently with various angle demands while the other joint
is locked. In this way the coefficients of Eq.(5-4) are adjusted and tuned empirically to produce
the best performance for each separate joint movement." Here that is a grid search of closed-loop
trials over the bus, one joint at a time:

* **Candidates.** The coefficients (b1, a1, a2, a3) of Eq 5-4 place the four poles of the loop
  closed around the decoupled joint model with the identified Θ (``master.ij_design``): a pair with
  natural frequency f_n and damping ζ (two real poles for ζ >= 1), a real pole at f_n and one at
  z = 0. The grid :data:`NATURAL_HZ` × :data:`DAMPING` obeys section 4.3's two rules for this
  controller: "critically damped or slightly overdamped" (ζ >= 1: excessive overshoot is
  undesirable in robots) and f_n at most half the first structural resonance (16 Hz), so 8 Hz. The
  emulated arm is rigid and would reward a livelier loop (a lower ζ tracks better here); a search
  outside those rules would trade the real robot's resonance and overshoot limits for tracking the
  thesis could not have had.
* **Trial.** Both axes in profile position (mode 1). The joint under test gets the candidate by SDO
  (0x2004:1..4), waits :data:`REST_S`, then moves by :data:`TRIAL_DEG` along its own cycloid
  (Eq 5-3) in :data:`TRIAL_S` (peak speed 300 deg/s, as fast as Table 5.5's), and back (the
  two directions differ: friction and the coupling with the locked joint are not symmetric). The
  other joint is *locked* by its own IJ holding its position (profile position with no move; its
  coefficients are the triple pole at 8 Hz on the identified model), so it feels the coupling
  torques as it would on the real robot with a stiff hold.
* **Score.** The largest |reference − position| of the tested joint at the SYNCs (100 Hz) during
  both moves and :data:`SETTLE_S` after each [deg]; the candidate with the smallest score wins. The
  locked joint's largest excursion is recorded too.
"""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

import numpy as np

from master.ij_design import design_axis_ij, place_axis_ij
from master.master import Master
from master.models import Theta
from master.trajectories import cycloid
from protocol.cia402 import Mode
from protocol.dictionary import Ix

#: RDC counts per radian.
COUNTS_PER_RAD: float = 65536 / (2 * math.pi)
#: Rate of the axis-local controller [Hz] (section 5.3).
IJ_RATE_HZ: float = 1500.0
#: Natural frequencies of the grid [Hz]; 8 Hz is the bandwidth rule of section 4.3.
NATURAL_HZ: tuple[float, ...] = (5.0, 6.0, 7.0, 8.0)
#: Damping ratios of the grid: critically damped to overdamped (section 4.3).
DAMPING: tuple[float, ...] = (1.0, 1.2)
TRIAL_DEG: float = 90.0  #: size of a trial move [deg]
TRIAL_S: float = 0.6  #: duration of a trial move [s]
REST_S: float = 0.1  #: wait after writing a candidate, before its move [s]
SETTLE_S: float = 0.3  #: the error is watched this long after the move [s]

Coeffs = tuple[float, float, float, float]
Progress = Callable[[str, float, dict[str, object]], None]


def candidate(theta_inertia: float, theta_friction: float, natural_hz: float, damping: float
              ) -> Coeffs:
    """Eq 5-4 coefficients placing a pair (f_n, ζ), a real pole at f_n and one at z = 0."""
    T = 1.0 / IJ_RATE_HZ
    w = 2 * math.pi * natural_hz
    root = complex(damping * damping - 1) ** 0.5  # imaginary for ζ < 1
    pair = [complex(np.exp((-damping + root) * w * T)), complex(np.exp((-damping - root) * w * T))]
    return place_axis_ij(theta_inertia, theta_friction, IJ_RATE_HZ,
                         (pair[0], pair[1], complex(math.exp(-w * T)), 0j))  # type: ignore[arg-type]


def joint_model(theta: Theta, joint: int) -> tuple[float, float]:
    """(Θ inertia, Θ friction) of the decoupled joint: (Θ1, Θ4) or (Θ3, Θ5)."""
    return (theta.t1, theta.t4) if joint == 0 else (theta.t3, theta.t5)


def hold_coefficients(theta: Theta) -> tuple[Coeffs, Coeffs]:
    """The locking (and starting) controller: a triple pole at 8 Hz on the identified model."""
    return (design_axis_ij(theta.t1, theta.t4, IJ_RATE_HZ, 8.0),
            design_axis_ij(theta.t3, theta.t5, IJ_RATE_HZ, 8.0))


@dataclass(frozen=True)
class Trial:
    """One closed-loop trial."""

    joint: int  #: 0 shoulder, 1 elbow
    natural_hz: float
    damping: float
    coefficients: Coeffs
    max_error_deg: float  #: the score
    locked_excursion_deg: float  #: largest excursion of the locked joint [deg]

    def as_dict(self) -> dict[str, object]:
        return {"joint": self.joint + 1, "natural_hz": self.natural_hz, "damping": self.damping,
                "coefficients": list(self.coefficients), "max_error_deg": self.max_error_deg,
                "locked_excursion_deg": self.locked_excursion_deg}


async def write_coefficients(mst: Master, nid: int, c: Coeffs) -> None:
    for sub, v in enumerate(c, start=1):
        await mst.write(nid, Ix.IJ, float(v), sub)


async def trial(mst: Master, nodes: tuple[int, int], joint: int, start_rad: float, target_rad: float
                ) -> tuple[float, float]:
    """One move of ``joint`` from ``start_rad`` to ``target_rad`` (the other holds); returns
    (max tracking error [deg], locked joint's excursion [deg])."""
    other = 1 - joint
    await _cycles(mst, REST_S)
    counter = mst.next_counter
    await mst.move(nodes[joint], int(round(target_rad * COUNTS_PER_RAD)),
                   int(round(TRIAL_S * 1000)), start_counter=counter)
    n = int(round((TRIAL_S + SETTLE_S) / mst.period_s))
    # the reference at every SYNC of the trial, at once (Eq 5-3)
    refs = cycloid(np.arange(n + 1) * mst.period_s, start_rad, target_rad - start_rad,
                   TRIAL_S)[0].tolist()
    err = 0.0
    exc = 0.0
    ref0 = None
    for k in range(n + 1):
        await mst.sync()
        a = [(mst.axes[nid].position or 0) / COUNTS_PER_RAD for nid in nodes]
        if ref0 is None:
            ref0 = a[other]
        err = max(err, abs(math.degrees(refs[k] - a[joint])))
        exc = max(exc, abs(math.degrees(a[other] - ref0)))
        await mst.end_of_period()
    return err, exc


async def _cycles(mst: Master, seconds: float) -> None:
    for _ in range(int(round(seconds / mst.period_s))):
        await mst.sync()
        await mst.end_of_period()


async def tune(mst: Master, nodes: tuple[int, int], theta: Theta,
               set_mode: Callable[[int, Mode], Awaitable[None]],
               progress: Progress | None = None) -> tuple[tuple[Coeffs, Coeffs], list[Trial]]:
    """Tune both joints (shoulder, then elbow); returns the best coefficients and every trial.

    The arm starts at home (0, 0) in profile position; it is left there with the tuned
    coefficients written."""
    hold = hold_coefficients(theta)
    best: list[Coeffs] = list(hold)
    trials: list[Trial] = []
    grid = [(f, z) for f in NATURAL_HZ for z in DAMPING]
    for nid, c in zip(nodes, hold):
        await set_mode(nid, Mode.PROFILE_POSITION)
        await write_coefficients(mst, nid, c)
    for joint in (0, 1):
        ti, tf = joint_model(theta, joint)
        scored: list[Trial] = []
        for i, (fn, zeta) in enumerate(grid):
            c = candidate(ti, tf, fn, zeta)
            await write_coefficients(mst, nodes[joint], c)
            e1, x1 = await trial(mst, nodes, joint, 0.0, math.radians(TRIAL_DEG))
            e2, x2 = await trial(mst, nodes, joint, math.radians(TRIAL_DEG), 0.0)
            t = Trial(joint, fn, zeta, c, max(e1, e2), max(x1, x2))
            scored.append(t)
            if progress is not None:
                b = min(scored, key=lambda r: r.max_error_deg)
                progress(f"IJ tuning joint {joint + 1}", (joint * len(grid) + i + 1) / (2 * len(grid)),
                         {"best": f"fn {b.natural_hz:g} Hz, zeta {b.damping:g}: "
                                  f"{b.max_error_deg:.2f} deg"})
        win = min(scored, key=lambda r: r.max_error_deg)
        best[joint] = win.coefficients
        trials.extend(scored)
        await write_coefficients(mst, nodes[joint], hold[joint])  # it locks while the other is tuned
    # both joints end with their tuned coefficients
    for nid, c in zip(nodes, best):
        await write_coefficients(mst, nid, c)
    return (best[0], best[1]), trials
