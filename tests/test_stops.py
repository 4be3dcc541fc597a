"""Every stop of issue 16, fired at the fastest point of movements I-IV in lockstep: 0 hard-stop
contacts in the 2 s after it, and the phases off only at standstill (hil.stops). The power-on
reset, which nothing can brake, is counted. SPEC.md's stop table is the one these runs give."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hil.stops import STANDSTILL_DEG_S, TRIGGERS, StopRun, run_all, spec_rows
from protocol.dictionary import DICTIONARY, Ix

MOVEMENTS = ("I", "II", "III", "IV")
BRAKED = [t for t in TRIGGERS if t != "power_on_reset"]
COUNTS_PER_DEG = 65536 / 360


@pytest.fixture(scope="module")
def runs() -> list[StopRun]:
    # under pytest-xdist the suite's own workers hold the cores: the runs in this one (the same
    # runs either way, hil.parallel); alone, two processes where a core is free
    return run_all(tuple(TRIGGERS), MOVEMENTS, 1 if os.environ.get("PYTEST_XDIST_WORKER") else None)


@pytest.mark.parametrize("trigger", BRAKED)
def test_stop_keeps_the_arm_off_its_hard_stops(runs: list[StopRun], trigger: str) -> None:
    """On each movement at its peak speed (over 130 deg/s on some joint): 0 contacts in 2 s; an
    axis's outputs go off (phases floating) only below the standstill speed; and the arm is at
    standstill within v / 0x6085 of its fastest joint (plus 0.1 s of detection and polls)."""
    dec = float(DICTIONARY.entry(Ix.QUICK_STOP_DECELERATION, 0).default)
    for r in (r for r in runs if r.trigger == trigger):
        assert max(abs(v) for v in r.speed_deg_s) > 130, r
        assert r.contacts == 0, r
        for axis in (0, 1):
            if r.off_s[axis] is not None:
                assert r.speed_at_off_deg_s[axis] < STANDSTILL_DEG_S, (r, axis)
        # the joints are coupled (a braking shoulder pushes the elbow): the arm's bound, from its
        # fastest joint, holds for every joint that came to rest within the watch
        bound = max(abs(v) for v in r.speed_deg_s) * COUNTS_PER_DEG / dec + 0.1
        assert all(t <= bound for t in r.standstill_s if t is not None), r


def test_power_on_reset_is_counted(runs: list[StopRun]) -> None:
    """A power-on reset of axis 1 mid-move floats its phases at once (nothing can brake): the run
    counts the contacts it causes (at least one on every movement: the arm coasts at full speed)."""
    for r in (r for r in runs if r.trigger == "power_on_reset"):
        assert r.off_s[0] == 0.0 and r.speed_at_off_deg_s[0] > 100
        assert r.contacts >= 1, r


def test_spec_stop_table_is_the_measured_one(runs: list[StopRun]) -> None:
    """Every row of the table these runs give (``python -m hil.stops``) is in SPEC.md as is."""
    spec = (Path(__file__).parents[1] / "protocol" / "SPEC.md").read_text()
    for row in spec_rows(runs):
        assert row in spec, row
