"""The plant: lumped parameters, reduction to Eq 2-62/2-65 under ideal commutation, energy balance."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.physical import RigParams, lumped_theta
from hil.plant import Plant
from hil.plant import equations as eq
from hil.plant.motor import Motor
from master.identifiers import Samples, md
from master.models import THETA_TABLE_3_3, Theta, inverse_sc
from tests.plant_oracle import PerPhasePlant

TABLE_3_3 = THETA_TABLE_3_3.as_array()


def test_lumped_theta_1_to_3_within_half_percent_of_table_3_3() -> None:
    """Θ1..Θ3 from the Table 3.1 / Table 2.3 masses, lengths and inertias (errata 4) are
    Table 3.3's within 0.5 %. (Θ4, Θ5 are set from Table 3.3 in hil.physical, so they are
    checked against the simulated response below instead.)"""
    theta = np.array(lumped_theta(RigParams()))
    assert np.all(np.abs(theta[:3] / TABLE_3_3[:3] - 1) < 0.005), theta


def test_joint_friction_is_errata_4s() -> None:
    """P4 and P5 are errata 4's printed 0.321 and 0.240 N m s/rad (to their printed digits)."""
    arm = RigParams().arm
    assert abs(arm.P4 - 0.321) < 0.001 and abs(arm.P5 - 0.240) < 0.001


def ideal_duties(motor: Motor, A: float, u_counts: float, kappa: float) -> tuple[float, float, float]:
    """Ideally commutated phase duties for demand ``u_counts`` (field 90 deg ahead of the rotor)."""
    th = motor.theta_e(A) + math.pi / 2
    v = [kappa * u_counts * math.sin(th - k * 2 * math.pi / 3) for k in range(3)]
    return tuple(0.5 + x / motor.Vs for x in v)  # type: ignore[return-value]


def test_ideal_commutation_motor_is_eq_2_62() -> None:
    """T = Ch U - bh Ȧ (Eq 2-62) for the three-phase motor driven ideally: the plant's motor
    equations (hil/plant/equations.py, Clarke sums) and the per-phase model of the tests."""
    p = dataclasses.replace(RigParams(), rotor_alignment_rad=(0.7, -1.1))
    plant, oracle = Plant(p), PerPhasePlant(p)
    k = plant._k
    mot = plant.motors[0]
    rng = np.random.default_rng(1)
    for _ in range(200):
        A, W, U = rng.uniform(-3, 3), rng.uniform(-5, 5), rng.uniform(-26000, 26000)
        d = ideal_duties(mot, A, U, p.motor.kappa)
        on, ga, gb, _ = eq.drive(d, 0, k[24], k[25])
        T, _ = eq.static_motor(ga, gb, on * k[26], mot.theta_e(A), W)
        ref = p.motor.Ch * U - p.motor.bh * W
        assert T == pytest.approx(ref, rel=1e-9, abs=1e-9)
        T_phases = oracle.motor(0, A, W, 0.0, 0.0, d)[0]
        assert T_phases == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_ideal_commutation_plant_equals_eq_2_65() -> None:
    """The plant's accelerations under ideal commutation satisfy Eq 2-65 with the Θ its physical
    parameters imply: the input that Eq 2-65 infers from the plant's motion is U within 0.5 %."""
    p = RigParams()
    theta = Theta(*lumped_theta(p))
    plant = Plant(p)
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(300):
        A = rng.uniform(-1.2, 1.2, 2)  # inside the hard stops
        W = rng.uniform(-4, 4, 2)
        U = rng.uniform(-26000, 26000, 2)
        d1 = ideal_duties(plant.motors[0], A[0], U[0], p.motor.kappa)
        d2 = ideal_duties(plant.motors[1], A[1], U[1], p.motor.kappa)
        x = [A[0], A[1], W[0], W[1], 0, 0, 0, 0, 0, 0, 0, 0]
        dx = plant._deriv(x, d1, d2)
        acc = np.array(dx[2:4])
        u_model = inverse_sc(theta, A, W, acc)
        worst = max(worst, float(np.max(np.abs(u_model - U) / np.maximum(np.abs(U), 1000.0))))
    assert worst < 0.005, worst


def test_identified_from_the_simulated_response_is_table_3_3() -> None:
    """Run the plant (three-phase motors, ideal commutation, RK4) under held square-wave inputs,
    sample it at 200 Hz and fit Eq 2-65 by MD (exact for held inputs): Θ1..Θ5 of the simulated
    response are Table 3.3's within 0.5 % - Θ4 and Θ5 through the back EMF of the phase model
    and the joint friction together."""
    p = RigParams(resolver_noise_bits=0)
    dut = Plant(p)
    dut.state.A2 = math.radians(45)
    sub, dt = 60, 0.005  # 60 RK4 steps per 5 ms sample
    n = 200
    t = np.arange(n + 1) * dt
    U = np.stack([0.1 * 30720 * np.sign(np.sin(2 * np.pi * 2 * t + 1e-9)),
                  0.05 * 30720 * np.sign(np.sin(2 * np.pi * 3 * t + 1e-9))], axis=1)
    A, W = np.empty((n + 1, 2)), np.empty((n + 1, 2))
    for k in range(n + 1):
        s = dut.state
        A[k], W[k] = (s.A1, s.A2), (s.W1, s.W2)
        if k == n:
            break
        for _ in range(sub):
            s = dut.state
            d1 = ideal_duties(dut.motors[0], s.A1, U[k, 0], p.motor.kappa)
            d2 = ideal_duties(dut.motors[1], s.A2, U[k, 1], p.motor.kappa)
            dut.step(dt / sub, d1, d2)
    q2 = A[:, 1] - A[:, 0]
    assert np.all(np.abs(A[:, 0]) < p.stop_A1_rad[1]) and np.all(np.abs(q2) < p.stop_q2_rad[1])
    reg = md(Samples(A, U, dt, W))
    theta = np.linalg.lstsq(reg.Psi, reg.y, rcond=None)[0]
    assert np.all(np.abs(theta / TABLE_3_3 - 1) < 0.005), theta


@pytest.mark.parametrize("inductance", [False, True])
def test_energy_balance(inductance: bool) -> None:
    """Electrical energy in = ΔKE + ΔE_L + copper loss + friction loss + stop loss (0.1 %)."""
    p = RigParams(inductance=inductance, resolver_noise_bits=0)
    plant = Plant(p)
    ke0 = plant.kinetic_energy()
    h = 2 / 24000
    for k in range(12000):  # 1 s: a rotating field of varying amplitude drives both motors
        t = k * h
        d1 = tuple(0.5 + 0.3 * math.sin(2 * math.pi * 3 * t) * math.sin(40 * t - i * 2.094)
                   for i in range(3))
        d2 = tuple(0.5 + 0.25 * math.sin(30 * t + 1 - i * 2.094) for i in range(3))
        plant.step(h, d1, d2)  # type: ignore[arg-type]
    s = plant.state
    lhs = s.E_in
    rhs = plant.kinetic_energy() - ke0 + plant.inductive_energy() + s.E_cu + s.E_fric + s.E_stop
    assert s.E_in > 10.0
    assert abs(lhs - rhs) / s.E_in < 1e-3


def test_hard_stop_holds_the_arm() -> None:
    """Driven into the stop, the shoulder stays within a degree of it."""
    p = RigParams(resolver_noise_bits=0)
    plant = Plant(p)
    h = 2 / 24000
    for _ in range(24000):
        d1 = ideal_duties(plant.motors[0], plant.state.A1, 26000, p.motor.kappa)
        plant.step(h, d1, None)
    assert math.degrees(plant.state.A1) < math.degrees(p.stop_A1_rad[1]) + 1.0
    assert math.degrees(plant.state.A1) > math.degrees(p.stop_A1_rad[1]) - 0.5


def test_resolver_noise_is_bounded() -> None:
    p = RigParams()
    plant = Plant(p, seed=5)
    reads = np.array([plant.read_resolver(0) for _ in range(5000)])
    r = ((reads + 32768) % 65536) - 32768
    assert r.min() >= -4 and r.max() <= 4 and len(set(r.tolist())) == 9
