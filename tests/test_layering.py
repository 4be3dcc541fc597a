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
