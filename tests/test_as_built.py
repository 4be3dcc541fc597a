"""The design and the as-built robot: their lumped Θ against the thesis, and true_theta against an
identification of the plant itself (a second method: least squares on simulated exact states)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hil.physical import RigParams, lumped_theta, true_theta
from hil.plant import Plant
from hil.plant.drive import INTERVAL_S, ideal_duties, square_wave

#: Table 3.3 as printed, and errata 4's digits.
TABLE_3_3 = np.array([213.0, 102.0, 99.0, 877.0, 850.0])
ERRATA_4 = np.array([213.1, 102.4, 99.1, 877.0, 850.0])
#: Tables 5.3 and 5.4, identifier ED (the thesis's best estimates; 5.4 is used for control in 5.3).
TABLE_5_3_ED = np.array([454.83, 214.88, 257.03, 844.36, 844.28])
TABLE_5_4_ED = np.array([432.28, 213.26, 240.40, 822.28, 1073.4])
#: Range of Θ4 over all six identifiers of Tables 5.3 and 5.4.
THETA4_RANGE = (822.28, 946.88)


def test_design_is_the_default_robot() -> None:
    """RigParams.design() is RigParams(), field for field."""
    assert RigParams.design() == RigParams()


def test_design_theta_is_table_3_3() -> None:
    """The design robot's Θ is Table 3.3's printed values within 0.5 % and errata 4's digits within
    0.05 %."""
    th = np.array(true_theta(RigParams.design()))
    assert np.all(np.abs(th / TABLE_3_3 - 1) < 0.005), th
    assert np.all(np.abs(th / ERRATA_4 - 1) < 0.0005), th
    assert true_theta(RigParams.design()) == lumped_theta(RigParams())


def test_as_built_theta_is_near_tables_5_3_and_5_4() -> None:
    """As built: Θ1..Θ3 about twice Table 3.3's (1.9 to 2.2), Θ5 = 1.3 Θ4 (section 5.2), Θ4 inside
    the identifiers' range in Tables 5.3/5.4, and Θ1, Θ2, Θ4, Θ5 within 2 % of Table 5.4's ED row."""
    th = np.array(true_theta(RigParams.as_built()))
    ratio = th[:3] / TABLE_3_3[:3]
    assert np.all((ratio > 1.9) & (ratio < 2.2)), ratio
    assert th[4] / th[3] == pytest.approx(1.3, abs=0.02)
    assert THETA4_RANGE[0] * 0.99 < th[3] < THETA4_RANGE[1]
    sel = [0, 1, 3, 4]
    assert np.all(np.abs(th[sel] / TABLE_5_4_ED[sel] - 1) < 0.02), th
    # Θ3 is the one the causes do not reach: ED's 240 (257 in Table 5.3) is 13 % above; the other
    # identifiers of Table 5.4 find 212..218
    assert abs(th[2] / TABLE_5_4_ED[2] - 1) < 0.15


def identify(p: RigParams, seconds: float, coulomb_regressors: bool,
             levels: tuple[float, float] = (6000.0, 5000.0)) -> np.ndarray:
    """Least squares on Eq 2-65 (errata 1) from a simulated run of the plant (fast path, 12 kHz):
    square-wave demands (1 Hz, 1.5 Hz; section 5.2), ideal commutation per PWM interval, and at
    each interval start the plant's exact A, Ȧ and its acceleration Ä (from the reference
    derivative at that state with the applied duties). Optional columns tanh(Ȧi/w0) estimate the
    Coulomb friction in counts, Tc_i / Ch."""
    plant = Plant(p)
    kappa = p.motor.kappa
    m1, m2 = plant.motors
    u1, u2 = square_wave(levels[0], 1.0), square_wave(levels[1], 1.5, 1.0)
    w0 = p.arm.coulomb_w0_rad_s
    rows1, rows2, ys1, ys2 = [], [], [], []
    n = int(round(seconds / INTERVAL_S))
    for k in range(n):
        s = plant.state
        U1, U2 = u1(s.t_s), u2(s.t_s)
        d1 = ideal_duties(m1, s.A1, U1, kappa)
        d2 = ideal_duties(m2, s.A2, U2, kappa)
        if k % 6 == 0:  # a 2 kHz sample of the exact state
            x = [float(v) for v in s.x[:8]] + [0.0, 0.0, 0.0, 0.0]
            acc1, acc2 = plant._deriv(x, d1, d2)[2:4]
            C, S = np.cos(s.A2 - s.A1), np.sin(s.A2 - s.A1)
            r1 = [acc1, C * acc2 - S * s.W2**2, 0.0, s.W1, 0.0]
            r2 = [0.0, C * acc1 + S * s.W1**2, acc2, 0.0, s.W2]
            if coulomb_regressors:
                r1 += [np.tanh(s.W1 / w0), 0.0]
                r2 += [0.0, np.tanh(s.W2 / w0)]
            rows1.append(r1)
            rows2.append(r2)
            ys1.append(U1)
            ys2.append(U2)
        plant.step(INTERVAL_S, d1, d2)
    X = np.array(rows1 + rows2)
    y = np.array(ys1 + ys2)
    sol, *_ = np.linalg.lstsq(X, y, rcond=None)
    return sol


@pytest.mark.parametrize("robot", ["design", "as_built"])
def test_true_theta_is_what_identification_of_the_plant_finds(robot: str) -> None:
    """Static motor (no inductance), no Coulomb friction: Θ identified from the plant's own motion
    equals true_theta within 1e-6 (Eq 2-65 holds exactly under ideal commutation)."""
    p = RigParams.design() if robot == "design" else RigParams.as_built()
    p = dataclasses.replace(p, inductance=False, resolver_noise_bits=0,
                            arm=dataclasses.replace(p.arm, Tc1=0.0, Tc2=0.0))
    lv = (3000.0, 2000.0) if robot == "design" else (6000.0, 5000.0)
    est = identify(p, 1.0, coulomb_regressors=False, levels=lv)
    assert np.allclose(est, true_theta(p), rtol=1e-6), (est, true_theta(p))


def test_as_built_coulomb_friction_is_identified_beside_theta() -> None:
    """As built without inductance: with tanh(Ȧ/w0) regressors, least squares recovers Θ and the
    Coulomb torques Tc/Ch [counts] (1e-6): friction is outside Θ, as true_theta says."""
    p = dataclasses.replace(RigParams.as_built(), inductance=False, resolver_noise_bits=0)
    est = identify(p, 1.0, coulomb_regressors=True)
    ch = p.motor.Ch
    want = np.array([*true_theta(p), p.arm.Tc1 / ch, p.arm.Tc2 / ch])
    assert np.allclose(est, want, rtol=1e-6), (est, want)


def test_as_built_with_inductance_identifies_near_true_theta() -> None:
    """The as-built default has the winding inductance (τe = D / 2R = 2.6 ms) on, which Eq 2-65
    neglects. Identification on exact states, the Coulomb columns included, still finds Θ1..Θ3
    within 1 % of true_theta (the static model's Θ), but Θ4 and Θ5 about 4 % and 5 % low (measured;
    bound 7 %): the current lags each switch of the square wave by τe, and the friction columns
    absorb part of it. That bias is a property of the as-built robot that Eq 2-65 lacks."""
    p = dataclasses.replace(RigParams.as_built(), resolver_noise_bits=0)
    assert p.inductance
    err = identify(p, 2.0, coulomb_regressors=True)[:5] / np.array(true_theta(p)) - 1
    assert np.all(np.abs(err[:3]) < 0.01), err
    assert np.all((err[3:] < -0.01) & (err[3:] > -0.07)), err
