"""Outputs that are complete or absent: a folder staged beside its place and moved there whole, and
files written under a temporary name and renamed over their place.

A reader never sees a half-written result: until the final ``os.rename`` the work is in a hidden
sibling whose name says it is partial (``.NAME.partial-PID``, the extension kept), so a run killed
at any point (SIGINT, SIGTERM, SIGKILL, a power cut) leaves the destination as it was, complete,
or absent.
A rename within one folder is atomic on POSIX. An existing destination is replaced only when asked
(``force``), and then only once the new one is complete: the old one is first moved aside
(``.NAME.old-PID``), the new one renamed into place, then the old one deleted; killed between the
two renames, the destination is absent and the old one is still there under its aside name.

Use it for anything a command writes that a reader could mistake for a whole result::

    check_new_dir(out, force, "--out")           # before the work starts
    with staged_dir(out, force) as tmp:          # tmp is empty and on the same file system
        ... write into tmp ...
    # here ``out`` is the complete folder; on an exception nothing is left but what was there

    with atomic_file("table.json") as tmp:        # a Path beside the file
        tmp.write_text(...)
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: what marks a staged (incomplete) folder or file: ``.NAME`` + this + the writer's PID
PARTIAL = ".partial-"


def _sibling(path: Path, tag: str) -> Path:
    """``.STEM<tag>PID.EXT`` beside ``path`` (the extension kept: python-can picks a log's format
    by it)."""
    return path.with_name(f".{path.stem}{tag}{os.getpid()}{path.suffix}")


def check_new_dir(path: Path, force: bool, option: str = "--out") -> None:
    """Refuse an existing destination unless ``force``, and a path that cannot be a folder, before
    the work starts (one line naming ``option``)."""
    if not str(path).strip() or path.resolve() == Path.cwd().resolve():
        raise ValueError(f"{option}: must name a new folder, got {str(path)!r} (the current "
                         "directory)")
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option}: {str(path)!r} is a file; give a folder")
    if path.exists() and not force:
        raise ValueError(f"{option}: {str(path)!r} exists (an earlier run's results); give "
                         "another folder, or --force to replace it once this run completes")


def _missing_parents(path: Path) -> list[Path]:
    out = []
    p = path.parent
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


@contextmanager
def staged_dir(path: Path, force: bool = False) -> Iterator[Path]:
    """A fresh empty folder beside ``path``; renamed to ``path`` when the block ends without an
    exception (replacing an existing ``path`` only with ``force``); removed on any exception, with
    any parent folder this call created."""
    check_new_dir(path, force)
    made = _missing_parents(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _sibling(path, PARTIAL)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        yield tmp
        publish_dir(tmp, path, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in made:  # deepest first
            try:
                p.rmdir()
            except OSError:
                break
        raise


def publish_dir(tmp: Path, path: Path, force: bool) -> None:
    """Move the complete folder ``tmp`` to ``path`` (an existing one only with ``force``)."""
    if path.exists():
        if not force:
            raise ValueError(f"--out: {str(path)!r} appeared during the run; the results are in "
                             f"{str(tmp)!r}")
        old = _sibling(path, ".old-")
        if old.exists():
            shutil.rmtree(old)
        os.rename(path, old)
        os.rename(tmp, path)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, path)


@contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``: write it, and it replaces ``path`` when the block ends
    without an exception (removed on an exception; ``path`` is then as it was)."""
    final = Path(path)
    tmp = _sibling(final, PARTIAL)
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """``Path.write_text``, complete or not at all."""
    with atomic_file(path) as tmp:
        tmp.write_text(text)


def partial_path(path: str | Path) -> Path:
    """Where a file for ``path`` is written until it is complete (``.STEM.partial-PID.EXT``)."""
    return _sibling(Path(path), PARTIAL)


@contextmanager
def finished_or_removed(path: Path | None) -> Iterator[None]:
    """For a writer that takes a path (a CAN log written during a run): it writes
    :func:`partial_path` ``(path)``; when the block ends without an exception that file replaces
    ``path``, on an exception it is removed. ``None``: nothing to do."""
    if path is None:
        yield
        return
    tmp = partial_path(path)
    try:
        yield
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
