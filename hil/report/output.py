"""Write a run's outputs into one folder: results.json, report.md, the figures, the CAN logs."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import can

from hil.report import markdown, results

if TYPE_CHECKING:
    from hil.chapter5_session import RunOutcome

#: The CAN log the session writes (candump), and its Vector ASC copy.
LOG_NAME = "can.log"
ASC_NAME = "can.asc"


def prepare(out_dir: Path) -> Path:
    """Create the folder and check that files can be written in it (before the run)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    probe = out_dir / ".write-test"
    try:
        probe.write_text("")
    except OSError as exc:
        raise ValueError(f"--out: cannot write in {str(out_dir)!r}: {exc.strerror}") from None
    probe.unlink()
    return out_dir


def convert_log(src: Path, dst: Path) -> int:
    """Copy a CAN log into another python-can format (by extension); returns the frame count."""
    n = 0
    with can.LogReader(str(src)) as reader, can.Logger(str(dst)) as writer:
        for msg in reader:
            writer.on_message_received(msg)
            n += 1
    return n


def write(out_dir: Path, outcome: RunOutcome, meta: dict[str, Any]) -> dict[str, Any]:
    """results.json, the figures and report.md (the log is already there); returns the document."""
    doc = results.build(outcome, meta)
    log = out_dir / LOG_NAME
    if log.exists():
        convert_log(log, out_dir / ASC_NAME)
        doc["can_logs"] = [LOG_NAME, ASC_NAME]
    from hil.report import figures  # matplotlib: imported only by the runs that draw

    figs = figures.write_all(out_dir, outcome.result, outcome.true_theta)
    doc["figures"] = figs
    results.write(out_dir / "results.json", doc)
    (out_dir / "report.md").write_text(markdown.build(doc, figs))
    return doc
