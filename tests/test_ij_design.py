"""Eq 5-4 design by pole placement, and the firmware defaults that come from it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from axis_fw.defaults import IJ_DEFAULTS
from master.ij_design import closed_loop_poles, design_axis_ij, nyquist_gain
from master.models import THETA_TABLE_3_3 as T


@pytest.mark.parametrize("ti,tf", [(T.t1, T.t4), (T.t3, T.t5)])
def test_poles_are_critically_damped_at_8hz(ti: float, tf: float) -> None:
    c = design_axis_ij(ti, tf, 1500.0, 8.0)
    poles = np.sort(np.abs(closed_loop_poles(c, ti, tf, 1500.0)))
    zs = math.exp(-2 * math.pi * 8 / 1500)
    assert poles[0] == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(poles[1:], zs, atol=1e-4)
    assert nyquist_gain(c) < 500  # resolver noise is not amplified into the demand
    assert abs(c[0]) < 1  # the controller itself is stable


def test_firmware_defaults_are_the_design() -> None:
    for node, (ti, tf) in {1: (T.t1, T.t4), 2: (T.t3, T.t5)}.items():
        c = design_axis_ij(ti, tf, 1500.0, 8.0)
        d = IJ_DEFAULTS[node]
        assert (d.b1, d.a1, d.a2, d.a3) == pytest.approx(c, rel=1e-9, abs=1e-9)
