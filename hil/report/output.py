"""Write a run's outputs into one folder: results.json, report.md, the figures, the CAN logs.

The folder is written staged (``hil.atomic.staged_dir``: a hidden ``.NAME.partial-PID`` beside
it) and moved into place whole when everything is written, so ``--out`` is complete or absent.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can

from hil.atomic import atomic_file
from hil.buses import log_writer
from hil.report import markdown, results

if TYPE_CHECKING:
    from hil.chapter5_session import RunOutcome

#: The CAN log the session writes (candump), and its Vector ASC copy.
LOG_NAME = "can.log"
ASC_NAME = "can.asc"


def prepare(out_dir: Path) -> Path:
    """Create the folder and check that files can be written in it."""
    out_dir.mkdir(parents=True, exist_ok=True)
    probe = out_dir / ".write-test"
    try:
        probe.write_text("")
    except OSError as exc:
        raise ValueError(f"--out: cannot write in {str(out_dir)!r}: {exc.strerror}") from None
    probe.unlink()
    return out_dir


def convert_log(src: Path, dst: Path, start: datetime | None = None) -> int:
    """Copy a CAN log into another python-can format (by extension; an ASC dated ``start``,
    ``hil.buses.AscWriter``), complete or not at all (``hil.atomic.atomic_file``); returns the
    frame count."""
    n = 0
    with atomic_file(dst) as tmp:
        writer = log_writer(str(tmp), start)
        try:
            with can.LogReader(str(src)) as reader:
                for msg in reader:
                    writer.on_message_received(msg)
                    n += 1
        finally:
            writer.stop()
    return n


def write_log(frames: Sequence[can.Message], dst: Path, start: datetime | None = None) -> int:
    """Write ``frames`` (as the session's CAN log listener received them) into a python-can log
    chosen by extension (an ASC dated ``start``), complete or not at all; returns the count. The
    same writers as :func:`convert_log` on the same frames, without reading a log back."""
    with atomic_file(dst) as tmp:
        writer = log_writer(str(tmp), start)
        try:
            for msg in frames:
                writer.on_message_received(msg)
        finally:
            writer.stop()
    return len(frames)


def write(out_dir: Path, outcome: RunOutcome, meta: dict[str, Any],
          start: datetime | None = None, frames: Sequence[can.Message] | None = None
          ) -> dict[str, Any]:
    """results.json, the figures and report.md (the log is already there); returns the document.
    ``frames`` is the count of frames in the log when there is one (the shutdown's frames
    included), else the rig's count. ``start``: the run's start, the ASC copy's date. ``frames``:
    the frames the log holds, kept in memory by the run; the ASC copy is written from them
    (otherwise from the log, read back)."""
    doc = results.build(outcome, meta)
    log = out_dir / LOG_NAME
    if log.exists():
        doc["frames"] = (convert_log(log, out_dir / ASC_NAME, start) if frames is None
                         else write_log(frames, out_dir / ASC_NAME, start))
        doc["can_logs"] = [LOG_NAME, ASC_NAME]
    from hil.report import figures  # matplotlib: imported only by the runs that draw

    figs = figures.write_all(out_dir, outcome.result, outcome.true_theta,
                             run_label(meta, out_dir))
    doc["figures"] = figs
    results.write(out_dir / "results.json", doc)
    (out_dir / "report.md").write_text(markdown.build(doc, figs))
    return doc


def run_label(meta: dict[str, Any], out_dir: Path) -> str:
    """What a figure says about its run: the folder's name (the staged folder's final name) and
    the settings that make the run."""
    name = out_dir.name
    if name.startswith(".") and ".partial-" in name:
        name = name[1:name.index(".partial-")]
    keys = ("robot", "seed", "fdc_model", "rate_hz")
    return f"run {name}: " + ", ".join(f"{k} {meta[k]}" for k in keys if k in meta)
