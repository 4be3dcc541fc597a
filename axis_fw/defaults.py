"""Factory defaults of the axis's IJ coefficients (Eq 5-4), per node. The object dictionary's
other initial values (limits, margins, the commissioning demand) are in ``protocol/dictionary.py``."""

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
