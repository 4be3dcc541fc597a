"""Quiet slices of one axis, compiled: what the task table does while no frame arrives, none
leaves and no timer runs out (``hil.quiet_run`` runs many such slices, of both axes and the
plant, in one call).

In such slices the tasks reduce to the control path of Table 5.1, in the slices
``schedule.SLICE_TABLE`` gives them:

* Actuation swaps the SMPV buffers at the slice of set 0 and writes one SMPV set every even slice;
* ReadResolver into the read buffer and ProcessReadings (``tasks.filter_readings``);
* Application: in profile position ``motion.profile_step`` (the cycloid, Eq 5-3, and the IJ
  controller, Eq 5-4, of ``local_control``) and ``tasks.following_error``; in cyclic voltage the
  master's demand; in commissioning ``calibration.accumulate`` and ``ramp_angle``; else 0;
* SetLimits (``tasks.limit_demand``) and PhaseDemands (``tasks.phase_codes``: the field angle,
  ``commutation.phase_demands`` and the sine table of appendix B) into the back buffer.

Each of those is one plain function of numbers, written once beside its task: the Python tasks
call it, and the slices here call the same function compiled (:data:`SHARED`, made callable from
compiled code by ``compiled.jitable``). What stays here is only where the numbers live: the
state arrays and the slice sequence.

GetData, GetMode and SendData find nothing to do, Safety finds no condition and the watchdog stays
reloaded: :func:`quiet_limit` says up to which tick that holds, from the firmware's own timers;
:func:`refuses` names the slices that would do more (a following-error fault, the end of a
settling window of commissioning), which the rig runs itself. The buffers hold 11-bit phase codes
(the SMPV set of code d is ``SMPV_TABLE[d]``), so a slice needs no Python object.
``tests/test_quiet_run.py`` checks the slices against the task table run tick by tick: equal
firmware state, at the boundaries too, and byte-identical CAN logs of whole sessions.

The state crosses in two arrays, integers (``fi``) and floats (``ff``), declared once below as a
list of fields (the index constant, where the firmware holds the value, how it is written back):
:func:`pack` and :func:`unpack` are made from that declaration.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from axis_fw import batch, calibration, commutation, local_control, motion, sine_table, tasks
from axis_fw.board import WATCHDOG_TICKS
from axis_fw.calibration import CAL_ANGLES
from axis_fw.firmware import RRB_SIZE
from axis_fw.schedule import SLICE_TABLE, slices_running
from axis_fw.sine_table import TABLE as SINE_QUARTER
from axis_fw.stopping import HALT_BIT
from axis_fw.submodulation import SMPV_TABLE
from protocol.cia402 import DriveState, Mode, PowerStage
from protocol.compiled import jitable, njit, njit_inline
from protocol.timing import SLICES_PER_CYCLE

if TYPE_CHECKING:
    from axis_fw.firmware import AxisFirmware

#: The plain functions of the control path that the compiled slices call: each the one
#: implementation, which the Python tasks call too (``compiled.jitable``: no second body).
SHARED: tuple[Callable[..., Any], ...] = tuple(jitable(fn) for fn in (
    sine_table.sine11, sine_table.sine16, commutation.clamp_code, commutation.field_angle,
    commutation.phase_demands, local_control.cycloid, local_control.ij_demand, motion.profile_step,
    calibration.accumulate, calibration.decides, calibration.ramp_angle, tasks.filter_readings,
    tasks.following_error, tasks.limit_demand, tasks.phase_codes))


# ---------------------------------------------------------------------------- the slices
def _only_slice(task: str) -> int:
    (s,) = slices_running(task)
    return s


#: Where the tasks the slices compile run (``schedule.SLICE_TABLE``).
READ_SLICES: tuple[int, ...] = slices_running("read_resolver")
PROCESS_SLICE: int = _only_slice("process_readings")
APPLICATION_SLICE: int = _only_slice("application")
LIMITS_SLICE: int = _only_slice("set_limits")
PHASES_SLICE: int = _only_slice("phase_demands")
#: Actuation swaps the buffers where it writes set 0 (``tasks.actuation``: set = slice >> 1).
SWAP_SLICE: int = next(s for s in slices_running("actuation") if s >> 1 == 0)
_READ_MASK = sum(1 << s for s in READ_SLICES)
#: Which reading of the cycle each slice takes (0 where it reads none), for :func:`run_cycles`.
_READ_INDEX: Any = np.array([READ_SLICES.index(s) if s in READ_SLICES else 0
                             for s in range(SLICES_PER_CYCLE)], dtype=np.int64)
_ORDER = ("read_resolver", "process_readings", "application", "set_limits", "phase_demands")
if any([t for t in _ORDER if t in group] != [t for t in group if t in _ORDER]
       for group in SLICE_TABLE):  # run_slice runs a slice's tasks in this order
    raise ImportError(f"axis_fw.quiet_cycle runs a slice's tasks in the order {_ORDER}")
if RRB_SIZE != 4:  # run_slice hands ProcessReadings the read buffer as four numbers
    raise ImportError("axis_fw.quiet_cycle reads a resolver read buffer of four")

#: What Application does (``fi[KIND]``): demand 0, profile position, cyclic voltage, RotOffset
#: commissioning.
KIND_ZERO, KIND_PROFILE, KIND_CYCLIC, KIND_CALIBRATE = 0, 1, 2, 3

#: Table 5.2's SMPVs of every 11-bit code, as an array [code, set].
SMPV_ARRAY: Any = np.array(SMPV_TABLE, dtype=np.int64)
#: The sine ROM of appendix B (quarter wave).
SINE_ARRAY: Any = np.array(SINE_QUARTER, dtype=np.int64)
_CAL_ANGLES: Any = np.array(CAL_ANGLES, dtype=np.int64)
_CODE_OF = {t: d for d, t in enumerate(SMPV_TABLE)}  # SMPV set -> its 11-bit code
_CODE_OF_ID = {id(t): d for d, t in enumerate(SMPV_TABLE)}  # the same by identity (no hashing)
_NEVER = sys.maxsize // 4
_DRIVE = PowerStage.DRIVE


def _code_of(smpvs: tuple[int, ...]) -> int:
    """The 11-bit code of an SMPV set (the buffers hold ``SMPV_TABLE``'s own tuples or equal ones)."""
    d = _CODE_OF_ID.get(id(smpvs))
    return _CODE_OF[smpvs] if d is None else d


# ---------------------------------------------------------------------------- the state layout
class Layout:
    """The fields of one state array, in order, each one line: :meth:`field` takes the Python
    expression that reads it from the firmware ``fw`` (or from the locals of :data:`PRELUDE`) and
    the statement that writes the value ``{v}`` back (none: the slices only read it), and gives
    the field's index. :func:`pack` and :func:`unpack` are generated from the layouts as one
    function each (as ``dataclasses`` makes ``__init__``), as fast as written out by hand."""

    def __init__(self) -> None:
        self.reads: list[str] = []
        self.writes: list[tuple[int, str]] = []

    def __len__(self) -> int:
        return len(self.reads)

    def field(self, read: str, write: str | None = None) -> int:
        self.reads.append(read)
        if write is not None:
            self.writes.append((len(self.reads) - 1, write))
        return len(self.reads) - 1

    def attr(self, path: str, write_back: str = "{v}") -> int:
        """The attribute at ``path``, written back as ``write_back`` (``bool({v})`` for a flag)."""
        return self.field(path, f"{path} = {write_back}")

    def items(self, n: int, read: str, write: str) -> int:
        """``n`` fields in a row, item ``{i}`` of ``read`` and ``write``; the first's index."""
        return [self.field(read.format(i=i), write.format(i=i, v="{v}")) for i in range(n)][0]


#: The locals the fields' expressions may use (both in :func:`pack` and :func:`unpack`).
PRELUDE: tuple[str, ...] = ("cfg = tasks.config(fw)", "mot = fw.motion", "ij = mot.ij",
                            "cyc = mot.cycloid", "cal = fw.calibrator")

_fi = Layout()
#: Index of each integer in ``fi``, with where the firmware holds it.
NOW = _fi.attr("fw.now")
TC = _fi.attr("fw.tc")
POSITION = _fi.attr("fw.position")
POSITION16 = _fi.attr("fw.position16")
RRB = _fi.items(RRB_SIZE, "fw.rrb[{i}]", "fw.rrb[{i}] = {v}")
RRB_I = _fi.attr("fw._rrb_i")
KIND = _fi.field("_kind(fw)")  # what Application does: KIND_ZERO ...
DRIVING = _fi.field("fw.drive.power is _DRIVE")
OUTPUTS = _fi.field("fw.board.outputs_enabled")
VOLTAGE = _fi.field("fw.cyclic.voltage")
REQUEST = _fi.attr("fw.demand_request")
APPLIED = _fi.attr("fw.demand_applied")
LIMIT_ACTIVE = _fi.attr("fw.limit_active", "bool({v})")
CLIPPED = _fi.attr("fw.demand_clipped", "bool({v})")
DANGER = _fi.attr("fw.dangerflag", "bool({v})")
FOLLOWING_ERROR = _fi.attr("fw.following_error")
FOLLOWING_SINCE = _fi.attr("fw._following_since")
CYCLOID = _fi.field("cyc is not None", "if cyc is not None and not {v}: _end_cycloid(mot)")
START_TICK = _fi.field("mot.start_tick")
FRONT = _fi.items(3, "_code_of(fw._smb_front[{i}])", "fw._smb_front[{i}] = SMPV_TABLE[{v}]")
BACK = _fi.items(3, "_code_of(fw._smb_back[{i}])", "fw._smb_back[{i}] = SMPV_TABLE[{v}]")
# the objects of tasks.CycleConfig the slices read
DEMAND_LIMIT, SOFT_MIN, SOFT_MAX, MARGIN, ROT_OFFSET, WINDOW, FOLLOWING_TIMEOUT, CAL_DEMAND = (
    _fi.field(f"cfg.{name}") for name in ("demand_limit", "soft_min", "soft_max", "danger_margin",
                                          "rot_offset", "following_window", "following_timeout",
                                          "cal_demand"))
CAL_STEP = _fi.field("0 if cal is None else cal.step")
CAL_CYCLES = _fi.field("0 if cal is None else cal.cycles",
                       "if cal is not None: cal.cycles = {v}")
CAL_REF = _fi.field("0 if cal is None else cal._window_ref",
                    "if cal is not None: cal._window_ref = {v}")
FIXED_ANGLE = _fi.field("-1 if fw._fixed_angle is None else fw._fixed_angle",  # -1: none
                        "fw._fixed_angle = None if {v} < 0 else {v}")
N_FI = FI = len(_fi)

_ff = Layout()
#: Index of each float in ``ff``.
TARGET = _ff.attr("mot.target")
U_PREV = _ff.attr("ij.u_prev")
E1 = _ff.attr("ij.e1")
E2 = _ff.attr("ij.e2")
B1, A1, A2, A3 = (_ff.field(f"ij.coeffs.{c}") for c in ("b1", "a1", "a2", "a3"))  # Eq 5-4
CYC_START, CYC_DELTA, CYC_DURATION = (  # the cycloid (Eq 5-3) running, if any
    _ff.field(f"0.0 if cyc is None else cyc.{name}") for name in ("start", "delta", "duration_s"))
CAL_SUM = _ff.field("0.0 if cal is None else cal._window_sum",
                    "if cal is not None: cal._window_sum = {v}")
N_FF = FF = len(_ff)


def _end_cycloid(mot: Any) -> None:
    """The cycloid ended in the slices (``LocalMotion.update``)."""
    mot.cycloid = None
    mot.done = True


def _generate(fi: Layout, ff: Layout) -> tuple[Callable[..., Any], Callable[..., None]]:
    """``pack(fw)`` and ``write_back(fw, v, w)`` (v, w: the arrays as lists) from the layouts."""
    pre = [f"    {line}" for line in PRELUDE]
    src = ["def _layout_pack(fw):", *pre,
           f"    return (np.array([{', '.join(fi.reads)}], dtype=np.int64),",
           f"            np.array([{', '.join(ff.reads)}], dtype=np.float64))",
           "def _layout_write_back(fw, v, w):", *pre,
           *(f"    {write.format(v=f'v[{i}]')}" for i, write in fi.writes),
           *(f"    {write.format(v=f'w[{i}]')}" for i, write in ff.writes)]
    space = globals()  # the functions see this module's names, as if written here
    exec(compile("\n".join(src), f"<{__name__} layout>", "exec"), space)  # noqa: S102
    return space.pop("_layout_pack"), space.pop("_layout_write_back")


# ---------------------------------------------------------------------------- compiled
@njit_inline
def _profile(fi: Any, ff: Any, now: int) -> tuple[float, bool, int, float, float]:
    """``motion.profile_step`` on the packed state at tick ``now``."""
    return motion.profile_step(fi[CYCLOID] != 0, ff[CYC_START], ff[CYC_DELTA], ff[CYC_DURATION],
                               fi[START_TICK], now, ff[TARGET], fi[POSITION], ff[B1], ff[A1],
                               ff[A2], ff[A3], ff[U_PREV], ff[E1], ff[E2])


@njit_inline
def _following(fi: Any, target: float, now: int) -> tuple[int, int, bool]:
    """``tasks.following_error`` on the packed state."""
    return tasks.following_error(target, fi[POSITION], fi[WINDOW], fi[FOLLOWING_SINCE], now,
                                 fi[FOLLOWING_TIMEOUT])


@njit_inline
def _accumulate(fi: Any, ff: Any) -> tuple[int, int, float]:
    """``calibration.accumulate`` on the packed state."""
    return calibration.accumulate(fi[CAL_CYCLES], fi[CAL_REF], ff[CAL_SUM], fi[POSITION16])


@njit_inline
def refuses(fi: Any, ff: Any, s: int) -> bool:
    """Slice ``s`` would do what the compiled slices do not model: in Application, a following-
    error fault (``tasks.following_error``), or a settling window's end or the dwell limit of
    commissioning (``calibration.decides``). The caller runs that slice itself."""
    if s != APPLICATION_SLICE:
        return False
    kind = fi[KIND]
    if kind == KIND_CALIBRATE:
        return calibration.decides(_accumulate(fi, ff)[0])
    if kind != KIND_PROFILE:
        return False
    now = fi[NOW] + 1
    return _following(fi, _profile(fi, ff, now)[0], now)[2]


@njit_inline
def _application(fi: Any, ff: Any, now: int) -> None:
    """``tasks.application`` (no refusal: see :func:`refuses`)."""
    kind = fi[KIND]
    if kind == KIND_PROFILE:  # LocalMotion.update, then tasks._check_following_error
        target, ended, u, e1, e2 = _profile(fi, ff, now)
        ff[TARGET] = target
        if ended:
            fi[CYCLOID] = 0
        ff[E1] = e1
        ff[E2] = e2
        fi[REQUEST] = u
        err, since, _ = _following(fi, target, now)
        fi[FOLLOWING_ERROR] = err
        fi[FOLLOWING_SINCE] = since
    elif kind == KIND_CYCLIC:
        fi[REQUEST] = fi[VOLTAGE]
    elif kind == KIND_CALIBRATE:  # tasks.commission_step, inside a settling window
        cycles, ref, total = _accumulate(fi, ff)
        fi[CAL_CYCLES] = cycles
        fi[CAL_REF] = ref
        ff[CAL_SUM] = total
        fi[FIXED_ANGLE] = calibration.ramp_angle(fi[CAL_STEP], cycles, _CAL_ANGLES)
        fi[REQUEST] = 0
    else:
        fi[REQUEST] = 0


@njit_inline
def _set_limits(fi: Any, ff: Any) -> None:
    """``tasks.set_limits``."""
    u, clipped, active, danger = tasks.limit_demand(
        fi[REQUEST], fi[DRIVING] != 0, fi[POSITION], fi[DEMAND_LIMIT], fi[SOFT_MIN], fi[SOFT_MAX],
        fi[MARGIN])
    fi[CLIPPED] = clipped
    fi[LIMIT_ACTIVE] = active
    if danger:
        fi[DANGER] = 1
    fi[APPLIED] = u
    ff[U_PREV] = float(u)


@njit_inline
def _phase_demands(fi: Any, sine: Any) -> None:
    """``tasks.phase_demands``: the codes into the back buffer."""
    da, db, dc = tasks.phase_codes(fi[DRIVING] != 0 and fi[OUTPUTS] != 0, fi[FIXED_ANGLE],
                                   fi[APPLIED], fi[POSITION16], fi[ROT_OFFSET], fi[CAL_DEMAND],
                                   fi[DEMAND_LIMIT], sine)
    fi[BACK] = da
    fi[BACK + 1] = db
    fi[BACK + 2] = dc


@njit_inline
def is_read_slice(s: int) -> bool:
    """ReadResolver runs in slice ``s`` (:data:`READ_SLICES`)."""
    return (_READ_MASK >> s) & 1 == 1


@njit_inline
def run_slice(fi: Any, ff: Any, reading: int, sine: Any) -> bool:
    """One quiet slice (``fi[TC]``) at tick ``fi[NOW] + 1``; ``reading`` is the RDC's counts in a
    read slice. Returns False, changing nothing, where :func:`refuses`."""
    s = fi[TC]
    if refuses(fi, ff, s):
        return False
    now = fi[NOW] + 1
    if s == SWAP_SLICE:  # tasks.actuation swaps the buffers
        for p in range(3):
            f = fi[FRONT + p]
            fi[FRONT + p] = fi[BACK + p]
            fi[BACK + p] = f
    if is_read_slice(s):  # tasks.read_resolver
        i = fi[RRB_I]
        fi[RRB + i] = reading & 0xFFFF
        fi[RRB_I] = (i + 1) & (RRB_SIZE - 1)
    if s == PROCESS_SLICE:  # tasks.process_readings
        fi[POSITION], fi[POSITION16] = tasks.filter_readings(
            fi[POSITION], fi[POSITION16], (fi[RRB], fi[RRB + 1], fi[RRB + 2], fi[RRB + 3]))
    if s == APPLICATION_SLICE:
        _application(fi, ff, now)
    if s == LIMITS_SLICE:
        _set_limits(fi, ff)
    if s == PHASES_SLICE:
        _phase_demands(fi, sine)
    fi[NOW] = now
    fi[TC] = (s + 1) & (SLICES_PER_CYCLE - 1)
    return True


@njit
def run_cycles(fi: Any, ff: Any, readings: Any, sine: Any, n: int) -> int:
    """``n`` cycles of :func:`run_slice` from slice 0, the k-th read slice of a cycle taking
    ``readings[k]`` [counts]; returns the cycles run (fewer where a slice refuses). For tests and
    ``hil bench``: one axis alone, without the plant."""
    for c in range(n):
        for _ in range(SLICES_PER_CYCLE):
            s = fi[TC]
            if not run_slice(fi, ff, readings[_READ_INDEX[s]] if is_read_slice(s) else 0, sine):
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
    return fw.now + min((s - tc) % SLICES_PER_CYCLE for s in slices)


#: The slices of the tasks that have work while something waits for them (``schedule``).
GET_DATA_SLICES: tuple[int, ...] = slices_running("get_data")
SEND_DATA_SLICES: tuple[int, ...] = slices_running("send_data")
GET_MODE_SLICES: tuple[int, ...] = slices_running("get_mode")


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
    """The firmware's state for :func:`run_slice` (``quiet_limit`` >= its ``now``): every field of
    the layout, read as it says."""
    return _pack(fw)


def unpack(fw: AxisFirmware, fi: Any, ff: Any) -> None:
    """Write back what :func:`run_slice` changed (every field the layout writes back, as python
    ints and floats): the firmware after the slices run; then the MSRCs the last Actuation wrote
    and the watchdog Safety kept reloaded."""
    v = fi.tolist()
    _write_back(fw, v, ff.tolist())
    b = fw.board
    if not b.watchdog_tripped:
        k = ((v[TC] - 1) % SLICES_PER_CYCLE) >> 1  # the set the last Actuation wrote
        tasks.write_set(b.msrc, fw._smb_front, k)
    b.watchdog_count = WATCHDOG_TICKS


_pack, _write_back = _generate(_fi, _ff)
