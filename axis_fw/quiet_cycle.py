"""A quiet 16-slice cycle of one axis, compiled: what the task table does in a cycle in which no
frame arrives, none leaves and no timer runs out (``hil.quiet_run`` runs many such cycles, of both
axes and the plant, in one call).

In such a cycle the tasks reduce to the control path of Table 5.1:

* Actuation swaps the SMPV buffers at slice 0 and writes one SMPV set every even slice;
* ReadResolver four times (slices 1, 5, 9, 13) and ProcessReadings (slice 13): the mean of the
  resolver read buffer, unwrapped around the last position (``tasks.process_readings``);
* Application (slice 14): in profile position the cycloid (Eq 5-3) and the IJ controller (Eq 5-4,
  ``local_control``) with the following-error check; in cyclic voltage the master's demand; else 0;
* SetLimits and PhaseDemands (slice 15): the demand and position limits, then the field angle
  (5.1.2), the sine table (appendix B, errata 18) and the 11-to-8-bit submodulation (Table 5.2)
  into the back buffer.

GetData, GetMode and SendData find nothing to do, Safety finds no condition and the watchdog stays
reloaded: :func:`quiet_limit` says up to which cycle that holds, from the firmware's own timers.
The buffers hold 11-bit phase codes (the SMPV set of code d is ``SMPV_TABLE[d]``), so a cycle needs
no Python object. ``tests/test_quiet_run.py`` checks the cycles against the task table run tick by
tick: byte-identical CAN logs and equal firmware state.

Integer state (``fi``, :data:`FI`) and float state (``ff``, :data:`FF`) are packed by :func:`pack`
and written back by :func:`unpack`.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from axis_fw import tasks
from axis_fw.board import WATCHDOG_TICKS
from axis_fw.calibration import CAL_ANGLES, MAX_DWELL_CYCLES, RAMP_CYCLES, SETTLE_WINDOW_CYCLES
from axis_fw.compiled import njit
from axis_fw.sine_table import TABLE as SINE_QUARTER
from axis_fw.submodulation import D_MAX, D_ZERO, SMPV_TABLE
from protocol.cia402 import DriveState, Mode
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware

#: Index of each integer in ``fi``.
(NOW, POSITION, POSITION16, RRB, _RRB1, _RRB2, _RRB3, RRB_I, KIND, POWER, OUTPUTS, VOLTAGE,
 REQUEST, APPLIED, LIMIT_ACTIVE, CLIPPED, DANGER, FOLLOWING_ERROR, FOLLOWING_SINCE, CYCLOID,
 START_TICK, FRONT, _F1, _F2, BACK, _B1, _B2, DEMAND_LIMIT, SOFT_MIN, SOFT_MAX, MARGIN, ROT_OFFSET,
 WINDOW, FOLLOWING_TIMEOUT, CAL_DEMAND, CAL_STEP, CAL_CYCLES, CAL_REF, CAL_ANGLE, N_FI) = range(40)
FI = N_FI
#: Index of each float in ``ff``.
(TARGET, U_PREV, E1, E2, B1, A1, A2, A3, CYC_START, CYC_DELTA, CYC_DURATION, CAL_SUM,
 N_FF) = range(13)
FF = N_FF

#: What Application does (``fi[KIND]``): demand 0, profile position, cyclic voltage, RotOffset
#: commissioning.
KIND_ZERO, KIND_PROFILE, KIND_CYCLIC, KIND_CALIBRATE = 0, 1, 2, 3
#: Slices (within the cycle) of the four resolver readings; each reads the position after the PWM
#: interval before it (interval = slice // 2; ``hil.rig``).
READ_INTERVALS: tuple[int, ...] = (0, 2, 4, 6)

#: Table 5.2's SMPVs of every 11-bit code, as an array [code, set].
SMPV_ARRAY: Any = np.array(SMPV_TABLE, dtype=np.int64)
#: The sine ROM of appendix B (quarter wave).
SINE_ARRAY: Any = np.array(SINE_QUARTER, dtype=np.int64)
_CAL_ANGLES = np.array(CAL_ANGLES, dtype=np.int64)
_CAL_LAST = len(CAL_ANGLES) - 1
_CODE_OF = {t: d for d, t in enumerate(SMPV_TABLE)}  # SMPV set -> its 11-bit code
_TWO_PI = 2.0 * math.pi
_NEVER = sys.maxsize // 4

@njit
def _sine16(angle16: int, table: Any) -> int:
    """``sine_table.sine16``: the quarter-wave ROM folded over the turn."""
    n = ((angle16 & 0xFFFF) >> 5) & 2047
    sign = 1
    if n >= 1024:
        n -= 1024
        sign = -1
    if n > 512:
        n = 1024 - n
    return sign * table[n]


@njit
def _code(d: int) -> int:
    return 0 if d < 0 else (D_MAX if d > D_MAX else d)


@njit
def _round(x: float) -> int:
    """Python's ``int(round(x))``: to the nearest integer, ties to even."""
    return int(np.rint(x))


@njit
def _calibrate(fi: Any, ff: Any) -> bool:
    """``Calibrator.update`` and ``angle16`` for a cycle inside a settling window (False at a
    window's end or the dwell limit: the caller leaves that cycle to the task table)."""
    cycles = fi[CAL_CYCLES] + 1
    if cycles % SETTLE_WINDOW_CYCLES == 0 or cycles >= MAX_DWELL_CYCLES:
        return False
    fi[CAL_CYCLES] = cycles
    p16 = fi[POSITION16]
    if cycles % SETTLE_WINDOW_CYCLES == 1:
        ff[CAL_SUM] = 0.0
        fi[CAL_REF] = p16
    ff[CAL_SUM] += ((p16 - fi[CAL_REF] + 32768) & 0xFFFF) - 32768
    step = fi[CAL_STEP]
    target = _CAL_ANGLES[min(step, _CAL_LAST)]
    if step == 0:
        fi[CAL_ANGLE] = target
    else:
        prev = _CAL_ANGLES[step - 1]
        d = ((target - prev + 32768) & 0xFFFF) - 32768
        frac = min(1.0, cycles / RAMP_CYCLES)
        fi[CAL_ANGLE] = (prev + _round(d * frac)) & 0xFFE0
    return True


@njit
def run_cycle(fi: Any, ff: Any, readings: Any, sine: Any) -> bool:
    """One quiet cycle of the task table from slice 0 (``fi[NOW]`` = the tick before it), with the
    four resolver readings [counts] it takes. Returns False, leaving ``fi`` and ``ff`` part-way,
    where the cycle would do what it does not model (a following-error fault): the caller goes
    back to the cycle's start and runs it tick by tick."""
    base = fi[NOW]
    # slice 0: Actuation swaps the buffers (the back one is rewritten at slice 15)
    for p in range(3):
        fi[FRONT + p] = fi[BACK + p]
    # slices 1, 5, 9, 13: ReadResolver; slice 13: ProcessReadings (tasks.process_readings)
    i = fi[RRB_I]
    for r in range(4):
        fi[RRB + i] = readings[r] & 0xFFFF
        i = (i + 1) & 3
    ref = fi[POSITION16]
    acc = 0
    for r in range(4):
        d = (fi[RRB + r] - ref) & 0xFFFF
        acc += d - 65536 if d >= 32768 else d
    step = _round(acc / 4)
    fi[POSITION] += step
    fi[POSITION16] = (ref + step) & 0xFFFF
    # slice 14: Application (tasks.application, motion.LocalMotion.update)
    kind = fi[KIND]
    if kind == KIND_PROFILE:
        now = base + 15
        if fi[CYCLOID]:
            t = (now - fi[START_TICK]) / TICK_HZ
            dur = ff[CYC_DURATION]
            if t <= 0.0:
                target = ff[CYC_START]
            elif t >= dur:
                target = ff[CYC_START] + ff[CYC_DELTA]
            else:
                x = t / dur
                target = ff[CYC_START] + ff[CYC_DELTA] * (x - math.sin(_TWO_PI * x) / _TWO_PI)
            ff[TARGET] = target
            if t >= dur:
                fi[CYCLOID] = 0
        e = ff[TARGET] - fi[POSITION]
        u = ff[B1] * ff[U_PREV] + ff[A1] * e + ff[A2] * ff[E1] + ff[A3] * ff[E2]
        ff[E2] = ff[E1]
        ff[E1] = e
        fi[REQUEST] = _round(u)
        err = _round(ff[TARGET]) - fi[POSITION]  # tasks._check_following_error
        fi[FOLLOWING_ERROR] = err
        window = fi[WINDOW]
        if window == 0xFFFFFFFF or abs(err) <= window:
            fi[FOLLOWING_SINCE] = -1
        elif fi[FOLLOWING_SINCE] < 0:
            fi[FOLLOWING_SINCE] = now
        elif now - fi[FOLLOWING_SINCE] > fi[FOLLOWING_TIMEOUT]:
            return False
    elif kind == KIND_CYCLIC:
        fi[REQUEST] = fi[VOLTAGE]
    elif kind == KIND_CALIBRATE:
        if not _calibrate(fi, ff):
            return False
        fi[REQUEST] = 0
    else:
        fi[REQUEST] = 0
    # slice 15: SetLimits (tasks.set_limits)
    u = fi[REQUEST] if fi[POWER] else 0
    lim = fi[DEMAND_LIMIT]
    fi[CLIPPED] = 1 if abs(u) > lim else 0
    if u > lim:
        u = lim
    elif u < -lim:
        u = -lim
    pos = fi[POSITION]
    fi[LIMIT_ACTIVE] = 0
    if pos > fi[SOFT_MAX] and u > 0 or pos < fi[SOFT_MIN] and u < 0:
        u = 0
        fi[LIMIT_ACTIVE] = 1
    if pos > fi[SOFT_MAX] + fi[MARGIN] or pos < fi[SOFT_MIN] - fi[MARGIN]:
        fi[DANGER] = 1
    fi[APPLIED] = u
    ff[U_PREV] = float(u)
    # slice 15: PhaseDemands (tasks.phase_demands, commutation.phase_demands)
    if not fi[POWER] or not fi[OUTPUTS]:
        for p in range(3):
            fi[BACK + p] = D_ZERO
    else:
        if kind == KIND_CALIBRATE:  # a fixed field angle, at the commissioning demand
            angle = fi[CAL_ANGLE]
            u = min(fi[CAL_DEMAND], fi[DEMAND_LIMIT])
        else:
            angle = (6 * (fi[POSITION16] - fi[ROT_OFFSET])) & 0xFFFF
        amp11 = u >> 5
        fi[BACK] = _code(D_ZERO + ((amp11 * _sine16(angle, sine)) >> 15))
        fi[BACK + 1] = _code(D_ZERO + ((amp11 * _sine16(angle - 21845, sine)) >> 15))
        fi[BACK + 2] = _code(D_ZERO + ((amp11 * _sine16(angle - 43691, sine)) >> 15))
    fi[NOW] = base + 16
    return True


# ---------------------------------------------------------------------------- Python side
def _kind(fw: AxisFirmware) -> int:
    """What Application does in the present state (``tasks.application``), or -1 for what the
    compiled cycle does not model: a controlled stop's hold, or a finished commissioning."""
    d = fw.drive
    st = d.state
    if st is DriveState.QUICK_STOP_ACTIVE or st is DriveState.FAULT_REACTION_ACTIVE:
        return -1
    if st is not DriveState.OPERATION_ENABLED:
        return KIND_ZERO if fw._fixed_angle is None else -1
    mode = d.mode
    if mode is Mode.PROFILE_POSITION:
        return KIND_PROFILE
    if mode is Mode.CYCLIC_VOLTAGE:
        return KIND_CYCLIC
    cal = fw.calibrator
    if mode is Mode.COMMISSIONING and cal is not None:
        return -1 if cal.done else KIND_CALIBRATE
    return KIND_ZERO if fw._fixed_angle is None else -1


def quiet_limit(fw: AxisFirmware) -> int:
    """The last tick at which a quiet cycle of ``fw`` may start (its ``now`` before slice 0), or -1
    if the present one is not quiet: frames waiting, a FEEDBACK owed, a segmented SDO transfer,
    a stall or a Safety condition, a controlled stop running (``_kind``). Otherwise the
    firmware's timers bound it: the next heartbeat (SendData, slices 2 and 10), the master's
    heartbeat timeout and the demand timeout (GetMode, slice 3)."""
    from axis_fw import batch
    d = fw.drive
    st = d.state
    if (fw.mail.fast or fw.mail.slow or fw._sync_pending is not None or fw.sdo.busy or fw.tx
            or not batch.can_batch(fw, 0) or _kind(fw) < 0):
        return -1
    last = _NEVER
    hb = fw.hb
    if hb.period_ticks():
        last = hb.next_due - 12  # slice 10 runs at now + 11
    if hb.armed and hb.timeout_ticks():
        last = min(last, hb.last_seen + hb.timeout_ticks() - 4)  # GetMode runs at now + 4
    if st is DriveState.OPERATION_ENABLED and d.mode is Mode.CYCLIC_VOLTAGE:
        last = min(last, fw.cyclic.last_accepted + 3 * tasks.config(fw).period_ticks - 4)
    return last


def pack(fw: AxisFirmware) -> tuple[Any, Any]:
    """The firmware's state for :func:`run_cycle` (``quiet_limit`` >= its ``now``)."""
    cfg = tasks.config(fw)
    d = fw.drive
    mot = fw.motion
    cyc = mot.cycloid
    enabled = d.state is DriveState.OPERATION_ENABLED
    kind = _kind(fw)
    cal = fw.calibrator if kind == KIND_CALIBRATE else None
    front, back = fw._smb_front, fw._smb_back
    fi = np.array([
        fw.now, fw.position, fw.position16, *fw.rrb, fw._rrb_i, kind, enabled,
        fw.board.outputs_enabled, fw.cyclic.voltage, fw.demand_request, fw.demand_applied,
        fw.limit_active, fw.demand_clipped, fw.dangerflag, fw.following_error, fw._following_since,
        cyc is not None, mot.start_tick,
        _CODE_OF[front[0]], _CODE_OF[front[1]], _CODE_OF[front[2]],
        _CODE_OF[back[0]], _CODE_OF[back[1]], _CODE_OF[back[2]],
        cfg.demand_limit, cfg.soft_min, cfg.soft_max, cfg.danger_margin, cfg.rot_offset,
        cfg.following_window, cfg.following_timeout, cfg.cal_demand,
        cal.step if cal else 0, cal.cycles if cal else 0, cal._window_ref if cal else 0,
        fw._fixed_angle or 0], dtype=np.int64)
    ij = mot.ij
    c = ij.coeffs
    ff = np.array([mot.target, ij.u_prev, ij.e1, ij.e2, c.b1, c.a1, c.a2, c.a3,
                   cyc.start if cyc else 0.0, cyc.delta if cyc else 0.0,
                   cyc.duration_s if cyc else 0.0, cal._window_sum if cal else 0.0])
    return fi, ff


def unpack(fw: AxisFirmware, fi: Any, ff: Any) -> None:
    """Write back what :func:`run_cycle` changed: the firmware after the cycles run, at slice 0."""
    v = fi.tolist()
    fw.now = v[NOW]
    fw.tc = 0
    fw.position = v[POSITION]
    fw.position16 = v[POSITION16]
    fw.rrb[:] = v[RRB:RRB + 4]
    fw.demand_request = v[REQUEST]
    fw.demand_applied = v[APPLIED]
    fw.limit_active = bool(v[LIMIT_ACTIVE])
    fw.demand_clipped = bool(v[CLIPPED])
    fw.dangerflag = bool(v[DANGER])
    fw.following_error = v[FOLLOWING_ERROR]
    fw._following_since = v[FOLLOWING_SINCE]
    fw._smb_front = [SMPV_TABLE[k] for k in v[FRONT:FRONT + 3]]
    fw._smb_back = [SMPV_TABLE[k] for k in v[BACK:BACK + 3]]
    b = fw.board
    if not b.watchdog_tripped:
        f = fw._smb_front
        b.msrc[0], b.msrc[1], b.msrc[2] = f[0][7], f[1][7], f[2][7]
    b.watchdog_count = WATCHDOG_TICKS
    w = ff.tolist()
    mot = fw.motion
    mot.target = w[TARGET]
    if mot.cycloid is not None and not v[CYCLOID]:
        mot.cycloid = None
        mot.done = True
    ij = mot.ij
    ij.u_prev, ij.e1, ij.e2 = w[U_PREV], w[E1], w[E2]
    if v[KIND] == KIND_CALIBRATE:
        cal = fw.calibrator
        assert cal is not None  # KIND_CALIBRATE: pack saw one
        cal.cycles = v[CAL_CYCLES]
        cal._window_ref = v[CAL_REF]
        cal._window_sum = w[CAL_SUM]
        fw._fixed_angle = v[CAL_ANGLE]
