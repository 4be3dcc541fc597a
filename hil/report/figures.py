"""The report's figures (matplotlib, no screen needed): Figs 5.5 to 5.11 of the thesis and the IJ
search. Every axis has its unit; axes are scaled to the data shown, so no curve is cut off.

Drawn for speed (the report of ``hil run`` waits for them): a bare ``Figure`` on the Agg canvas
(no pyplot, no figure manager), each figure's margins fixed (:data:`LAYOUTS`: what
``tight_layout`` found for the chapter-5 run's figures, with room to spare for wider tick labels)
instead of measured at every save (tight_layout draws every text twice), and PNG written with
fast zlib settings (:data:`PNG_COMPRESS_LEVEL`). The curves themselves have at most a few
thousand points, under two per pixel column: all of them are drawn."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hil.parallel import workers
from master.chapter5 import Chapter5Result
from master.experiment import MovementResult
from master.identify_over_can import RunData, samples_from_positions
from master.ij_tuning import Trial

#: RLS samples left out of the stepwise plot: the start-up, while P(0) = 1e10 I still dominates.
STEPWISE_SKIP: int = 50
JOINT = ("joint 1", "joint 2")
#: Figure resolution [dots per inch].
DPI: int = 100
#: zlib level of the PNGs (1: fastest; the plots are flat colours, so the files stay small).
PNG_COMPRESS_LEVEL: int = 1
#: Fixed margins and gaps per figure kind (``Figure.subplots_adjust``'s arguments, fractions of
#: the figure): tight_layout's result on the chapter-5 run's figures, widened a little.
LAYOUTS: dict[str, dict[str, float]] = {
    "excitation": {"left": 0.08, "right": 0.985, "bottom": 0.065, "top": 0.9, "wspace": 0.19,
                   "hspace": 0.16},
    "stepwise": {"left": 0.05, "right": 0.985, "bottom": 0.175, "top": 0.8, "wspace": 0.42},
    "movement": {"left": 0.105, "right": 0.98, "bottom": 0.06, "top": 0.945, "hspace": 0.13},
    "ij_search": {"left": 0.06, "right": 0.905, "bottom": 0.155, "top": 0.82, "wspace": 0.35},
}

#: Axes titles at the top edge (matplotlib's default place), given, so that matplotlib does not
#: measure every tick label to move a title clear of an offset text these plots do not have.
TITLE_Y: float = 1.0


def _figure(kind: str, width_in: float, height_in: float) -> Figure:
    """An empty figure of ``width_in`` x ``height_in`` inches on the Agg canvas, laid out as
    :data:`LAYOUTS` says for ``kind``."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(**LAYOUTS[kind])
    return fig


def _save(fig: Figure, path: Path) -> str:
    fig.savefig(path, dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return path.name


#: Curves per axes of a figure, per line: (x, y).
Curves = list[list[tuple[Any, Any]]]


def _redraw(fig: Figure, data: Curves) -> None:
    """Put new curves into ``fig``'s lines (``data``: per axes, per line, (x, y)) and rescale its
    axes to them, as a new figure would be: its axes, ticks and legends are kept (drawing into a
    figure again costs a third less than building it, and gives the same file, byte for byte)."""
    for ax, curves in zip(fig.axes, data):
        for line, (x, y) in zip(ax.get_lines(), curves):
            line.set_data(x, y)
        ax.relim()
        ax.autoscale_view()


def _shaped(fig: Figure | None, data: Curves) -> bool:
    """``fig`` holds as many lines per axes as ``data`` (it can be drawn into again)."""
    return fig is not None and len(fig.axes) == len(data) and all(
        len(ax.get_lines()) == len(curves) for ax, curves in zip(fig.axes, data))


def excitation(path: Path, run: RunData, fig_name: str, label: str = "") -> str:
    """Figs 5.5/5.6: inputs, measured angles, and the filter's velocities and accelerations; joint 1
    in the left column beside joint 2 in the right (one over the other, joint 2 hid joint 1)."""
    return _save(_excitation(run, fig_name, label), path)


def _excitation(run: RunData, fig_name: str, label: str, fig: Figure | None = None) -> Figure:
    """:func:`excitation`'s figure, drawn into ``fig`` (another run's) when it has its shape."""
    s = samples_from_positions(run.A, run.U, run.dt)
    assert s.W is not None and s.Acc is not None
    t = np.arange(len(run.A)) * run.dt
    rows = [("input U [counts]", run.U), ("measured angle A [deg]", np.degrees(run.A)),
            ("velocity (Eq 3-30) [deg/s]", np.degrees(s.W)),
            ("acceleration (Eq 3-30 twice) [deg/s²]", np.degrees(s.Acc))]
    data: Curves = [[(t, y[:, j])] for _, y in rows for j in range(2)]  # fig.axes: row by row
    if fig is not None and _shaped(fig, data):
        _redraw(fig, data)
    else:
        fig = _figure("excitation", 12, 9)
        axes = fig.subplots(len(rows), 2, sharex=True)
        for r, (ylabel, y) in enumerate(rows):
            for j in range(2):
                ax = axes[r, j]
                ax.plot(t, y[:, j], lw=1, color=f"C{j}", label=JOINT[j])
                ax.set_ylabel(ylabel, fontsize=8)
                ax.grid(alpha=0.3)
                if r == 0:
                    ax.set_title(JOINT[j], y=TITLE_Y)
        for j in range(2):
            axes[-1, j].set_xlabel("time [s]")
    fig.suptitle(f"{fig_name}: square waves, level {run.spec.level:g}, {run.spec.samples} samples at "
                 f"{1 / run.dt:g} Hz, joint 2 delayed by {run.phase * 360:.0f}° of its period"
                 + (f"\n{label}" if label else ""), fontsize=10)
    return fig


def excitations(items: Sequence[tuple[Path, RunData, str]], label: str = "") -> list[str]:
    """:func:`excitation` of each (path, run, figure name), drawn into one figure in turn."""
    fig: Figure | None = None
    names = []
    for path, run, fig_name in items:
        fig = _excitation(run, fig_name, label, fig)
        names.append(_save(fig, path))
    return names


def stepwise(path: Path, res: Chapter5Result, truth: Sequence[float] | None, label: str = "") -> str:
    """Fig 5.7: recursive estimates sample by sample (level 6000), with the rig's Θ dashed."""
    fig = _figure("stepwise", 15, 3.4)
    axes = fig.subplots(1, 5, sharex=True)
    units = ["counts s²/rad"] * 3 + ["counts s/rad"] * 2
    for name, hist in res.stepwise.items():
        k = np.arange(len(hist))[STEPWISE_SKIP:]
        for j, ax in enumerate(axes):
            ax.plot(k, hist[STEPWISE_SKIP:, j], lw=1, label=f"{name} (RLS)")
    for j, ax in enumerate(axes):
        if truth is not None:
            ax.axhline(truth[j], ls="--", color="k", lw=0.8, label="rig's true Θ")
        ax.set_title(f"Θ{j + 1}", y=TITLE_Y)
        ax.set_ylabel(f"Θ{j + 1} [{units[j]}]", fontsize=8)
        ax.set_xlabel("sample")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Fig 5.7: stepwise estimates, level {res.runs[-1].spec.level:g} "
                 f"(samples {STEPWISE_SKIP} onward; before, the RLS start-up)"
                 + (f"; {label}" if label else ""), fontsize=10)
    return _save(fig, path)


def movement(path: Path, fdc: MovementResult, ij: MovementResult, fig_name: str,
             label: str = "") -> str:
    """Figs 5.8-5.11: the reference trajectory, joint tracking errors and tip error against time,
    both schemes."""
    return _save(_movement(fdc, ij, fig_name, label), path)


def _movement(fdc: MovementResult, ij: MovementResult, fig_name: str, label: str,
              fig: Figure | None = None) -> Figure:
    """:func:`movement`'s figure, drawn into ``fig`` (another movement's) when it has its shape."""
    ref = np.asarray(fdc.reference_deg)
    errors = [np.asarray(r.joint_error_deg) for r in (fdc, ij)]
    data: Curves = [[(fdc.t_s, ref[:, j]) for j in range(2)] if len(ref) else [],
            *[[(r.t_s, e[:, j]) for j in range(2)] for r, e in zip((fdc, ij), errors)],
            [(fdc.t_s, fdc.tip_error_mm), (ij.t_s, ij.tip_error_mm)]]
    if fig is not None and _shaped(fig, data):
        _redraw(fig, data)
        axes = fig.axes
    else:
        fig = _figure("movement", 8, 10)
        axes = fig.subplots(4, 1, sharex=True)
        if len(ref):
            for j in range(2):
                axes[0].plot(fdc.t_s, ref[:, j], lw=1.2, label=f"reference, {JOINT[j]}")
        axes[0].set_ylabel("reference angle [deg]")
        axes[0].legend(fontsize=8)
        axes[0].grid(alpha=0.3)
        for ax, r, e, scheme in ((axes[1], fdc, errors[0], "FDC"), (axes[2], ij, errors[1], "IJ")):
            for j in range(2):
                ax.plot(r.t_s, e[:, j], lw=1, label=f"{scheme}, {JOINT[j]}")
            ax.set_ylabel("tracking error [deg]")
            ax.legend(fontsize=8)
            ax.grid(alpha=0.3)
        axes[3].plot(fdc.t_s, fdc.tip_error_mm, lw=1, label="FDC")
        axes[3].plot(ij.t_s, ij.tip_error_mm, lw=1, label="IJ")
        axes[3].set_ylabel("tip position error [mm]")
        axes[3].set_xlabel("time from the start of the movement [s]")
        axes[3].legend(fontsize=8)
        axes[3].grid(alpha=0.3)
    axes[0].set_title(f"{fig_name}: movement {fdc.name}" + (f"\n{label}" if label else ""),
                      fontsize=10, y=TITLE_Y)
    return fig


def movements(items: Sequence[tuple[Path, MovementResult, MovementResult, str]], label: str = ""
              ) -> list[str]:
    """:func:`movement` of each (path, FDC result, IJ result, figure name), drawn into one figure
    in turn."""
    fig: Figure | None = None
    names = []
    for path, fdc, ij, fig_name in items:
        fig = _movement(fdc, ij, fig_name, label, fig)
        names.append(_save(fig, path))
    return names


def ij_search(path: Path, trials: Sequence[Trial], label: str = "") -> str:
    """The IJ search: each candidate's score against ζ, one curve per natural frequency."""
    fig = _figure("ij_search", 12, 3.8)
    axes = fig.subplots(1, 2)
    for j, ax in enumerate(axes):
        mine = [t for t in trials if t.joint == j]
        for fn in sorted({t.natural_hz for t in mine}):
            pts = sorted((t.damping, t.max_error_deg) for t in mine if t.natural_hz == fn)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3, label=f"f_n = {fn:g} Hz")
        if mine:
            b = min(mine, key=lambda t: t.max_error_deg)
            ax.plot([b.damping], [b.max_error_deg], "k*", ms=10, label="chosen")
        ax.set_title(f"{JOINT[j]} (the other locked)", y=TITLE_Y)
        ax.set_xlabel("damping ratio ζ [1]")
        ax.set_ylabel("max tracking error in the trial [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if label:
        fig.suptitle(f"IJ search; {label}", fontsize=10)
    return _save(fig, path)


#: The figures to draw, set just before the drawing processes fork (they inherit it; nothing is
#: pickled but the index and the file names returned).
_JOBS: list[Callable[[], list[str]]] = []


def _draw(i: int) -> list[str]:
    return _JOBS[i]()


def _draw_all(jobs: list[Callable[[], list[str]]]) -> list[str]:
    """Run ``jobs`` (each draws and saves figures, returning their file names) over
    :func:`hil.parallel.workers` forked processes (two where a second core is free; matplotlib
    draws in one thread, and the figures are independent: the same PNGs either way); the file
    names in the order of the jobs. Forked, not spawned: the jobs are closures over the results,
    which the children inherit (nothing is pickled but the index and the file names)."""
    global _JOBS
    n = workers() if "fork" in multiprocessing.get_all_start_methods() else 1
    if n < 2 or len(jobs) < 2:
        return [name for job in jobs for name in job()]
    _JOBS = jobs
    try:
        with multiprocessing.get_context("fork").Pool(n) as pool:
            return [name for names in pool.map(_draw, range(len(jobs)), chunksize=1)
                    for name in names]
    finally:
        _JOBS = []


def _one(draw: Callable[[], str]) -> Callable[[], list[str]]:
    return lambda: [draw()]


def write_all(folder: Path, res: Chapter5Result, truth: Sequence[float] | None,
              label: str = "") -> dict[str, str]:
    """Every figure, each naming its run (``label``); returns {key: file name}. The excitation
    figures are drawn into one figure in turn, so are the movements' (:func:`excitations`,
    :func:`movements`); these two groups, the stepwise figure and the IJ search by
    :func:`workers` processes at once (:func:`_draw_all`)."""
    keys: list[str] = []
    jobs: list[Callable[[], list[str]]] = []
    names = {5000.0: "Fig 5.5", 6000.0: "Fig 5.6"}
    runs = []
    for n, run in enumerate(res.runs):
        keys.append(f"excitation_{n}")
        runs.append((folder / f"fig5_{5 + min(n, 1)}_excitation_{run.spec.level:g}.png", run,
                     names.get(run.spec.level, f"run {n + 1}")))
    if runs:
        jobs.append(partial(excitations, runs, label))
    by = {(r.name, r.scheme.split("-")[0]): r for r in res.movements}
    moves = []
    for k, name in enumerate(("I", "II", "III", "IV")):
        fdc, ij = by.get((name, "fdc")), by.get((name, "ij"))
        if fdc is not None and ij is not None:
            keys.append(f"movement_{name}")
            moves.append((folder / f"fig5_{8 + k}_movement_{name}.png", fdc, ij, f"Fig 5.{8 + k}"))
    if moves:
        jobs.append(partial(movements, moves, label))
    if res.stepwise:
        keys.append("stepwise")
        jobs.append(_one(partial(stepwise, folder / "fig5_7_stepwise.png", res, truth, label)))
    if res.ij_trials:
        keys.append("ij_search")
        jobs.append(_one(partial(ij_search, folder / "ij_search.png", res.ij_trials, label)))
    return dict(zip(keys, _draw_all(jobs)))
