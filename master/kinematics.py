"""Tip position of the parallel-drive arm from actuator (absolute) angles."""

from __future__ import annotations

import numpy as np

#: Link length of both links [m] (Table 3.1). This is the master's design-data view; the plant's
#: truth lives in hil/physical.py and may differ (an as-built robot).
LINK_M: float = 0.32


def elbow_position(A1: np.ndarray | float, L: float = LINK_M) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) [m] of the elbow: the end of the shoulder link at angle A1 [rad]."""
    return L * np.cos(A1), L * np.sin(A1)


def tip_position(A1: np.ndarray | float, A2: np.ndarray | float, L: float = LINK_M
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) [m] of the tip; A2 is the elbow link's angle to the base frame (Eq 2-50b)."""
    xe, ye = elbow_position(A1, L)
    return xe + L * np.cos(A2), ye + L * np.sin(A2)


def tip_error_mm(A1d: np.ndarray, A2d: np.ndarray, A1: np.ndarray, A2: np.ndarray) -> np.ndarray:
    """Cartesian distance between desired and actual tip positions [mm]."""
    xd, yd = tip_position(A1d, A2d)
    x, y = tip_position(A1, A2)
    return np.asarray(1000.0 * np.hypot(xd - x, yd - y))
