"""Factory defaults of the axis parameters (the object dictionary's initial values)."""

from __future__ import annotations

from axis_fw.local_control import IjCoefficients

#: Eq 5-4 coefficients per node id: ``master.ij_design.design_axis_ij`` at 1.5 kHz (triple pole
#: at 8 Hz, one at the origin, so a3 = 0) for the design data of Table 3.3 (joint 1: Θ1 = 213,
#: Θ4 = 877; joint 2: Θ3 = 99, Θ5 = 850). Checked by tests/test_ij_design.py. Nodes 3 and 4
#: (wrist, not modelled) reuse joint 2's.
IJ_DEFAULTS: dict[int, IjCoefficients] = {
    1: IjCoefficients(b1=0.9053670227034978, a1=137.14857659996028, a2=-135.50183786574414, a3=0.0),
    2: IjCoefficients(b1=0.9082017671932742, a1=58.174197199176064, a2=-57.407671507882036, a3=0.0),
}

#: |demand| limit [counts]; chapter 5 limits demands to +-26000 (errata 20).
DEMAND_LIMIT: int = 26000
#: Soft position limits [counts, unwrapped]: +-170 deg of actuator angle.
POSITION_MIN: int = -30948
POSITION_MAX: int = 30948
#: Dangerflag margin beyond a soft limit [counts] (5 deg).
DANGER_MARGIN: int = 910
#: Phase amplitude used by CALIBRATE [demand counts].
CAL_DEMAND: int = 12000
#: Controlled stop after master-heartbeat loss: hold position this long before FAULT [ticks] (0.5 s).
STOP_HOLD_TICKS: int = 12000
