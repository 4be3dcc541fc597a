"""Models and regressors: inverse dynamics = regressor × Θ; finite at ΔA1 = ΔA2; trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from master.control import ij_gains
from master.identifiers import STRUCTURES, Samples, ed, md
from master.models import (
    THETA_TABLE_3_3,
    coriolis_ratio,
    dissipation,
    energy,
    four_point_velocity,
    inverse_gd,
    inverse_pd,
    inverse_sc,
    inverse_vd,
    momentum,
)
from master.trajectories import cubic, cycloid, splined_cubic

TH = THETA_TABLE_3_3
DT = 0.005


@pytest.fixture
def data() -> Samples:
    rng = np.random.default_rng(0)
    n = 40
    A = np.cumsum(rng.normal(0, 0.01, (n, 2)), axis=0) + [0.0, 0.7]
    W = rng.normal(0, 2, (n, 2))
    Acc = rng.normal(0, 30, (n, 2))
    U = rng.normal(0, 5000, (n, 2))
    return Samples(A, U, DT, W, Acc)


def test_table_4_1_gains_to_the_printed_digits() -> None:
    """Eq 4-15 with z = 0.778 at 5 ms: Kp1 1.061e3, Kv1 1.717e4, Kp2 0.498e3, Kv2 0.763e4."""
    kp1, kv1 = ij_gains(TH.t1, TH.t4, DT)
    kp2, kv2 = ij_gains(TH.t3, TH.t5, DT)
    assert (round(kp1 / 1e3, 3), round(kv1 / 1e4, 3)) == (1.061, 1.717)
    assert (round(kp2 / 1e3, 3), round(kv2 / 1e4, 3)) == (0.498, 0.763)
    assert (round(kp1, 1), round(kv1), round(kp2, 1), round(kv2)) == (1060.6, 17172, 498.4, 7632)


def test_sc_inverse_is_regressor_times_theta(data: Samples) -> None:
    reg = STRUCTURES["SC"](data)
    u = inverse_sc(TH, data.A, data.W, data.Acc)
    assert np.allclose(reg.Psi @ TH.as_array(), u.reshape(-1))


def test_gd_inverse_is_regressor_times_theta(data: Samples) -> None:
    reg = STRUCTURES["GD"](data)
    assert data.W is not None
    u = inverse_gd(TH, data.A[:-1], data.W[:-1], data.W[1:], DT)
    assert np.allclose(reg.Psi @ TH.as_array(), u.reshape(-1))


def test_vd_inverse_is_regressor_times_theta(data: Samples) -> None:
    reg = STRUCTURES["VD"](data)
    assert data.W is not None
    u = inverse_vd(TH, data.A[:-1], data.A[1:], data.W[:-1], data.W[1:], DT)
    assert np.allclose(reg.Psi @ TH.as_array(), u.reshape(-1))


def test_pd_inverse_is_regressor_times_theta(data: Samples) -> None:
    reg = STRUCTURES["PD"](data)
    A = data.A
    k = np.arange(3, len(A) - 1)
    u = inverse_pd(TH, A[k + 1], A[k], A[k - 1], A[k - 2], A[k - 3], DT)
    assert np.allclose(reg.Psi @ TH.as_array(), u.reshape(-1))


@pytest.mark.parametrize("horizon", [1, 5])
def test_md_regressor_is_the_momentum_difference(data: Samples, horizon: int) -> None:
    """Eq 2-77c/3-5: Ψ Θ is M(k+m) - M(k)."""
    assert data.W is not None
    reg = md(data, horizon)
    M = momentum(TH, data.A, data.W)
    assert np.allclose(reg.Psi @ TH.as_array(), M[horizon:] - M[:-horizon])


@pytest.mark.parametrize("horizon", [1, 5])
def test_ed_regressor_is_the_energy_difference_plus_dissipation(data: Samples, horizon: int) -> None:
    """Eq 2-77d/3-6: Ψ Θ is E(k+m) - E(k) + the trapezoid dissipation between."""
    assert data.W is not None
    reg = ed(data, horizon)
    E = energy(TH, data.A, data.W)
    diss = dissipation(TH, data.W[:-1], data.W[1:], DT)
    cd = np.concatenate([[0], np.cumsum(diss)])
    ref = E[horizon:] - E[:-horizon] + cd[horizon:] - cd[:-horizon]
    assert np.allclose(reg.Psi @ TH.as_array(), ref)


def test_vd_and_pd_are_finite_when_the_joints_move_in_lockstep() -> None:
    """ΔA1 = ΔA2 (at rest, or moving together) makes Eq 2-79's r 0/0; errata 2's form is finite."""
    A0 = np.array([[0.3, 1.1]])
    for shift in (0.0, 0.01):
        A1 = A0 + shift
        W = np.array([[0.0, 0.0]]) if shift == 0 else np.array([[2.0, 2.0]])
        u = inverse_vd(TH, A0, A1, W, W, DT)
        assert np.all(np.isfinite(u))
        assert np.allclose(coriolis_ratio(A0, A1), np.sin(0.8))
        u_pd = inverse_pd(TH, A1[0], A0[0], A0[0] - shift, A0[0] - 2 * shift, A0[0] - 3 * shift, DT)
        assert np.all(np.isfinite(u_pd))
    rest = inverse_pd(TH, A0[0], A0[0], A0[0], A0[0], A0[0], DT)
    assert np.allclose(rest, 0.0)  # a resting arm needs no input (errata 14's G5 sign)


def test_vd_tends_to_sc_for_small_steps() -> None:
    """VD's Coriolis term (errata 2) reproduces Eq 2-65's in the limit Δt -> 0."""
    A, W, Acc = np.array([0.2, 1.0]), np.array([1.5, -2.0]), np.array([10.0, -5.0])
    dt = 1e-6
    A1 = A + W * dt + 0.5 * Acc * dt**2
    W1 = W + Acc * dt
    u_vd = inverse_vd(TH, A[None], A1[None], W[None], W1[None], dt)[0]
    u_sc = inverse_sc(TH, (A + A1) / 2, (W + W1) / 2, Acc)
    assert np.allclose(u_vd, u_sc, rtol=1e-4)


def test_four_point_formula_is_exact_for_cubics() -> None:
    t = np.array([0.0, -1, -2, -3]) * DT
    f = 2 + 3 * t - 4 * t**2 + 5 * t**3
    assert four_point_velocity(f[0], f[1], f[2], f[3], DT) == pytest.approx(3.0, rel=1e-9)


def test_splined_cubic_is_c2_continuous_and_ends_at_rest() -> None:
    """Errata 13: position, velocity and acceleration continuous; peak acc = cubic's 6δ/t²."""
    tr, delta = 0.45, 1.3
    for tk in (tr / 3, 2 * tr / 3):
        eps = 1e-9
        lo = splined_cubic(np.array([tk - eps]), 0.0, delta, tr)
        hi = splined_cubic(np.array([tk + eps]), 0.0, delta, tr)
        for a, b in zip(lo, hi):
            assert a[0] == pytest.approx(b[0], abs=1e-5)
    t = np.linspace(0, tr, 4501)
    p, v, a = splined_cubic(t, 0.0, delta, tr)
    assert p[0] == 0 and p[-1] == pytest.approx(delta)
    assert v[0] == 0 and abs(v[-1]) < 1e-9 and abs(a[0]) < 1e-9 and abs(a[-1]) < 1e-9
    assert np.max(np.abs(np.diff(a))) < 0.01 * np.max(np.abs(a))  # no jump anywhere
    assert np.max(np.abs(a)) == pytest.approx(6 * delta / tr**2, rel=1e-3)
    # velocity is the derivative of position
    assert np.allclose(np.gradient(p, t), v, atol=1e-3 * np.max(np.abs(v)))


def test_cubic_and_cycloid_end_points() -> None:
    p, v, _ = cubic(np.array([0.0, 0.45]), 0.1, 1.0, 0.45)
    assert np.allclose(p, [0.1, 1.1]) and np.allclose(v, 0)
    p, v, a = cycloid(np.array([0.0, 0.3, 0.6]), 0.0, 1.0, 0.6)
    assert np.allclose(p, [0, 0.5, 1]) and v[1] == pytest.approx(2 / 0.6)
    # errata 17: peak acceleration of the cycloid is 2π δ / t_f²
    t = np.linspace(0, 0.72, 7201)
    _, _, acc = cycloid(t, 0.0, np.radians(150), 0.72)
    assert np.degrees(np.max(acc)) == pytest.approx(1818, rel=1e-3)
