"""The node's factory values beyond the dictionary defaults, and the object hooks: which objects
are live values of the firmware, and which writes have side effects.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from axis_fw import defaults, reactions
from axis_fw.calibration import Calibrator
from axis_fw.drive import mode_allowed
from axis_fw.objects import ObjectStore
from protocol.cia402 import Mode
from protocol.dictionary import Ix
from protocol.od import Value
from protocol.sdo import ABORT_DEVICE_STATE, SdoAbort

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware


def write_factory_values(store: ObjectStore, node_id: int) -> None:
    """The Eq 5-4 coefficients designed for this joint (``axis_fw.defaults``)."""
    ij = defaults.IJ_DEFAULTS.get(node_id, defaults.IJ_DEFAULTS[2])
    for k, v in enumerate((ij.b1, ij.a1, ij.a2, ij.a3), start=1):
        store.set(Ix.IJ, k, v)


def install_hooks(fw: AxisFirmware) -> None:
    from axis_fw import pdo

    st = fw.store
    live = {
        Ix.STATUSWORD: lambda: pdo.statusword(fw),
        Ix.MODES_DISPLAY: lambda: int(fw.drive.mode),
        Ix.CONTROLWORD: lambda: fw.drive.controlword,
        Ix.POSITION: lambda: fw.position,
        Ix.POSITION_RAW: lambda: fw.position16,
        Ix.RX_ERRORS: lambda: fw.rx_errors,
        Ix.FAULT_CODE: lambda: int(fw.fault),
        Ix.EXTERNAL_SHUTDOWN: lambda: int(fw.board.external_shutdown),
        Ix.STALE_DEMANDS: lambda: fw.cyclic.stale,
        Ix.AXIS_FLAGS: lambda: pdo.flags(fw),
        Ix.DEMAND_APPLIED: lambda: max(-32768, min(32767, fw.demand_applied)),
        Ix.FOLLOWING_ERROR: lambda: fw.following_error,
        Ix.SYNC_ECHO: lambda: fw.cyclic.sync_counter if fw.cyclic.sync_counter > 0 else 0,
    }
    for index, hook in live.items():
        st.read_hooks[(index, 0)] = hook
    st.write_hooks[(Ix.CONTROLWORD, 0)] = functools.partial(_controlword_written, fw)
    st.write_hooks[(Ix.MODES, 0)] = lambda v: set_mode(fw, Mode(int(v)))
    st.write_hooks[(Ix.ROT_OFFSET, 0)] = lambda _v: setattr(fw, "calibrated", True)
    st.write_hooks[(Ix.PRODUCER_HEARTBEAT, 0)] = lambda _v: fw.hb.restart(fw.now)
    for k in (1, 2, 3, 4):
        st.write_hooks[(Ix.IJ, k)] = functools.partial(_ij_written, fw, k)


def _controlword_written(fw: AxisFirmware, v: Value) -> None:
    """An SDO write of 0x6040: refused (0x08000022) where it would switch on outside NMT
    OPERATIONAL, else acted on (``reactions.controlword``)."""
    if reactions.switches_on_outside_operational(fw, int(v)):
        raise SdoAbort(ABORT_DEVICE_STATE)
    reactions.controlword(fw, int(v))


def _ij_written(fw: AxisFirmware, k: int, v: Value) -> None:
    fw.store.set(Ix.IJ, k, v)
    fw.motion.ij.coeffs = fw.ij_coeffs()


def set_mode(fw: AxisFirmware, mode: Mode) -> None:
    """A write of 0x6060: takes effect at once (0x6061 follows); moving modes need calibration."""
    if not mode_allowed(mode, fw.calibrated):
        raise SdoAbort(ABORT_DEVICE_STATE)
    d = fw.drive
    d.mode = mode
    fw.demand_request = 0
    fw._fixed_angle = None
    fw.calibrator = None
    fw.motion.hold(float(fw.position), fw.ij_coeffs())
    fw.cyclic.restart(fw.now)
    if mode is Mode.COMMISSIONING:
        fw.calibrated = False
        fw.calibrator = Calibrator()
