"""``axis_fw.compiled``: the functions the Python tasks and the compiled quiet slices share, and
the numba cache keyed by every source a compiled function may reach."""

from __future__ import annotations

import os

from axis_fw import calibration, commutation, compiled, local_control, motion, sine_table, tasks
from axis_fw import quiet_cycle as qc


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
    assert {"hil/quiet_run.py", "hil/plant/fast.py", "axis_fw/tasks.py"} <= run
    assert not any(p.startswith("hil/cli/") for p in run | got)
    assert "hil/rig.py" not in run  # imported for type checking only
