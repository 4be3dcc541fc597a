"""The layering rule: master and axis_fw use only protocol among our packages; axis_fw is pure."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = {"protocol", "axis_fw", "master", "hil"}
ALLOWED = {
    "protocol": {"protocol"},
    "axis_fw": {"protocol", "axis_fw"},
    "master": {"protocol", "master"},
    "hil": OURS,
}
FORBIDDEN_IN_FW = {"asyncio", "threading", "time", "can", "socket", "multiprocessing", "datetime"}


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_only_what_it_may(package: str) -> None:
    files = list((ROOT / package).rglob("*.py"))
    assert files
    for f in files:
        ours = imports_of(f) & OURS
        assert ours <= ALLOWED[package], f"{f.relative_to(ROOT)} imports {ours - ALLOWED[package]}"


def test_axis_firmware_is_pure() -> None:
    """No asyncio, threading, wall clock or python-can in the firmware."""
    for f in (ROOT / "axis_fw").rglob("*.py"):
        bad = imports_of(f) & FORBIDDEN_IN_FW
        assert not bad, f"{f.relative_to(ROOT)} imports {bad}"


def test_the_report_only_reads_results() -> None:
    """``hil.report`` builds results.json, report.md and the figures from a run's results: at
    run time none of its modules imports what runs a session (the rig, the session, its clocks,
    the chapter-5 runner beside the session); annotations only, under ``TYPE_CHECKING``."""
    runners = {"hil.rig", "hil.session", "hil.clock", "hil.chapter5_session", "hil.quiet_run"}
    for f in sorted((ROOT / "hil" / "report").glob("*.py")):
        tree = ast.parse(f.read_text())
        typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                       and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
                       for n in ast.walk(node)}
        found = set()
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                found.add(node.module)
        assert not found & runners, f"{f.relative_to(ROOT)} imports {found & runners}"
