"""``protocol.compiled``: the functions the Python tasks and the compiled quiet slices share, and
the numba cache keyed by every source a compiled function may reach."""

from __future__ import annotations

import os

from axis_fw import calibration, commutation, local_control, motion, sine_table, tasks
from axis_fw import quiet_cycle as qc
from protocol import compiled


def _names(paths: list[str]) -> set[str]:
    root = os.path.dirname(os.path.dirname(os.path.abspath(compiled.__file__)))
    return {os.path.relpath(p, root).replace(os.sep, "/") for p in paths}


def test_the_compiled_slices_call_the_tasks_own_functions() -> None:
    """Each piece of the control path the slices run is the tasks' own function object (one
    body), registered for compiled callers."""
    shared = set(qc.SHARED)
    for fn in (tasks.filter_readings, tasks.following_error, tasks.limit_demand, tasks.phase_codes,
               motion.profile_step, local_control.cycloid, local_control.ij_demand,
               calibration.accumulate, calibration.decides, calibration.ramp_angle,
               commutation.phase_demands, commutation.field_angle, sine_table.sine16):
        assert fn in shared, fn.__name__
        assert id(fn) in compiled._JITABLE


def test_the_cache_key_holds_the_sources_a_compiled_function_reaches() -> None:
    """quiet_cycle's compiled slices inline the tasks' functions and hil.quiet_run inlines those
    slices and the plant's kernels: their sources are in the key (a change there recompiles);
    a module that reaches no compiled code is not followed (hil.cli is nowhere)."""
    import hil.quiet_run
    got = _names(compiled.sources("axis_fw.quiet_cycle"))
    for path in ("axis_fw/quiet_cycle.py", "axis_fw/tasks.py", "axis_fw/commutation.py",
                 "axis_fw/sine_table.py", "axis_fw/calibration.py", "axis_fw/local_control.py",
                 "axis_fw/motion.py", "axis_fw/submodulation.py", "protocol/timing.py"):
        assert path in got, path
    run = _names(compiled.sources(hil.quiet_run.__name__))
    assert {"hil/quiet_run.py", "hil/plant/equations.py", "hil/plant/resolver.py",
            "axis_fw/tasks.py"} <= run
    assert not any(p.startswith("hil/cli/") for p in run | got)
    assert "hil/rig.py" not in run  # imported for type checking only


def _both(py: object, jit: object, *args: object) -> list[object]:
    """The value in Python and compiled (the same function, through numba's dispatch)."""
    return [py(*args), jit(*args)]  # type: ignore[operator]


def test_process_readings_filter_by_hand() -> None:
    """ProcessReadings: the mean step of the four readings from the last 16-bit position,
    unwrapped (a step of exactly half a turn counts backwards), rounded half to even; the
    same in Python and compiled."""
    import numba

    jit = numba.njit(lambda p, p16, a, b, c, d: tasks.filter_readings(p, p16, (a, b, c, d)))

    def py(p: int, p16: int, *r: int) -> tuple[int, int]:
        return tasks.filter_readings(p, p16, list(r))
    # steps 4, 8, 12, 16 across the wrap: mean 10
    assert _both(py, jit, 100, 65530, 65534, 2, 6, 10) == [(110, 4)] * 2
    # steps 1, 1, 2, 2: 1.5 rounds to 2; steps 1, 1, 0, 0: 0.5 rounds to 0
    assert _both(py, jit, 0, 1000, 1001, 1001, 1002, 1002) == [(2, 1002)] * 2
    assert _both(py, jit, 0, 1000, 1001, 1001, 1000, 1000) == [(0, 1000)] * 2
    # half a turn ahead on every reading: -32768
    assert _both(py, jit, 0, 100, 32868, 32868, 32868, 32868) == [(-32768, 32868)] * 2


def test_commissioning_phase_demands_obey_the_demand_limit() -> None:
    """PhaseDemands: 0 V (code 1024) with the stage off; at commissioning's fixed angle the
    commissioning demand, but never more than 0x2001; otherwise the applied demand at the field
    angle. The same in Python and compiled."""
    import numba
    import numpy as np

    rom = np.array(sine_table.TABLE, dtype=np.int64)
    jit = numba.njit(lambda on, fixed, u, p16, rot, cal, lim: tasks.phase_codes(
        on, fixed, u, p16, rot, cal, lim, rom))
    py = tasks.phase_codes
    # on, fixed angle 5000, applied 0, position16, rot offset, cal demand 20000, limit 8000
    args = (True, 5000, 0, 123, 0, 20000, 8000)
    assert _both(py, jit, *args) == [commutation.phase_demands(8000, 5000)] * 2
    assert commutation.phase_demands(8000, 5000) != commutation.phase_demands(20000, 5000)
    assert _both(py, jit, True, 5000, 0, 123, 0, 6000, 8000) == [
        commutation.phase_demands(6000, 5000)] * 2
    assert _both(py, jit, False, 5000, 9000, 123, 0, 6000, 8000) == [(1024, 1024, 1024)] * 2
    angle = commutation.field_angle(123, 40)
    assert _both(py, jit, True, -1, 9000, 123, 40, 6000, 8000) == [
        commutation.phase_demands(9000, angle)] * 2
