"""The mutant catalogue: each entry of ``tools/mutants.toml`` is a one-line change to a spec-bearing
line and the tests that must catch it. For each entry, in a scratch copy of the tree, replace the
entry's ``find`` text (which must occur exactly once in its file) by ``replace``, run only the
entry's tests, and count the mutant killed when they fail; exit 1 on a survivor.

    python tools/mutants.py [--catalogue FILE] [--root DIR] [--jobs N] [--only ID,ID] [--list]

An entry (TOML array of tables ``[[mutant]]``, all six keys, nothing else)::

    [[mutant]]
    id = "cia402-fault-reset-on-edge"          # unique, kebab-case
    file = "protocol/cia402.py"
    find = "exact text, unique in that file"   # replaced once
    replace = "the mutated text"
    tests = ["tests/test_cia402_walk.py::test_fault_reset_needs_rising_edge"]
    why = "CiA 402: fault reset acts on the 0->1 edge of controlword bit 7"

The whole catalogue is checked before any test runs (a one-line error naming the entry). The
entries run ``--jobs`` at a time (default: the machine's cores, at most 2), each worker in its own
scratch copy of the tracked files (``git ls-files``; every file of the tree where it is not a git
work tree): the file is mutated, ``python -m pytest -q -x -p no:cacheprovider -n 0 TESTS`` runs there
with the scratch copy first on ``sys.path``, and the file is restored. The scratch copies keep
their paths from run to run (under the temporary directory, one set per tree) and numba's disk
cache lives beside them, so the plant's and the quiet cycle's kernels compile once, not once per
entry. pytest's exit status 1 (tests failed) or 2 (collection failed: the mutant broke an import)
is a kill; 0 is a survivor; any other status (no test collected, a test id that does not exist) or
a timeout is an error, which fails the run like a survivor.
"""

from __future__ import annotations

import argparse
import fcntl
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KEYS = ("id", "file", "find", "replace", "tests", "why")
ID_RE = re.compile(r"^[a-z0-9]+(-[a-z0-9]+)*$")
ROOT = Path(__file__).resolve().parent.parent
TIMEOUT_S = 600.0  #: one entry's tests at most [s]


class CatalogueError(ValueError):
    """A catalogue that cannot run: the message is one line naming the file and the entry."""


@dataclass(frozen=True)
class Mutant:
    id: str
    file: str  #: relative to the tree's root
    find: str
    replace: str
    tests: tuple[str, ...]
    why: str


@dataclass(frozen=True)
class Outcome:
    mutant: Mutant
    verdict: str  #: "killed", "survived" or "error"
    seconds: float
    detail: str = ""


def load(catalogue: Path, root: Path) -> list[Mutant]:
    """The catalogue's entries, each checked against the tree at ``root``: all six keys and no
    other, a unique kebab-case id, a file in the tree in which ``find`` occurs exactly once, a
    ``replace`` that differs from it, test files that exist."""
    where = str(catalogue)
    try:
        doc = tomllib.loads(catalogue.read_text(encoding="utf-8"))
    except OSError as exc:
        raise CatalogueError(f"{where}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CatalogueError(f"{where}: not TOML: {exc}") from None
    extra = set(doc) - {"mutant"}
    if extra:
        raise CatalogueError(f"{where}: unknown top-level key(s) {', '.join(sorted(extra))}; "
                             "accepted: [[mutant]] tables")
    entries = doc.get("mutant", [])
    if not isinstance(entries, list) or not entries:
        raise CatalogueError(f"{where}: no [[mutant]] entries")
    out: list[Mutant] = []
    seen: set[str] = set()
    for n, e in enumerate(entries, 1):
        if not isinstance(e, dict):
            raise CatalogueError(f"{where}: mutant #{n}: not a table")
        name = f"mutant #{n}" + (f" {e['id']!r}" if isinstance(e.get("id"), str) else "")
        missing = [k for k in KEYS if k not in e]
        unknown = sorted(set(e) - set(KEYS))
        if missing or unknown:
            raise CatalogueError(f"{where}: {name}: " + "; ".join(
                ([f"missing key(s) {', '.join(missing)}"] if missing else [])
                + ([f"unknown key(s) {', '.join(unknown)}"] if unknown else []))
                + f" (keys: {', '.join(KEYS)})")
        for k in ("id", "file", "find", "replace", "why"):
            if not isinstance(e[k], str) or (k != "replace" and not e[k]):
                raise CatalogueError(f"{where}: {name}: {k} must be a non-empty string")
        tests = e["tests"]
        if (not isinstance(tests, list) or not tests
                or not all(isinstance(t, str) and t for t in tests)):
            raise CatalogueError(f"{where}: {name}: tests must be a non-empty list of test ids")
        if not ID_RE.match(e["id"]):
            raise CatalogueError(f"{where}: {name}: id must be kebab-case (a-z, 0-9, '-')")
        if e["id"] in seen:
            raise CatalogueError(f"{where}: {name}: id used twice")
        seen.add(e["id"])
        path = root / e["file"]
        if not path.is_file() or root.resolve() not in path.resolve().parents:
            raise CatalogueError(f"{where}: {name}: file {e['file']!r} is not a file of {root}")
        count = path.read_text(encoding="utf-8").count(e["find"])
        if count != 1:
            raise CatalogueError(f"{where}: {name}: find text occurs {count} times in {e['file']} "
                                 "(it must occur exactly once)")
        if e["find"] == e["replace"]:
            raise CatalogueError(f"{where}: {name}: replace is the find text (no mutation)")
        for t in tests:
            test_file = t.split("::", 1)[0]
            if not (root / test_file).is_file():
                raise CatalogueError(f"{where}: {name}: test file {test_file!r} not found")
        out.append(Mutant(e["id"], e["file"], e["find"], e["replace"], tuple(tests), e["why"]))
    return out


def tree_files(root: Path) -> list[str]:
    """The tree's files relative to ``root``: git's tracked and untracked-unignored ones (the
    work tree's contents, uncommitted edits included), or every file outside caches and VCS."""
    try:
        listed = subprocess.run(
            ["git", "-C", str(root), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            check=True, capture_output=True).stdout.decode()
        return sorted({f for f in listed.split("\0") if f and (root / f).is_file()})
    except (OSError, subprocess.CalledProcessError):
        skip = {".git", "__pycache__", ".pytest_cache", ".mypy_cache", ".ruff_cache", ".venv",
                ".venv-ci"}
        out = []
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = [d for d in dirnames if d not in skip and not d.endswith(".egg-info")]
            out += [os.path.relpath(os.path.join(dirpath, f), root) for f in filenames]
        return sorted(out)


def sync_tree(root: Path, files: list[str], dest: Path) -> None:
    """Make ``dest`` a copy of ``files`` of ``root``, keeping each file's mtime (numba's cache
    stamps) and leaving files that are already identical alone."""
    dest.mkdir(parents=True, exist_ok=True)
    wanted = set(files)
    for dirpath, _dirnames, filenames in os.walk(dest):
        for f in filenames:
            rel = os.path.relpath(os.path.join(dirpath, f), dest)
            if rel not in wanted and "__pycache__" not in rel.split(os.sep):
                os.unlink(os.path.join(dirpath, f))
    for rel in files:
        src, dst = root / rel, dest / rel
        s = src.stat()
        try:
            d = dst.stat()
            if d.st_size == s.st_size and d.st_mtime_ns == s.st_mtime_ns:
                continue
        except FileNotFoundError:
            dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)


@contextmanager
def scratch_base(root: Path, where: Path | None = None) -> Iterator[Path]:
    """The directory holding the workers' scratch copies and numba's cache: ``where``, or the
    same path under the temporary directory for the same tree from run to run; a fresh one while
    another run holds it."""
    if where is None:
        key = hashlib.sha1(str(root.resolve()).encode()).hexdigest()[:10]
        where = Path(tempfile.gettempdir()) / f"icddr-mutants-{os.getuid()}-{key}"
    base = where
    base.mkdir(parents=True, exist_ok=True)
    lock = open(base / "lock", "w")  # noqa: SIM115 (held for the run)
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            with tempfile.TemporaryDirectory(prefix="icddr-mutants-") as fresh:
                yield Path(fresh)
            return
        yield base
    finally:
        lock.close()


def _drop_bytecode(path: Path) -> None:
    """Remove the file's cached bytecode: a mutant written in the same second as another of the
    same size would otherwise pass Python's (mtime, size) check and run the other's code."""
    for pyc in (path.parent / "__pycache__").glob(f"{path.stem}.*.pyc"):
        pyc.unlink(missing_ok=True)


def run_one(m: Mutant, root: Path, scratch: Path, numba_cache: Path, timeout_s: float) -> Outcome:
    """Mutate ``m.file`` in ``scratch``, run ``m.tests`` there, restore the file."""
    t0 = time.monotonic()
    target = scratch / m.file
    text = (root / m.file).read_text(encoding="utf-8")
    target.write_text(text.replace(m.find, m.replace, 1), encoding="utf-8")
    _drop_bytecode(target)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(scratch)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])),
        NUMBA_CACHE_DIR=str(numba_cache))
    # -n 0: a mutant's few tests in one process (pyproject's addopts would start two workers)
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-n", "0", *m.tests]
    try:
        proc = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True,
                              timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return Outcome(m, "error", time.monotonic() - t0, f"tests still running after {timeout_s:g} s")
    finally:
        shutil.copy2(root / m.file, target)
        _drop_bytecode(target)
    dt = time.monotonic() - t0
    if proc.returncode in (1, 2):
        return Outcome(m, "killed", dt)
    tail = (proc.stdout.strip().splitlines() or [""])[-1]
    if proc.returncode == 0:
        return Outcome(m, "survived", dt, f"its tests passed ({tail})")
    lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
    return Outcome(m, "error", dt, f"pytest exit {proc.returncode}: "
                   + (lines[-1] if lines else "no output"))


def run(mutants: list[Mutant], root: Path, jobs: int, timeout_s: float = TIMEOUT_S,
        out: Any = sys.stdout, scratch: Path | None = None) -> list[Outcome]:
    """Every entry, ``jobs`` at a time, a line per entry as it ends."""
    files = tree_files(root)
    outcomes: list[Outcome] = []
    print_lock = threading.Lock()
    with scratch_base(root, scratch) as base:
        numba_cache = base / "numba-cache"
        workers = [base / f"w{i}" for i in range(max(1, min(jobs, len(mutants))))]
        free = list(workers)
        free_lock = threading.Lock()

        def prepare(w: Path) -> None:
            sync_tree(root, files, w)

        with ThreadPoolExecutor(len(workers)) as pool:
            list(pool.map(prepare, workers))

        def task(m: Mutant) -> Outcome:
            with free_lock:
                w = free.pop()
            try:
                o = run_one(m, root, w, numba_cache, timeout_s)
            finally:
                with free_lock:
                    free.append(w)
            with print_lock:
                word = {"killed": "killed  ", "survived": "SURVIVED", "error": "ERROR   "}[o.verdict]
                print(f"{word} {m.id} ({m.file}, {o.seconds:.1f} s)"
                      + (f": {o.detail}" if o.detail else ""), file=out, flush=True)
            return o

        with ThreadPoolExecutor(len(workers)) as pool:
            outcomes = list(pool.map(task, mutants))
    return outcomes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tools/mutants.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--catalogue", type=Path, default=None,
                    help="the catalogue (default tools/mutants.toml of the tree)")
    ap.add_argument("--root", type=Path, default=ROOT, help="the tree to mutate (default this one)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="entries run at once, in [1, 16] (default the cores, at most 2)")
    ap.add_argument("--only", default=None, help="comma-separated ids to run (default all)")
    ap.add_argument("--timeout", type=float, default=TIMEOUT_S,
                    help=f"one entry's tests at most [s] (default {TIMEOUT_S:g})")
    ap.add_argument("--scratch", type=Path, default=None,
                    help="where the scratch copies and numba's cache live (default: a directory "
                    "per tree under the temporary directory, kept from run to run)")
    ap.add_argument("--list", action="store_true", help="check the catalogue, list it, run nothing")
    args = ap.parse_args(argv)
    if not 1 <= args.jobs <= 16:
        ap.exit(2, f"error: --jobs: got {args.jobs}; accepted: 1 to 16\n")
    root = args.root.resolve()
    catalogue = args.catalogue if args.catalogue is not None else root / "tools" / "mutants.toml"
    try:
        mutants = load(catalogue, root)
    except CatalogueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.only:
        want = [s.strip() for s in args.only.split(",") if s.strip()]
        unknown = sorted(set(want) - {m.id for m in mutants})
        if unknown:
            print(f"error: --only: no entry {', '.join(unknown)} in {catalogue}", file=sys.stderr)
            return 2
        mutants = [m for m in mutants if m.id in want]
    if args.list:
        for m in mutants:
            print(f"{m.id}: {m.file}: {m.why}")
        return 0
    outcomes = run(mutants, root, args.jobs, args.timeout, scratch=args.scratch)
    killed = sum(o.verdict == "killed" for o in outcomes)
    survived = sum(o.verdict == "survived" for o in outcomes)
    errors = sum(o.verdict == "error" for o in outcomes)
    if errors:
        print(f"{errors} entr{'y' if errors == 1 else 'ies'} could not run (see ERROR above)")
    print(f"{killed} killed, {survived} survived")
    return 0 if survived == 0 and errors == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
