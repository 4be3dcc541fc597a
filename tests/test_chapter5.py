"""The pieces of the chapter-5 job: phase choice, identification from positions, selection, IJ
candidates; and the identification over CAN on the design robot (issue 9, acceptance 5)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.chapter5_session import run_chapter5_session
from hil.physical import RigParams, true_theta
from hil.session import SessionConfig
from master import ij_tuning
from master.chapter5 import Chapter5Config, select
from master.experiment import ExperimentConfig
from master.identify_over_can import (
    RUNS,
    ExcitationSpec,
    RunData,
    choose_phase,
    estimate_all,
    simulate,
    square_inputs,
    stop_margin_deg,
)
from master.ij_design import closed_loop_poles, design_axis_ij
from master.models import THETA_TABLE_3_3, Theta

TRUE_AS_BUILT = Theta(*true_theta(RigParams.as_built()))


def _run(theta: Theta, spec: ExcitationSpec, phase: float, dt: float = 0.01) -> RunData:
    U = square_inputs(spec.level, spec.samples, dt, phase)
    A = simulate(theta, U[None, :-1], dt)[0]
    return RunData(spec, phase, 0.0, dt, U, A)


def test_square_inputs_are_thesis_square_waves() -> None:
    """Level on both joints, 1 Hz and 1.5 Hz, joint 2 delayed by the phase."""
    dut = square_inputs(5000.0, 400, 0.01, 0.25)
    assert set(np.unique(dut)) == {-5000.0, 5000.0}
    assert np.all(dut[:50, 0] == 5000) and np.all(dut[50:100, 0] == -5000)
    flips = np.flatnonzero(np.diff(dut[:, 1]))
    assert set(np.diff(flips)) <= {33, 34}  # half of 1/1.5 Hz at 100 Hz


def test_phase_choice_keeps_the_model_away_from_the_stops() -> None:
    """The chosen phase has the largest predicted margin; the phase matters (some candidates hit a
    stop); an excitation that cannot stay clear is refused."""
    phase, margin, margins = choose_phase(TRUE_AS_BUILT, RUNS[1], 0.01)
    assert margin == max(margins) >= 10.0
    assert min(margins) < 0.0
    U = square_inputs(RUNS[1].level, RUNS[1].samples, 0.01, phase)
    assert float(stop_margin_deg(simulate(TRUE_AS_BUILT, U[None], 0.01))[0]) == pytest.approx(margin)
    with pytest.raises(ValueError, match="no phase shift"):
        choose_phase(TRUE_AS_BUILT, ExcitationSpec(20000.0, 400), 0.01)


def test_structures_recover_theta_from_model_positions() -> None:
    """Positions of the master's own model (no noise), through the Eq 3-30 filter at 100 Hz: VD
    within 5 %, every structure within 15 % (the filter's band limit biases the others)."""
    ests = {e.structure: e for e in estimate_all(_run(TRUE_AS_BUILT, RUNS[1], 8 / 24))}
    assert set(ests) == {"MD", "ED", "SC", "GD", "VD", "PD"}
    truth = TRUE_AS_BUILT.as_array()
    for name, e in ests.items():
        err = np.max(np.abs(np.array(e.theta) / truth - 1))
        assert err < (0.05 if name == "VD" else 0.15), (name, e.theta)
        assert all(c > 0 for c in e.ci95)


def test_selection_takes_the_best_cross_validated_prediction() -> None:
    """Between the true Θ and one 20 % off, the rule takes the true one; non-positive Θ are no
    candidates."""
    runs = [_run(TRUE_AS_BUILT, RUNS[0], 5 / 24), _run(TRUE_AS_BUILT, RUNS[1], 8 / 24)]
    ests = estimate_all(runs[1])
    good = next(e for e in ests if e.structure == "VD")
    bad = dataclasses.replace(next(e for e in ests if e.structure == "ED"),
                              theta=tuple(1.2 * v for v in TRUE_AS_BUILT.as_array()))
    neg = dataclasses.replace(next(e for e in ests if e.structure == "SC"),
                              theta=(-1.0, 1.0, 1.0, 1.0, 1.0))
    dut = select([good, bad, neg], runs)
    assert dut.structure == "VD"
    assert set(dut.prediction_rms) == {"VD", "ED"}
    assert dut.prediction_rms["VD"] < dut.prediction_rms["ED"]


def test_ij_candidate_with_unit_damping_is_the_8_hz_design() -> None:
    """ζ = 1 at 8 Hz is master.ij_design's triple pole; ζ > 1 places two real poles and the rest."""
    ti, tf = TRUE_AS_BUILT.t1, TRUE_AS_BUILT.t4
    assert ij_tuning.candidate(ti, tf, 8.0, 1.0) == pytest.approx(design_axis_ij(ti, tf, 1500.0, 8.0))
    poles = np.sort(np.abs(closed_loop_poles(ij_tuning.candidate(ti, tf, 6.0, 1.3), ti, tf)))
    w = 2 * math.pi * 6.0 / 1500.0
    want = np.sort([0.0, math.exp(-w), math.exp(-w * (1.3 + math.sqrt(0.69))),
                    math.exp(-w * (1.3 - math.sqrt(0.69)))])
    assert poles == pytest.approx(want, abs=1e-6)
    assert max(ij_tuning.DAMPING) >= min(ij_tuning.DAMPING) >= 1.0  # section 4.3
    assert max(ij_tuning.NATURAL_HZ) <= 8.0


def test_design_robot_is_identified_within_5_percent_of_table_3_3() -> None:
    """Issue 9, acceptance 5: over CAN, from resolver positions only, the selected Θ of the design
    robot is within 5 % of Table 3.3; no hard stop touched (no IJ tuning, no movements here)."""
    cfg = SessionConfig(params=RigParams.design())
    ch5 = Chapter5Config(experiment=ExperimentConfig(movements=()), tune_ij=False)
    out = run_chapter5_session(cfg, ch5)
    sel = out.result.selection
    assert sel is not None
    err = np.abs(np.array(sel.theta) / THETA_TABLE_3_3.as_array() - 1)
    assert np.all(err < 0.05), (sel.structure, sel.theta)
    assert out.hard_stop_contacts == 0
    assert [r.spec.samples for r in out.result.runs] == [400, 1000]
    assert not any(r.guard_tripped for r in out.result.runs)


def test_rig_counts_hard_stop_contacts() -> None:
    """The rig counts each entry into a hard stop (A1 beyond ±175°, or q2 = A2 - A1 beyond ±165°)
    once, and nothing while the arm is clear of the stops."""
    import can

    from hil.buses import fresh_virtual_channel
    from hil.rig import Rig

    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
    try:
        dut = Rig(buses, RigParams.design())
        dut.run_for(0.05)
        assert dut.hard_stop_contacts == 0
        x = dut.plant.state.x
        x[0], x[1] = math.radians(176.0), math.radians(176.0)  # A1 in its stop, q2 = 0
        dut.run_for(0.05)
        assert dut.hard_stop_contacts == 1
        x = dut.plant.state.x
        x[0], x[1], x[2], x[3] = 0.0, math.radians(-170.0), 0.0, 0.0  # q2 in its stop
        dut.run_for(0.05)
        assert dut.hard_stop_contacts == 2
    finally:
        for b in buses:
            b.shutdown()


def test_output_errors_simulated_together_are_those_simulated_one_by_one() -> None:
    """``output_errors_deg`` simulates several Θ in one batch: each value is exactly that of
    ``output_error_deg`` for its Θ alone, and of the RMS of a free run of ``simulate`` with that
    Θ alone (the per-run reference)."""
    from master.identify_over_can import RunData, output_error_deg, output_errors_deg, simulate

    dt = 0.01
    U = square_inputs(5000.0, 120, dt, 0.25)
    A = simulate(THETA_TABLE_3_3.scaled(1.7), U, dt)[0][:-1]
    run = RunData(RUNS[0], 0.25, 30.0, dt, U, A)
    thetas = [THETA_TABLE_3_3, THETA_TABLE_3_3.scaled(1.5), THETA_TABLE_3_3.scaled(2.0)]
    together = output_errors_deg(thetas, run)
    alone = [output_error_deg(th, run) for th in thetas]
    by_hand = [float(np.degrees(np.sqrt(np.mean((simulate(th, U[None, :-1], dt)[0] - A) ** 2))))
               for th in thetas]
    assert together == alone == by_hand
    assert together[0] > together[2] > 0  # the wrong Θ is farther off
