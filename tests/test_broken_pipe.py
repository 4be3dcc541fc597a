"""A reader that stops early (`hil conformance --list | head -1`) ends the command quietly: no
traceback, no `error:` line, as Unix tools do."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_closed_pipe_ends_quietly() -> None:
    """The list is longer than the pipe's reader takes: the command says nothing on stderr."""
    proc = subprocess.run(f"'{sys.executable}' -m hil conformance --list | head -1", shell=True,
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.stdout.count("\n") == 1 and proc.stdout.strip()
    assert proc.stderr == "", proc.stderr
