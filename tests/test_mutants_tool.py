"""``tools/mutants.py`` on a scratch tree of its own: a tiny package with a spec-bearing line and
one test, and a catalogue of one mutant that test catches and one it does not. The tool must
count one killed and one survived, exit 1 for the survivor, leave the tree unchanged, and refuse
a catalogue whose ``find`` text is absent or not unique with a one-line error naming the entry."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "mutants.py"

SOURCE = '''"""A drive's limit check."""


def clip(u: int, limit: int) -> int:
    """The demand clipped to +-limit."""
    if u > limit:
        return limit
    if u < -limit:
        return -limit
    return u
'''

TEST = '''from pkg.limits import clip


def test_upper_limit() -> None:
    """Above the limit: the limit (the lower side is not checked: a survivor's place)."""
    assert clip(11, 10) == 10
    assert clip(5, 10) == 5
'''

ENTRY = '''[[mutant]]
id = "{id}"
file = "pkg/limits.py"
find = "{find}"
replace = "{replace}"
tests = ["tests/test_limits.py"]
why = "a scratch entry"
'''


def _tree(tmp_path: Path, entries: list[tuple[str, str, str]]) -> tuple[Path, Path]:
    root = tmp_path / "tree"
    (root / "pkg").mkdir(parents=True)
    (root / "tests").mkdir()
    (root / "pkg" / "__init__.py").write_text("")
    (root / "pkg" / "limits.py").write_text(SOURCE)
    (root / "tests" / "test_limits.py").write_text(TEST)
    cat = tmp_path / "mutants.toml"
    cat.write_text("\n".join(ENTRY.format(id=i, find=f, replace=r) for i, f, r in entries))
    return root, cat


def _run(root: Path, cat: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(TOOL), "--root", str(root), "--catalogue", str(cat),
                           "--jobs", "2", "--scratch", str(cat.parent / "scratch")],
                          capture_output=True, text=True, timeout=300)


def test_one_killed_one_survived(tmp_path: Path) -> None:
    """The upper clip mutated is caught; the lower one is not: '1 killed, 1 survived', exit 1,
    a line per entry, and the tree as it was."""
    root, cat = _tree(tmp_path, [("upper-clip", "if u > limit:", "if u > limit + 1:"),
                                 ("lower-clip", "if u < -limit:", "if u < -limit - 1:")])
    proc = _run(root, cat)
    lines = proc.stdout.strip().splitlines()
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert lines[-1] == "1 killed, 1 survived"
    assert any(ln.startswith("killed") and "upper-clip" in ln for ln in lines)
    assert any(ln.startswith("SURVIVED") and "lower-clip" in ln for ln in lines)
    assert (root / "pkg" / "limits.py").read_text() == SOURCE


def test_all_killed_exits_0(tmp_path: Path) -> None:
    root, cat = _tree(tmp_path, [("upper-clip", "return limit\\n", "return u\\n")])
    proc = _run(root, cat)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "1 killed, 0 survived"


@pytest.mark.parametrize("find,count", [("if u >= limit:", 0), ("return", 3)])
def test_a_find_text_absent_or_not_unique_is_refused(tmp_path: Path, find: str, count: int) -> None:
    """Nothing runs: one line on stderr naming the entry, the file and how often the text occurs."""
    root, cat = _tree(tmp_path, [("upper-clip", "if u > limit:", "if u > limit + 1:"),
                                 ("bad-entry", find, "x")])
    proc = _run(root, cat)
    assert proc.returncode == 2 and proc.stdout == ""
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert "'bad-entry'" in err[0] and f"occurs {count} times in pkg/limits.py" in err[0]
