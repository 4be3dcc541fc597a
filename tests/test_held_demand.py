"""A DEMAND lost on the bus: the axis holds the one before and says so (0x2011 bits 4 and 5), and
the master's FDC makes up the impulse the arm missed (``master.control.FdcPd``).

The firmware's side is checked frame by frame in ``tests/test_node_frames.py``; here the master's:
the make-up against a closed form and against an integration of its own model, and the law on a
simulated arm (Eq 2-53 in Θ, Coriolis terms included, the demand applied 1.67 ms after the sample
as the rig does), where demands are held as the firmware holds them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from master.control import FdcPd, held_demand_make_up
from master.kinematics import tip_error_mm
from master.models import THETA_TABLE_3_3 as TH
from master.trajectories import MOVEMENTS, cycloid

DT = 0.01
H = np.array([[213.0, 80.0], [80.0, 99.0]])  # an inertia matrix [counts s²/rad] (Θ1, Θ2 C, Θ3)
DEFICIT = np.array([400.0, -1200.0])  # [counts]


@pytest.mark.parametrize("late", [1, 2, 3])
def test_make_up_of_a_double_integrator(late: int) -> None:
    """Without friction, over two periods: H ẍ = u. In units of H⁻¹ΔU Δt (velocity) and
    H⁻¹ΔU Δt² (position), a demand short by ΔU over one period leaves ẋ = -1 and x = -1/2 at its
    end, x = -(L - 1/2) L - 1 periods later. The make-up a, b (in units of ΔU) must bring
    ẋ: -1 + a + b = 0 and x: x + 2ẋ + 3a/2 + b/2 = 0, so a = L + 1, b = -L, and the deviation one
    period into the make-up is x + ẋ + a/2 = -L/2."""
    (a, x0), (b, x1) = held_demand_make_up(H, np.zeros(2), DT, DEFICIT, late, periods=2)
    unit = np.linalg.solve(H, DEFICIT) * DT ** 2
    assert np.allclose(a, (late + 1) * DEFICIT, rtol=1e-9)
    assert np.allclose(b, -late * DEFICIT, rtol=1e-9)
    assert np.allclose(x0, -(late - 0.5) * unit, rtol=1e-9)
    assert np.allclose(x1, -0.5 * late * unit, rtol=1e-9)


def _integrate(H: np.ndarray, friction: np.ndarray, inputs: list[np.ndarray], steps: int = 200
               ) -> list[tuple[np.ndarray, np.ndarray]]:
    """H ẍ + F ẋ = u by RK4, u held over each period; (x, ẋ) at the end of each period."""
    F = np.diag(friction)
    x, v = np.zeros(2), np.zeros(2)
    h = DT / steps
    out = []
    for u in inputs:
        def f(v: np.ndarray, u: np.ndarray = u) -> np.ndarray:
            return np.asarray(np.linalg.solve(H, u - F @ v))
        for _ in range(steps):
            k1x, k1v = v, f(v)
            k2x, k2v = v + h / 2 * k1v, f(v + h / 2 * k1v)
            k3x, k3v = v + h / 2 * k2v, f(v + h / 2 * k2v)
            k4x, k4v = v + h * k3v, f(v + h * k3v)
            x = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out.append((x, v))
    return out


@pytest.mark.parametrize("late,periods", [(1, 3), (2, 3), (1, 2), (2, 4)])
def test_make_up_puts_the_arm_back_on_its_path(late: int, periods: int) -> None:
    """With friction (Θ4, Θ5): integrating the deviation model step by step, the demand held, the
    periods until it is known, then the make-up, the deviation at each sample is the one the
    make-up predicts, and at the end position and velocity are back to zero (against the
    deviation the missed impulse alone would leave by then)."""
    friction = np.array([TH.t4, TH.t5])
    plan = held_demand_make_up(H, friction, DT, DEFICIT, late, periods)
    assert len(plan) == periods
    inputs = [-DEFICIT] + [np.zeros(2)] * (late - 1) + [u for u, _ in plan]
    states = _integrate(H, friction, inputs)
    for i, (_, x_pred) in enumerate(plan):
        assert np.allclose(states[late - 1 + i][0], x_pred, rtol=1e-6, atol=1e-12)
    x_end, v_end = states[-1]
    x_free, v_free = _integrate(H, friction, inputs[:late] + [np.zeros(2)] * periods)[-1]
    assert np.all(np.abs(x_end) < 1e-6 * np.abs(x_free).max())
    assert np.all(np.abs(v_end) < 1e-6 * np.abs(v_free).max())


# ------------------------------------------------------------------ the law on a simulated arm
SUB = 24  #: integration steps per period
DELAY = 4  #: the demand takes effect this many of them after the sample (1.67 ms, as in the rig)


def _accelerations(A: np.ndarray, W: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Eq 2-53 divided by Ch (Eq 2-65) in Θ of Table 3.3, written out here."""
    c, s = math.cos(A[1] - A[0]), math.sin(A[1] - A[0])
    M = np.array([[TH.t1, TH.t2 * c], [TH.t2 * c, TH.t3]])
    rhs = np.array([U[0] + TH.t2 * s * W[1] ** 2 - TH.t4 * W[0],
                    U[1] - TH.t2 * s * W[0] ** 2 - TH.t5 * W[1]])
    return np.asarray(np.linalg.solve(M, rhs))


def _movement(lost: set[tuple[int, int]], make_up: bool, feedback_lost: frozenset = frozenset(),
              n: int = 70) -> float:
    """Movement I under FDC-PD; a DEMAND (sample, joint) in ``lost`` is held as the axis holds
    it, and the next two FEEDBACKs say so (bits 4, 5) unless they are in ``feedback_lost``, where
    the master stands the law's prediction in. Max tip error [mm] of the arm."""
    mv = MOVEMENTS[0]
    target = np.radians(mv.target_deg)

    def des(k: int) -> np.ndarray:
        return np.array([cycloid(k * DT, 0.0, float(target[j]), mv.duration_s)[0] for j in range(2)])

    law = FdcPd(TH, DT, 0.6, make_up_held=make_up)
    law.reset(np.zeros(2))
    A, W = np.zeros(2), np.zeros(2)
    in_force = np.zeros(2)
    held: dict[int, np.ndarray] = {}
    worst = 0.0
    h = DT / SUB
    none = np.zeros(2, dtype=bool)
    for k in range(n):
        told = np.array([(k, j) not in feedback_lost for j in range(2)])
        guess = law.predicted()
        seen = A if guess is None else np.where(told, A, guess)
        bits = np.array([held.get(k - 1, none) & told, held.get(k - 2, none) & told])
        U = law.demand(seen, des(k), des(k + 1), bits, told)
        worst = max(worst, float(tip_error_mm(des(k)[0], des(k)[1], A[0], A[1])))
        held[k] = np.array([(k, j) in lost for j in range(2)])
        new = np.where(held[k], in_force, U)
        for i in range(SUB):
            if i == DELAY:
                in_force = new
            k1a, k1w = W, _accelerations(A, W, in_force)
            k2a, k2w = W + h / 2 * k1w, _accelerations(A + h / 2 * k1a, W + h / 2 * k1w, in_force)
            k3a, k3w = W + h / 2 * k2w, _accelerations(A + h / 2 * k2a, W + h / 2 * k2w, in_force)
            k4a, k4w = W + h * k3w, _accelerations(A + h * k3a, W + h * k3w, in_force)
            A = A + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
            W = W + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
    return worst


#: elbow DEMANDs lost in a burst during the acceleration (two in a row among them), one shoulder's
LOST = {(14, 1), (15, 1), (18, 1), (22, 1), (24, 1), (26, 0)}


@pytest.fixture(scope="module")
def fault_free() -> float:
    return _movement(set(), make_up=True)


def test_held_demands_made_up(fault_free: float) -> None:
    """Left to the Eq 5-2 feedback, the held demands more than double the tip error of the
    fault-free run; made up, they leave it within a tenth of it."""
    without = _movement(LOST, make_up=False)
    made_up = _movement(LOST, make_up=True)
    assert without > 2.0 * fault_free
    assert made_up < 1.1 * fault_free


def test_held_demands_reported_late(fault_free: float) -> None:
    """The FEEDBACK after a held demand lost too: the master learns it one period late (bit 5) and
    still makes it up, the lost FEEDBACKs stood in for by the prediction."""
    lost_fb = frozenset({(15, 1), (19, 1), (23, 0), (23, 1)})
    without = _movement(LOST, make_up=False, feedback_lost=lost_fb)
    made_up = _movement(LOST, make_up=True, feedback_lost=lost_fb)
    assert made_up < 0.75 * without
    assert made_up < 2.0 * fault_free


def test_nothing_held_nothing_changes() -> None:
    """Without a held demand the law is Eq 5-2: the same demands, bit for bit, as with the make-up
    switched off (fault-free runs are unchanged)."""
    rng = np.random.default_rng(1)
    laws = [FdcPd(TH, DT, make_up_held=on) for on in (True, False)]
    for law in laws:
        law.reset(np.zeros(2))
    for _ in range(30):
        A, Ad, Ad1 = (rng.normal(scale=0.1, size=2) for _j in range(3))
        u_on = laws[0].demand(A, Ad, Ad1, np.zeros((2, 2), dtype=bool), np.ones(2, dtype=bool))
        u_off = laws[1].demand(A, Ad, Ad1)
        assert np.array_equal(u_on, u_off)
        assert np.array_equal(laws[0].predicted(), laws[1].predicted())
    assert laws[0].made_up == 0
