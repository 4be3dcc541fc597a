"""Control laws of chapters 4 and 5 that the master runs each sample.

* independent joint control with and without velocity reference (Eqs 4-9..4-15, errata 10);
* feedforward compensation FF (Eq 4-17);
* FDC with model VD (Eqs 4-22..4-28, gains Eq 4-27, errata 11);
* FDC with model PD (Eqs 4-34..4-37 with 3 gains, or Eq 5-2 with 4; gains by errata 12).

Open-loop inverse dynamics (SC, GD, VD, PD) are the model functions of ``master.models``.

Each law is an object with ``demand(...)`` returning U(k) [counts, 2 joints]; the same objects are
used over CAN and in the simulation studies.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from master.models import Theta, coriolis_ratio, four_point_velocity, inverse_pd, inverse_vd

Pair = tuple[float, float]  #: one value per joint (joint 1, joint 2)


def _pair(x: Sequence[float] | np.ndarray) -> Pair:
    return float(x[0]), float(x[1])


def _plus(a: Pair, b: Pair) -> Pair:
    return a[0] + b[0], a[1] + b[1]


def _minus(a: Pair, b: Pair) -> Pair:
    return a[0] - b[0], a[1] - b[1]


def fdc_vd_gains(pole: float) -> tuple[float, float]:
    """Eq 4-27 for a double pole z0: Kp = ½(1 - z0)², Kv = Kp - z0² (errata 11)."""
    kp = 0.5 * (1 - pole) ** 2
    return kp, kp - pole * pole


def pd_gains(pole: float, n: int = 4) -> np.ndarray:
    """Gains K0..K(n-1) so that z^n + K0 z^(n-1) + ... = (z - p)^n (errata 12; Eq 5-2 has n = 4)."""
    coeffs = np.poly([pole] * n)
    return np.asarray(coeffs[1:])


class FdcVd:
    """Full dynamic compensation with model VD (Eq 4-28): needs A(k) and Ȧ(k)."""

    name = "fdc-vd"

    def __init__(self, theta: Theta, dt: float, pole: float = 0.778) -> None:
        self.theta = theta
        self.dt = dt
        self.kp, self.kv = fdc_vd_gains(pole)

    def demand(self, A: np.ndarray, W: np.ndarray, Ad: np.ndarray, Wd: np.ndarray,
               Ad_next: np.ndarray, Wd_next: np.ndarray) -> np.ndarray:
        """U(k) from the state at k and the desired states at k and k+1 (arrays of 2)."""
        E = Ad - A
        Edot = Wd - W
        w_star = Wd_next + self.kv * Edot + (2.0 / self.dt) * self.kp * E  # Eq 4-22
        # Eq 4-28: R = H[Ad(k+1)], S = -H[A(k)]Ȧ(k) + C[A(k), Ad(k+1), Ȧ(k), Ȧd(k+1)] + D[...]
        th = self.theta
        base = inverse_vd(th, A, Ad_next, W, Wd_next, self.dt)
        C1 = math.cos(Ad_next[1] - Ad_next[0])
        H1 = np.array([[th.t1, th.t2 * C1], [th.t2 * C1, th.t3]])
        return np.asarray(base + H1 @ (w_star - Wd_next) / self.dt)


class FdcPd:
    """Full dynamic compensation with model PD: positions only. ``n_gains`` = 3 is Eq 4-34
    (chapter 4), 4 is Eq 5-2 (chapter 5).

    **Held demands** (``make_up_held``). Over a lossy bus a DEMAND can miss its period: the axis
    then holds the demand before it over that period, and says so in the next FEEDBACK or the one
    after (0x2011 bits DEMAND_HELD, DEMAND_HELD_BEFORE; ``demand(..., held=...)``). The arm has
    missed the impulse Δt·ΔU (ΔU = the demand sent - the demand held) and lags the path by the
    position and velocity that impulse would have given it. Fed back through Eq 5-2, that lag would
    be one sudden error sample, which the reference model (four poles at z = 0.6) does not remove
    at once but carries on and amplifies for several periods before it decays. The master knows
    this disturbance, so it cancels it as a known input instead:

    * the next ``make_up_periods`` demands carry the make-up terms that bring the deviation's
      position and velocity back to zero at the end of them, computed in the linear model of the
      deviation H Ä + diag(Θ4, Θ5) Ȧ = U (Eq 2-65 less the Coriolis terms, H at the present A),
      exact over each period for a demand held (:func:`held_demand_make_up`). Two periods would
      be the least that can do it; three share it out, so that each make-up term is smaller and a
      make-up demand that is itself lost (held for one more period) costs less;
    * meanwhile the law sees the measured positions less the deviation that model predicts (and a
      stand-in for a lost FEEDBACK, :meth:`predicted`, includes it), so the Eq 5-2 errors and the
      PD model's history are those of the arm had the demand arrived; what remains (the model's
      own error) is fed back as ever.

    A make-up demand that is itself lost is a held demand like any other: its deficit (what the
    arm should have got, make-up included, less what it got) is made up in turn, by superposition.
    A loss the axis cannot report (both FEEDBACKs after it lost) is left to the feedback. Without a
    held demand nothing changes: the law is Eq 5-2.
    """

    name = "fdc-pd"

    def __init__(self, theta: Theta, dt: float, pole: float = 0.6, n_gains: int = 4,
                 make_up_held: bool = True, make_up_periods: int = 3) -> None:
        self.theta = theta
        self.dt = dt
        self.gains = pd_gains(pole, n_gains)
        self.gains_list: list[float] = self.gains.tolist()
        self.make_up_held = make_up_held
        self.make_up_periods = make_up_periods
        self.reset()

    def reset(self, A0: np.ndarray | None = None) -> None:
        """Start over at rest at ``A0`` [rad] (default 0, 0). The law keeps its state per joint
        as pairs of floats (joint 1, joint 2): a sample's maths on them is that of 2-arrays, bit
        for bit, without an array per scalar."""
        a = (0.0, 0.0) if A0 is None else _pair(A0)
        self.A_hist: deque[Pair] = deque([a] * 4, maxlen=4)  # k..k-3 [rad]
        self.E_hist: deque[Pair] = deque([(0.0, 0.0)] * len(self.gains), maxlen=len(self.gains))
        self._a_star: Pair | None = None
        self._step = 0  #: the sample of the next demand
        #: per recent sample p: the demand sent for it, the demand the arm got as far as the axes
        #: have told, and per joint whether they have told; p = -1 is the zero demand before
        self._sent: dict[int, Pair] = {-1: (0.0, 0.0)}
        self._applied: dict[int, Pair] = {-1: (0.0, 0.0)}
        self._told: dict[int, tuple[bool, bool]] = {-1: (True, True)}
        #: per coming sample: (make-up demand [counts], deviation of the arm from the law's view [rad])
        self._plan: dict[int, tuple[Pair, Pair]] = {}
        self.made_up = 0  #: held demands made up (joint-periods)

    def predicted(self) -> np.ndarray | None:
        """The position the model expects at the next sample: the A*(k+1) the last demand was
        computed to reach (Eq 5-2), plus the deviation of a held demand still being made up; None
        before the first demand. The master stands it in for a FEEDBACK lost on the bus: with the
        model right it is where the arm is."""
        if self._a_star is None:
            return None
        plan = self._plan.get(self._step)
        return np.array(_plus(self._a_star, plan[1]) if plan is not None else self._a_star)

    def demand(self, A: Sequence[float] | np.ndarray, Ad: Sequence[float] | np.ndarray,
               Ad_next: Sequence[float] | np.ndarray, held: Sequence[Sequence[bool]] | None = None,
               told: Sequence[bool] | None = None) -> np.ndarray:
        """U(k) [counts] from the measured A(k), desired A_d(k) and A_d(k+1) [rad].

        ``held`` [2, 2]: the FEEDBACK of A(k) says the axis of joint j held the demand before
        instead of U(k-1) (``held[0, j]``) or instead of U(k-2) (``held[1, j]``); ``told`` [2]:
        which joints' A(k) came in a FEEDBACK (a stand-in tells nothing; default both). None:
        nothing is known held."""
        a = _pair(A)
        n = self._step
        if held is not None and self.make_up_held:
            self._book(n, held, (True, True) if told is None else (bool(told[0]), bool(told[1])), a)
        plan = self._plan.pop(n, None)
        if plan is not None:
            a = _minus(a, plan[1])  # where the arm would be had every demand arrived
        self.A_hist.appendleft(a)
        self.E_hist.appendleft(_minus(_pair(Ad), a))  # E(k), E(k-1), ...
        self._a_star = a_star = self._model_target(_pair(Ad_next))
        h = self.A_hist
        u = inverse_pd(self.theta, a_star, h[0], h[1], h[2], h[3], self.dt)
        if plan is not None:
            u = _plus(u, plan[0])
        self._sent[n] = self._applied[n] = u
        self._told[n] = (False, False)
        for book in (self._sent, self._applied, self._told):
            book.pop(n - 3, None)
        self._step = n + 1
        return np.array(u)

    def _model_target(self, ad_next: Pair) -> Pair:
        """Eq 5-2: A*(k+1) = A_d(k+1) + K0 E(k) + K1 E(k-1) + ... [rad], summed in that order."""
        s1, s2 = ad_next
        for k, e in zip(self.gains_list, self.E_hist):
            s1 = s1 + k * e[0]
            s2 = s2 + k * e[1]
        return s1, s2

    def _book(self, n: int, held: Sequence[Sequence[bool]], told: tuple[bool, bool], A: Pair
              ) -> None:
        """What the FEEDBACKs of sample n tell of the demands for samples n-2 and n-1; plan the
        make-up of each one newly found held."""
        for back, row in ((2, held[1]), (1, held[0])):  # n-2 first: it is what a held n-1 held
            p = n - back
            if p not in self._sent or p - 1 not in self._applied:
                continue
            was = self._told[p]
            self._told[p] = (was[0] or told[0], was[1] or told[1])
            before, applied = self._applied[p - 1], self._applied[p]
            got = tuple(before[j] if told[j] and not was[j] and row[j] else applied[j]
                        for j in range(2))
            deficit = (applied[0] - got[0], applied[1] - got[1])
            self._applied[p] = got  # type: ignore[assignment]
            if deficit == (0.0, 0.0):
                continue
            self.made_up += (deficit[0] != 0.0) + (deficit[1] != 0.0)
            self._plan_make_up(n, back, deficit, A)

    def _plan_make_up(self, n: int, back: int, deficit: Pair, A: Pair) -> None:
        """Add the make-up of ``deficit`` [counts], learnt ``back`` periods late, to the plan of
        the coming samples (:func:`held_demand_make_up`, H at the measured A [rad])."""
        th = self.theta
        c = math.cos(A[1] - A[0])
        H = np.array([[th.t1, th.t2 * c], [th.t2 * c, th.t3]])
        for i, (du, dx) in enumerate(held_demand_make_up(H, np.array([th.t4, th.t5]), self.dt,
                                                         np.array(deficit), back,
                                                         self.make_up_periods)):
            u0, x0 = self._plan.get(n + i, ((0.0, 0.0), (0.0, 0.0)))
            self._plan[n + i] = (_plus(u0, _pair(du)), _plus(x0, _pair(dx)))


def held_demand_make_up(H: np.ndarray, friction: np.ndarray, dt: float, deficit: np.ndarray,
                        late: int, periods: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    """The make-up of a demand short by ``deficit`` [counts] over one period, learnt ``late``
    periods after that period began: per sample from now on, (the demand to add [counts], the
    deviation of the arm at that sample [rad]), ``periods`` of them, so that the deviation's
    position and velocity are zero at the sample after the last (of the demands that do so, the
    least in the least-squares sense; with two periods they are the only ones).

    The deviation model is H ẍ + diag(friction) ẋ = u with u held over each period (zero-order
    hold, exact through the matrix exponential); the arm is on the path when the period begins."""
    from scipy import linalg  # here: SciPy costs a second to import, which most runs need not pay

    Ac = np.zeros((6, 6))
    Ac[0:2, 2:4] = np.eye(2)
    Ac[2:4, 2:4] = -np.linalg.solve(H, np.diag(friction))
    Ac[2:4, 4:6] = np.linalg.inv(H)
    E = linalg.expm(Ac * dt)
    Phi, Gam = E[:4, :4], E[:4, 4:]
    s = Gam @ -np.asarray(deficit, dtype=float)  # (x, ẋ) at the end of the period held
    for _ in range(late - 1):
        s = Phi @ s
    N = periods
    G = np.hstack([np.linalg.matrix_power(Phi, N - 1 - i) @ Gam for i in range(N)])
    u = np.linalg.lstsq(G, -(np.linalg.matrix_power(Phi, N) @ s), rcond=None)[0].reshape(N, 2)
    out = []
    for i in range(N):
        out.append((u[i], s[:2].copy()))
        s = Phi @ s + Gam @ u[i]
    return out


def velocity_from_positions(hist: deque[np.ndarray], dt: float) -> np.ndarray:
    """Four-point velocity (Eq 4-32) of the newest sample in a k, k-1, k-2, k-3 history."""
    return np.asarray(four_point_velocity(hist[0], hist[1], hist[2], hist[3], dt))


# ----------------------------------------------------------------- independent joint control (4.3)
def ij_alphas(theta_inertia: float, theta_friction: float, dt: float) -> tuple[float, float]:
    """Eq 4-8: α_i1, α_i2 of the decoupled joint model Ȧ(z) = α2/(z + α1) U(z)."""
    den = 2 * theta_inertia + dt * theta_friction
    return (-2 * theta_inertia + dt * theta_friction) / den, 2 * dt / den


def ij_gains(theta_inertia: float, theta_friction: float, dt: float, z1: float = 0.778,
             z2: float | None = None) -> tuple[float, float]:
    """Eq 4-15: (Kp, Kv) placing the poles at z1, z2 (Table 4.1 for z1 = z2 = 0.778, 5 ms)."""
    z2 = z1 if z2 is None else z2
    a1, a2 = ij_alphas(theta_inertia, theta_friction, dt)
    kp = (z1 * z2 - (z1 + z2) + 1) / (2 * a2)
    kv = (1 - (z1 + z2) - z1 * z2 - 2 * a1) / (2 * a2)
    return kp, kv


class IndependentJoint:
    """Eqs 4-9 / 4-10 (errata 10): U = (2/Δt) Kp (A_d - A) + Kv (Ȧ_d - Ȧ) with velocity reference,
    or U = (2/Δt) Kp (A_d - A) - Kv Ȧ without."""

    name = "ij"

    def __init__(self, theta: Theta, dt: float, pole: float = 0.778,
                 velocity_reference: bool = True) -> None:
        g1 = ij_gains(theta.t1, theta.t4, dt, pole)
        g2 = ij_gains(theta.t3, theta.t5, dt, pole)
        self.kp = np.array([g1[0], g2[0]])
        self.kv = np.array([g1[1], g2[1]])
        self.dt = dt
        self.velocity_reference = velocity_reference

    def demand(self, A: np.ndarray, W: np.ndarray, Ad: np.ndarray, Wd: np.ndarray) -> np.ndarray:
        wref = Wd if self.velocity_reference else 0.0 * Wd
        return np.asarray((2.0 / self.dt) * self.kp * (Ad - A) + self.kv * (wref - W))


def feedforward_coupling(theta: Theta, Ad0: np.ndarray, Ad1: np.ndarray, Wd0: np.ndarray,
                         Wd1: np.ndarray, dt: float) -> np.ndarray:
    """Eq 4-17b: the coupling (Θ2) terms of model VD evaluated on the desired trajectory."""
    C0 = math.cos(Ad0[1] - Ad0[0])
    C1 = math.cos(Ad1[1] - Ad1[0])
    r = float(np.asarray(coriolis_ratio(Ad0[None, :], Ad1[None, :]))[0])
    c = 0.5 * theta.t2 * (Wd1[0] * Wd0[1] + Wd0[0] * Wd1[1]) * r
    u1 = theta.t2 * (C1 * Wd1[1] - C0 * Wd0[1]) / dt - c
    u2 = theta.t2 * (C1 * Wd1[0] - C0 * Wd0[0]) / dt + c
    return np.array([u1, u2])


class Feedforward:
    """FF, Eq 4-17: U = U_f + Kv Ė + (2/Δt) Kp E, the IJ servo plus off-line coupling terms."""

    name = "ff"

    def __init__(self, theta: Theta, dt: float, pole: float = 0.778) -> None:
        self.theta = theta
        self.dt = dt
        self.ij = IndependentJoint(theta, dt, pole, velocity_reference=True)

    def demand(self, A: np.ndarray, W: np.ndarray, Ad: np.ndarray, Wd: np.ndarray,
               Ad_next: np.ndarray, Wd_next: np.ndarray) -> np.ndarray:
        uf = feedforward_coupling(self.theta, Ad, Ad_next, Wd, Wd_next, self.dt)
        return np.asarray(uf + self.ij.demand(A, W, Ad, Wd))
