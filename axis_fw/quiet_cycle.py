"""Quiet slices of one axis, compiled: what the task table does while no frame arrives, none
leaves and no timer runs out (``hil.quiet_run`` runs many such slices, of both axes and the
plant, in one call).

In such slices the tasks reduce to the control path of Table 5.1:

* Actuation swaps the SMPV buffers at slice 0 and writes one SMPV set every even slice;
* ReadResolver four times (slices 1, 5, 9, 13) and ProcessReadings (slice 13): the mean of the
  resolver read buffer, unwrapped around the last position (``tasks.process_readings``);
* Application (slice 14): in profile position the cycloid (Eq 5-3) and the IJ controller (Eq 5-4,
  ``local_control``) with the following-error check; in cyclic voltage the master's demand; else 0;
* SetLimits and PhaseDemands (slice 15): the demand and position limits, then the field angle
  (5.1.2), the sine table (appendix B, errata 18) and the 11-to-8-bit submodulation (Table 5.2)
  into the back buffer.

GetData, GetMode and SendData find nothing to do, Safety finds no condition and the watchdog stays
reloaded: :func:`quiet_limit` says up to which tick that holds, from the firmware's own timers;
:func:`refuses` names the slices that would do more (a following-error fault, the end of a
commissioning window), which the rig runs itself. The buffers hold 11-bit phase codes (the SMPV
set of code d is ``SMPV_TABLE[d]``), so a slice needs no Python object. ``tests/test_quiet_run.py``
checks the slices against the task table run tick by tick: equal firmware state, and
byte-identical CAN logs of whole sessions.

Integer state (``fi``, :data:`FI`) and float state (``ff``, :data:`FF`) are packed by :func:`pack`
and written back by :func:`unpack`.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, Any

import numpy as np

from axis_fw import batch, tasks
from axis_fw.board import WATCHDOG_TICKS
from axis_fw.calibration import CAL_ANGLES, MAX_DWELL_CYCLES, RAMP_CYCLES, SETTLE_WINDOW_CYCLES
from axis_fw.compiled import njit, njit_inline
from axis_fw.schedule import SLICE_TABLE
from axis_fw.sine_table import TABLE as SINE_QUARTER
from axis_fw.stopping import HALT_BIT
from axis_fw.submodulation import D_MAX, D_ZERO, SMPV_TABLE
from protocol.cia402 import DriveState, Mode
from protocol.timing import TICK_HZ

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware

#: Index of each integer in ``fi``.
(NOW, POSITION, POSITION16, RRB, _RRB1, _RRB2, _RRB3, RRB_I, KIND, POWER, OUTPUTS, VOLTAGE,
 REQUEST, APPLIED, LIMIT_ACTIVE, CLIPPED, DANGER, FOLLOWING_ERROR, FOLLOWING_SINCE, CYCLOID,
 START_TICK, FRONT, _F1, _F2, BACK, _B1, _B2, DEMAND_LIMIT, SOFT_MIN, SOFT_MAX, MARGIN, ROT_OFFSET,
 WINDOW, FOLLOWING_TIMEOUT, CAL_DEMAND, CAL_STEP, CAL_CYCLES, CAL_REF, CAL_ANGLE, TC,
 N_FI) = range(41)
FI = N_FI
#: Index of each float in ``ff``.
(TARGET, U_PREV, E1, E2, B1, A1, A2, A3, CYC_START, CYC_DELTA, CYC_DURATION, CAL_SUM,
 N_FF) = range(13)
FF = N_FF

#: What Application does (``fi[KIND]``): demand 0, profile position, cyclic voltage, RotOffset
#: commissioning.
KIND_ZERO, KIND_PROFILE, KIND_CYCLIC, KIND_CALIBRATE = 0, 1, 2, 3

#: Table 5.2's SMPVs of every 11-bit code, as an array [code, set].
SMPV_ARRAY: Any = np.array(SMPV_TABLE, dtype=np.int64)
#: The sine ROM of appendix B (quarter wave).
SINE_ARRAY: Any = np.array(SINE_QUARTER, dtype=np.int64)
_CAL_ANGLES = np.array(CAL_ANGLES, dtype=np.int64)
_CAL_LAST = len(CAL_ANGLES) - 1
_CODE_OF = {t: d for d, t in enumerate(SMPV_TABLE)}  # SMPV set -> its 11-bit code
_CODE_OF_ID = {id(t): d for d, t in enumerate(SMPV_TABLE)}  # the same by identity (no hashing)


def _code_of(smpvs: tuple[int, ...]) -> int:
    """The 11-bit code of an SMPV set (the buffers hold ``SMPV_TABLE``'s own tuples or equal ones)."""
    d = _CODE_OF_ID.get(id(smpvs))
    return _CODE_OF[smpvs] if d is None else d
_TWO_PI = 2.0 * math.pi
_NEVER = sys.maxsize // 4

@njit_inline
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


@njit_inline
def _code(d: int) -> int:
    return 0 if d < 0 else (D_MAX if d > D_MAX else d)


@njit_inline
def _round(x: float) -> int:
    """Python's ``int(round(x))``: to the nearest integer, ties to even."""
    return int(np.rint(x))


@njit_inline
def _calibrate(fi: Any, ff: Any) -> None:
    """``Calibrator.update`` and ``angle16`` for a cycle inside a settling window (a window's end
    and the dwell limit: :func:`refuses`)."""
    cycles = fi[CAL_CYCLES] + 1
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


@njit_inline
def _target(fi: Any, ff: Any, now: int) -> float:
    """The cycloid's reference at ``now`` (``LocalMotion.update``, Eq 5-3) [counts]."""
    if not fi[CYCLOID]:
        return ff[TARGET]
    t = (now - fi[START_TICK]) / TICK_HZ
    dur = ff[CYC_DURATION]
    if t <= 0.0:
        return ff[CYC_START]
    if t >= dur:
        return ff[CYC_START] + ff[CYC_DELTA]
    x = t / dur
    return ff[CYC_START] + ff[CYC_DELTA] * (x - math.sin(_TWO_PI * x) / _TWO_PI)


@njit_inline
def refuses(fi: Any, ff: Any, s: int) -> bool:
    """Slice ``s`` would do what the compiled slices do not model: in Application, a following-
    error fault (``tasks._check_following_error``), or a settling window's end or the dwell
    limit of commissioning (``Calibrator.update``). The caller runs that slice itself."""
    if s != 14:
        return False
    kind = fi[KIND]
    if kind == KIND_CALIBRATE:
        cycles = fi[CAL_CYCLES] + 1
        return cycles % SETTLE_WINDOW_CYCLES == 0 or cycles >= MAX_DWELL_CYCLES
    if kind != KIND_PROFILE:
        return False
    now = fi[NOW] + 1
    err = _round(_target(fi, ff, now)) - fi[POSITION]
    window = fi[WINDOW]
    return (window != 0xFFFFFFFF and abs(err) > window and fi[FOLLOWING_SINCE] >= 0
            and now - fi[FOLLOWING_SINCE] > fi[FOLLOWING_TIMEOUT])


@njit_inline
def _process_readings(fi: Any) -> None:
    """``tasks.process_readings``: the mean of the read buffer, unwrapped around the position."""
    ref = fi[POSITION16]
    acc = 0
    for r in range(4):
        d = (fi[RRB + r] - ref) & 0xFFFF
        acc += d - 65536 if d >= 32768 else d
    step = _round(acc / 4)
    fi[POSITION] += step
    fi[POSITION16] = (ref + step) & 0xFFFF


@njit_inline
def _application(fi: Any, ff: Any, now: int) -> None:
    """``tasks.application`` (no refusal: see :func:`refuses`)."""
    kind = fi[KIND]
    if kind == KIND_PROFILE:
        target = _target(fi, ff, now)
        ff[TARGET] = target
        if fi[CYCLOID] and (now - fi[START_TICK]) / TICK_HZ >= ff[CYC_DURATION]:
            fi[CYCLOID] = 0
        e = target - fi[POSITION]  # IjController.update, Eq 5-4
        u = ff[B1] * ff[U_PREV] + ff[A1] * e + ff[A2] * ff[E1] + ff[A3] * ff[E2]
        ff[E2] = ff[E1]
        ff[E1] = e
        fi[REQUEST] = _round(u)
        err = _round(target) - fi[POSITION]  # tasks._check_following_error
        fi[FOLLOWING_ERROR] = err
        window = fi[WINDOW]
        if window == 0xFFFFFFFF or abs(err) <= window:
            fi[FOLLOWING_SINCE] = -1
        elif fi[FOLLOWING_SINCE] < 0:
            fi[FOLLOWING_SINCE] = now
    elif kind == KIND_CYCLIC:
        fi[REQUEST] = fi[VOLTAGE]
    elif kind == KIND_CALIBRATE:
        _calibrate(fi, ff)
        fi[REQUEST] = 0
    else:
        fi[REQUEST] = 0


@njit_inline
def _limits_and_phases(fi: Any, ff: Any, sine: Any) -> None:
    """``tasks.set_limits`` then ``tasks.phase_demands`` (``commutation.phase_demands``)."""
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
    if not fi[POWER] or not fi[OUTPUTS]:
        for p in range(3):
            fi[BACK + p] = D_ZERO
        return
    if fi[KIND] == KIND_CALIBRATE:  # a fixed field angle, at the commissioning demand
        angle = fi[CAL_ANGLE]
        u = min(fi[CAL_DEMAND], fi[DEMAND_LIMIT])
    else:
        angle = (6 * (fi[POSITION16] - fi[ROT_OFFSET])) & 0xFFFF
    amp11 = u >> 5
    fi[BACK] = _code(D_ZERO + ((amp11 * _sine16(angle, sine)) >> 15))
    fi[BACK + 1] = _code(D_ZERO + ((amp11 * _sine16(angle - 21845, sine)) >> 15))
    fi[BACK + 2] = _code(D_ZERO + ((amp11 * _sine16(angle - 43691, sine)) >> 15))


@njit_inline
def is_read_slice(s: int) -> bool:
    """ReadResolver runs in slices 1, 5, 9 and 13 (``schedule.SLICE_TABLE``)."""
    return s & 3 == 1


@njit_inline
def run_slice(fi: Any, ff: Any, reading: int, sine: Any) -> bool:
    """One quiet slice (``fi[TC]``) at tick ``fi[NOW] + 1``; ``reading`` is the RDC's counts in a
    read slice. Returns False, changing nothing, where :func:`refuses`."""
    s = fi[TC]
    if refuses(fi, ff, s):
        return False
    now = fi[NOW] + 1
    if s == 0:  # Actuation swaps the buffers (the back one is rewritten at slice 15)
        for p in range(3):
            fi[FRONT + p] = fi[BACK + p]
    elif is_read_slice(s):
        i = fi[RRB_I]
        fi[RRB + i] = reading & 0xFFFF
        fi[RRB_I] = (i + 1) & 3
        if s == 13:
            _process_readings(fi)
    elif s == 14:
        _application(fi, ff, now)
    elif s == 15:
        _limits_and_phases(fi, ff, sine)
    fi[NOW] = now
    fi[TC] = (s + 1) & 15
    return True


@njit
def run_cycles(fi: Any, ff: Any, readings: Any, sine: Any, n: int) -> int:
    """``n`` cycles of :func:`run_slice` from slice 0, the k-th read slice of a cycle taking
    ``readings[k]`` [counts]; returns the cycles run (fewer where a slice refuses). For tests and
    ``hil bench``: one axis alone, without the plant."""
    for c in range(n):
        for _ in range(16):
            s = fi[TC]
            if not run_slice(fi, ff, readings[s >> 2] if is_read_slice(s) else 0, sine):
                return c
    return n


# ---------------------------------------------------------------------------- Python side
#: The task functions the compiled slices stand for, as this module found them.
_TASKS = {name: getattr(tasks, name) for group in SLICE_TABLE for name in group}


def runs_the_task_table(fw: AxisFirmware) -> bool:
    """``fw`` runs the task table these slices compile: its bound tasks are ``axis_fw.tasks``'
    own and its ``tick`` is the class's (fault injection and tests that replace a task or the tick
    are left to the Python loop)."""
    if "tick" in fw.__dict__:
        return False
    return all(getattr(task, "func", None) is _TASKS[name]
               for group, bound in zip(SLICE_TABLE, fw._table) for name, task in zip(group, bound))


def _kind(fw: AxisFirmware) -> int:
    """What Application does in the present state (``tasks.application``), or -1 for what the
    compiled cycle does not model: a controlled stop's hold, or a finished commissioning."""
    d = fw.drive
    st = d.state
    if (st is DriveState.QUICK_STOP_ACTIVE or st is DriveState.FAULT_REACTION_ACTIVE
            or fw.stop is not None or d.controlword & HALT_BIT):
        return -1  # a braked stop or a halt (axis_fw.stopping) runs on the Python path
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


def _before(fw: AxisFirmware, slices: tuple[int, ...]) -> int:
    """The last tick before the next of ``slices`` runs (slice s runs at ``now + (s - tc) % 16
    + 1``)."""
    tc = fw.tc
    return fw.now + min((s - tc) % 16 for s in slices)


#: The slices of the tasks that have work while something waits for them (``schedule``).
GET_DATA_SLICES, SEND_DATA_SLICES, GET_MODE_SLICES = (0, 8), (2, 10), (3,)


def quiet_limit(fw: AxisFirmware) -> int:
    """The last tick [ticks] up to which ``fw``'s slices are quiet (its ``now`` if the next one is
    not, -1 if none will be until something else runs: a frame to send, a stall or a Safety
    condition, a controlled stop running, ``_kind``). Frames waiting bound it at the task that
    reads them (GetData for SYNC, DEMAND and MOVE; GetMode for NMT, CONTROL, SDO), a FEEDBACK owed
    at SendData, a segmented SDO transfer at GetMode; and the firmware's timers: the next
    heartbeat (SendData), the master's heartbeat timeout and the demand timeout (GetMode)."""
    tc = fw.tc
    mail = fw.mail
    if (mail.fast and tc in GET_DATA_SLICES or mail.slow and tc in GET_MODE_SLICES
            or fw._sync_pending is not None and tc in SEND_DATA_SLICES):
        return fw.now  # the next slice's task has work (the most frequent case: checked first)
    if fw.tx or not batch.can_batch(fw, tc) or _kind(fw) < 0:
        return -1
    d = fw.drive
    last = _NEVER
    if mail.fast:
        last = _before(fw, GET_DATA_SLICES)
    if mail.slow or fw.sdo.busy:
        last = min(last, _before(fw, GET_MODE_SLICES))
    if fw._sync_pending is not None:
        last = min(last, _before(fw, SEND_DATA_SLICES))
    hb = fw.hb
    if hb.period_ticks():
        last = min(last, hb.next_due - 1)
    if hb.armed and hb.timeout_ticks():
        last = min(last, hb.last_seen + hb.timeout_ticks())
    if d.state is DriveState.OPERATION_ENABLED and d.mode is Mode.CYCLIC_VOLTAGE:
        last = min(last, fw.cyclic.last_accepted + 3 * tasks.config(fw).period_ticks)
    return last


def pack(fw: AxisFirmware) -> tuple[Any, Any]:
    """The firmware's state for :func:`run_slice` (``quiet_limit`` >= its ``now``)."""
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
        _code_of(front[0]), _code_of(front[1]), _code_of(front[2]),
        _code_of(back[0]), _code_of(back[1]), _code_of(back[2]),
        cfg.demand_limit, cfg.soft_min, cfg.soft_max, cfg.danger_margin, cfg.rot_offset,
        cfg.following_window, cfg.following_timeout, cfg.cal_demand,
        cal.step if cal else 0, cal.cycles if cal else 0, cal._window_ref if cal else 0,
        fw._fixed_angle or 0, fw.tc], dtype=np.int64)
    ij = mot.ij
    c = ij.coeffs
    ff = np.array([mot.target, ij.u_prev, ij.e1, ij.e2, c.b1, c.a1, c.a2, c.a3,
                   cyc.start if cyc else 0.0, cyc.delta if cyc else 0.0,
                   cyc.duration_s if cyc else 0.0, cal._window_sum if cal else 0.0])
    return fi, ff


def unpack(fw: AxisFirmware, fi: Any, ff: Any) -> None:
    """Write back what :func:`run_slice` changed: the firmware after the slices run."""
    v = fi.tolist()
    fw.now = v[NOW]
    fw.tc = tc = v[TC]
    fw.position = v[POSITION]
    fw.position16 = v[POSITION16]
    fw.rrb[:] = v[RRB:RRB + 4]
    fw._rrb_i = v[RRB_I]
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
        k = ((tc - 1) & 15) >> 1  # the set the last Actuation wrote
        b.msrc[0], b.msrc[1], b.msrc[2] = f[0][k], f[1][k], f[2][k]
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
