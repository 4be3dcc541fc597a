"""Section 5.2 over CAN: identify Θ of the arm from resolver positions only, at 100 Hz.

The excitation (section 5.2): square waves (type I) of 1 Hz on joint 1 and 1.5 Hz on joint 2 at one
level for both joints, sent as DEMANDs in mode -1 (cyclic voltage), one per SYNC; the positions
come back in FEEDBACK. Two runs as in the thesis: level 5000 for 4 s (400 samples, Table 5.3), then
level 6000 for 10 s (1000 samples, Table 5.4).

**Phase shift.** The thesis chose the phase shift between the two square waves "empirically so that
the mechanical hard limits are not touched". Here it is chosen before each run by simulating the
master's current model of the arm (Eq 2-65) over :data:`PHASE_CANDIDATES` and taking the phase
with the largest predicted distance to the hard stops (:data:`HARD_STOPS_DEG`). The model of the
first run is the design data (Table 3.3, all the master knows then); that of the second run is the
first run's ED estimate. A phase whose predicted margin is below :data:`MIN_MARGIN_DEG` is never
used: the run is refused instead. During the run the master watches its measured angles and stops
the excitation (zero demand) if one comes closer to a stop than :data:`GUARD_DEG`.

**Estimation.** Velocities and accelerations come from the Eq 3-30 differentiating filter
(errata 6: length 61, Kaiser β = 4, cut-off 30 Hz), once and twice, as in the thesis; every
structure of ``master.identifiers`` (MD, ED, SC, GD, VD, PD; PD takes positions only) is solved by
batch least squares (QR, 95 % intervals), and ED also recursively (Eq 3-20) for the stepwise
profile of Fig 5.7.
"""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from master.estimation import batch_ls, rls
from master.excitation import waveform
from master.filters import differentiate, smooth
from master.identifiers import STRUCTURES, Samples, vd
from master.master import Master
from master.models import Theta
from protocol import messages as m
from protocol.cia402 import Mode
from protocol.compiled import jitable_inline, njit

#: RDC counts per radian.
COUNTS_PER_RAD: float = 65536 / (2 * math.pi)
#: The robot's mechanical limits [deg]: |A1| and |A2 - A1| (the elbow relative to the shoulder)
#: at which the hard stops begin (mechanical design data, like the link length).
HARD_STOPS_DEG: tuple[float, float] = (175.0, 165.0)
#: Phase shifts tried: joint 2's square wave delayed by this fraction of its period.
PHASE_CANDIDATES: tuple[float, ...] = tuple(i / 24 for i in range(24))
#: A run is refused when its best predicted distance to a stop is below this [deg].
MIN_MARGIN_DEG: float = 10.0
#: The excitation stops (zero demand) when a measured angle comes this close to a stop [deg].
GUARD_DEG: float = 5.0
#: Excitation frequencies [Hz] (section 5.2).
FREQS_HZ: tuple[float, float] = (1.0, 1.5)
#: Cut-off of the differentiating filter [Hz] (section 5.2).
CUTOFF_HZ: float = 30.0

Progress = Callable[[str, float, dict[str, object]], None]


@dataclass(frozen=True)
class ExcitationSpec:
    """One identification run (section 5.2)."""

    level: float  #: square-wave level of both joints [counts]
    samples: int  #: number of samples (at the SYNC rate)


#: Tables 5.3 and 5.4: level 5000, 400 samples; level 6000, 1000 samples (at 100 Hz).
RUNS: tuple[ExcitationSpec, ...] = (ExcitationSpec(5000.0, 400), ExcitationSpec(6000.0, 1000))


def square_inputs(level: float, n: int, dt: float, phase: float) -> np.ndarray:
    """U (n, 2) [counts]: type I square waves, joint 2 delayed by ``phase`` of its period."""
    t = np.arange(n) * dt
    return np.stack([level * waveform("I", t, FREQS_HZ[0], 0.0),
                     level * waveform("I", t, FREQS_HZ[1], -phase)], axis=1)


@jitable_inline
def _deriv(a1: float, a2: float, w1: float, w2: float, u1: float, u2: float, t1: float, t2: float,
           t3: float, t4: float, t5: float, t13: float) -> tuple[float, float]:
    """The accelerations (acc1, acc2) [rad/s²] of Eq 2-65 (errata 1): r1 = u1 + Θ2 S W2² - Θ4 W1,
    r2 = u2 - Θ2 S W1² - Θ5 W2, m12 = Θ2 C, det = Θ1Θ3 - m12² (``t13``), acc1 = (Θ3 r1 - m12 r2)/det,
    acc2 = (Θ1 r2 - m12 r1)/det (S, C of A2 - A1)."""
    d = a2 - a1
    C = math.cos(d)
    S = math.sin(d)
    m12 = t2 * C
    det = t13 - m12 * m12
    r1 = (u1 + (t2 * S) * (w2 * w2)) - t4 * w1
    r2 = (u2 - (t2 * S) * (w1 * w1)) - t5 * w2
    return (t3 * r1 - m12 * r2) / det, (t1 * r2 - m12 * r1) / det



@jitable_inline
def _stage(a1: float, a2: float, w1: float, w2: float, kw1: float, kw2: float, ka: float,
           kb: float, step: float, u1: float, u2: float, t1: float, t2: float, t3: float,
           t4: float, t5: float, t13: float) -> tuple[float, float, float, float]:
    """One RK4 stage of :func:`_simulate_runs`: the rates (W1, W2, acc1, acc2) at the point
    (A + step·kW, W + step·kA) [rad, rad/s] (:func:`_deriv`)."""
    v1, v2 = w1 + step * ka, w2 + step * kb
    acc1, acc2 = _deriv(a1 + step * kw1, a2 + step * kw2, v1, v2, u1, u2, t1, t2, t3, t4, t5, t13)
    return v1, v2, acc1, acc2


@njit
def _simulate_runs(th: np.ndarray, U: np.ndarray, dt: float, substeps: int, out: np.ndarray
                   ) -> None:
    """:func:`simulate`'s RK4 into ``out`` (batch, n+1, 2): run b with Θ ``th[b]`` (Θ1..Θ5) and
    inputs ``U[b]`` (n, 2)."""
    h = dt / substeps
    half_h = 0.5 * h
    sixth_h = h / 6
    for b in range(U.shape[0]):
        t1, t2, t3, t4, t5 = th[b, 0], th[b, 1], th[b, 2], th[b, 3], th[b, 4]
        t13 = t1 * t3
        a1 = 0.0
        a2 = 0.0
        w1 = 0.0
        w2 = 0.0
        out[b, 0, 0] = 0.0
        out[b, 0, 1] = 0.0
        for k in range(U.shape[1]):
            u1 = U[b, k, 0]
            u2 = U[b, k, 1]
            for _ in range(substeps):
                k1a, k1b = _deriv(a1, a2, w1, w2, u1, u2, t1, t2, t3, t4, t5, t13)
                k1w1, k1w2 = w1, w2
                k2w1, k2w2, k2a, k2b = _stage(a1, a2, w1, w2, k1w1, k1w2, k1a, k1b, half_h,
                                              u1, u2, t1, t2, t3, t4, t5, t13)
                k3w1, k3w2, k3a, k3b = _stage(a1, a2, w1, w2, k2w1, k2w2, k2a, k2b, half_h,
                                              u1, u2, t1, t2, t3, t4, t5, t13)
                k4w1, k4w2, k4a, k4b = _stage(a1, a2, w1, w2, k3w1, k3w2, k3a, k3b, h,
                                              u1, u2, t1, t2, t3, t4, t5, t13)
                a1 = a1 + sixth_h * (k1w1 + 2 * k2w1 + 2 * k3w1 + k4w1)
                a2 = a2 + sixth_h * (k1w2 + 2 * k2w2 + 2 * k3w2 + k4w2)
                w1 = w1 + sixth_h * (k1a + 2 * k2a + 2 * k3a + k4a)
                w2 = w2 + sixth_h * (k1b + 2 * k2b + 2 * k3b + k4b)
            out[b, k + 1, 0] = a1
            out[b, k + 1, 1] = a2


def simulate(theta: Theta | Sequence[Theta], U: np.ndarray, dt: float, substeps: int = 4
             ) -> np.ndarray:
    """Angles (batch, n+1, 2) [rad] of Eq 2-65 (errata 1) from rest at (0, 0) under inputs ``U``
    (batch, n, 2) held over each sample; RK4 with ``substeps`` steps per sample. ``theta``: one Θ
    for every run of the batch, or one per run (then ``U`` may be (n, 2), the same inputs for all).
    Compiled (``protocol.compiled``): the chapter-5 job simulates 24 phase candidates before each
    identification run."""
    thetas = [theta] if isinstance(theta, Theta) else list(theta)
    if U.ndim == 2:
        U = np.broadcast_to(U[None], (len(thetas), *U.shape))
    b, n, _ = U.shape
    if len(thetas) not in (1, b):
        raise ValueError(f"need one Θ or one per run ({b}), got {len(thetas)}")
    th = np.array([[t.t1, t.t2, t.t3, t.t4, t.t5] for t in thetas], dtype=np.float64)
    out = np.empty((b, n + 1, 2))
    _simulate_runs(np.ascontiguousarray(np.broadcast_to(th, (b, 5))),
                   np.ascontiguousarray(U, dtype=np.float64), float(dt), int(substeps), out)
    return out


def stop_margin_deg(A: np.ndarray) -> np.ndarray:
    """Smallest distance to a hard stop over a run [deg], per run of A (..., n, 2) [rad]."""
    a1 = np.degrees(np.abs(A[..., 0]))
    q2 = np.degrees(np.abs(A[..., 1] - A[..., 0]))
    return np.asarray(np.minimum(HARD_STOPS_DEG[0] - a1, HARD_STOPS_DEG[1] - q2).min(axis=-1))


def choose_phase(theta: Theta, spec: ExcitationSpec, dt: float) -> tuple[float, float, list[float]]:
    """(phase, its predicted margin [deg], the margins of all candidates) for a run."""
    U = np.stack([square_inputs(spec.level, spec.samples, dt, p) for p in PHASE_CANDIDATES])
    margins = stop_margin_deg(simulate(theta, U, dt))
    i = int(np.argmax(margins))
    if margins[i] < MIN_MARGIN_DEG:
        raise ValueError(f"no phase shift keeps the arm {MIN_MARGIN_DEG:g} deg from the hard stops "
                         f"at level {spec.level:g} (best {margins[i]:.1f} deg by the model)")
    return PHASE_CANDIDATES[i], float(margins[i]), [float(v) for v in margins]


@dataclass
class RunData:
    """What one excitation run gave: inputs sent and positions measured (at the SYNCs)."""

    spec: ExcitationSpec
    phase: float
    predicted_margin_deg: float
    dt: float
    U: np.ndarray  #: inputs (n, 2) [counts]
    A: np.ndarray  #: measured angles (n, 2) [rad] (home is (0, 0))
    guard_tripped: bool = False
    measured_margin_deg: float = 0.0
    margins_deg: list[float] = field(default_factory=list)


async def excite(mst: Master, nodes: tuple[int, int], spec: ExcitationSpec, phase: float,
                 set_mode: Callable[[int, Mode], Awaitable[None]],
                 progress: Progress | None = None, label: str = ""
                 ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Send the square waves as DEMANDs (mode -1), one per SYNC; return (U, A, guard tripped).

    A(k) is latched at SYNC k; U(k) is applied from the next 16-slice cycle (1.0..1.8 ms after the
    SYNC) until the one after SYNC k+1, so it is held over sample k as the identifiers assume."""
    dt = mst.period_s
    U = square_inputs(spec.level, spec.samples, dt, phase)
    A = np.empty((spec.samples, 2))
    for nid in nodes:
        await set_mode(nid, Mode.CYCLIC_VOLTAGE)
    await mst.sleep(0.002)
    tripped = False
    #: demands that act from the SYNC after the next (CiA 402 cst): U(k) is held over sample k+1
    delay = max(mst.demand_delay(n) for n in nodes)
    for k in range(spec.samples):
        counter, _ = await mst.sync()
        a = np.array([(mst.axes[n].position or 0) / COUNTS_PER_RAD for n in nodes])
        A[k] = a
        if not tripped and stop_margin_deg(a[None, :]) < GUARD_DEG:
            tripped = True
        u = (0.0, 0.0) if tripped else U[k]
        for nid, v in zip(nodes, u):
            mst.send(m.Demand(nid, int(round(float(v))), counter))
        await mst.end_of_period()
        if progress is not None and k % 10 == 0:
            info: dict[str, object] = {}
            if k >= 100 and k % 50 == 0:  # ED on the data so far (a few ms)
                info["estimate"] = _ed_so_far(A[:k + 1], U[:k + 1], dt)
            progress(label, (k + 1) / spec.samples, info)
    if delay:  # what acted over each sample
        U = np.vstack([np.zeros((delay, U.shape[1])), U[:-delay]])
    return U, A, tripped


def _ed_so_far(A: np.ndarray, U: np.ndarray, dt: float) -> tuple[float, ...]:
    reg = STRUCTURES["ED"](samples_from_positions(A, U, dt))
    return tuple(float(v) for v in batch_ls(reg.y, reg.Psi).theta)


@dataclass(frozen=True)
class Estimate:
    """One row of Table 5.3 or 5.4."""

    level: float
    structure: str
    theta: tuple[float, ...]
    ci95: tuple[float, ...]
    condition_number: float
    residual_rms: float

    def as_dict(self) -> dict[str, object]:
        return {"level": self.level, "structure": self.structure, "theta": list(self.theta),
                "ci95": list(self.ci95), "condition_number": self.condition_number,
                "residual_rms": self.residual_rms}


def samples_from_positions(A: np.ndarray, U: np.ndarray, dt: float) -> Samples:
    """Positions only -> W and Acc by the Eq 3-30 filter (once and twice), as section 5.2 does."""
    fs = 1.0 / dt
    W = differentiate(A, fs, CUTOFF_HZ)
    Acc = differentiate(W, fs, CUTOFF_HZ)
    return Samples(A=A, U=U, dt=dt, W=W, Acc=Acc)


def smoothed_positions(A: np.ndarray, dt: float) -> np.ndarray:
    """The positions through the even counterpart of the Eq 3-30 filter (Eq 3-24: the same
    window, length and cut-off, unit gain at DC): what structure PD is given. PD differences the
    positions itself (Eq 4-32); on the raw resolver angles its regressors carry the full noise
    differenced twice, and least squares then shrinks every Θ by a third (errors in the
    regressors), so PD gets the same 30 Hz band as the other five structures."""
    return smooth(A, 1.0 / dt, CUTOFF_HZ)


def estimate_all(run: RunData) -> list[Estimate]:
    """Every structure's batch LS estimate for one run."""
    s = samples_from_positions(run.A, run.U, run.dt)
    s_pd = Samples(A=smoothed_positions(run.A, run.dt), U=run.U, dt=run.dt)
    out = []
    for name, build in STRUCTURES.items():
        reg = build(s_pd if name == "PD" else s)
        r = batch_ls(reg.y, reg.Psi)
        out.append(Estimate(run.spec.level, name, tuple(float(v) for v in r.theta),
                            tuple(float(v) for v in r.ci95), r.cond, r.residual_rms))
    return out


def stepwise(run: RunData, structure: str = "ED") -> np.ndarray:
    """Recursive estimates (Eq 3-20) after every sample (Fig 5.7), shape (samples, 5)."""
    s = samples_from_positions(run.A, run.U, run.dt)
    reg = STRUCTURES[structure](s)
    return rls(reg.y, reg.Psi, reg.groups)


def output_error_deg(theta: Theta, run: RunData) -> float:
    """RMS difference [deg] between the angles measured in ``run`` and those Eq 2-65 with ``theta``
    predicts from the same inputs (free run from rest): how well Θ reproduces the arm's response."""
    return output_errors_deg([theta], run)[0]


def output_errors_deg(thetas: Sequence[Theta], run: RunData) -> list[float]:
    """:func:`output_error_deg` of each Θ of ``thetas``, their free runs simulated together."""
    A_sim = simulate(list(thetas), run.U[:-1], run.dt)
    return [float(np.degrees(np.sqrt(np.mean((A_sim[i] - run.A) ** 2))))
            for i in range(len(thetas))]


def prediction_error(theta: Theta, run: RunData) -> float:
    """RMS [counts] of U - Ψ_VD Θ over ``run``: how far the demands the controller's model (VD, of
    which PD is the positions-only form, errata 14) computes for the measured motion are from the
    demands that produced it. States by the Eq 3-30 filter."""
    reg = vd(samples_from_positions(run.A, run.U, run.dt))
    r = reg.y - reg.Psi @ theta.as_array()
    return float(np.sqrt(np.mean(r**2)))
