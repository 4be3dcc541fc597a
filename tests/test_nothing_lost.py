"""Runs that lose nothing: an output folder is complete or absent (staged, moved into place whole),
an existing one is refused unless --force and never damaged by a failed or killed run, and files
written during a run (--log, --json) are complete at their path or absent."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hil import atomic
from hil.cli import main

REPO = Path(__file__).resolve().parents[1]


def _default_sigint() -> None:
    """In the child before exec: SIGINT as at a terminal (a shell's background job, as CI may run
    the tests in, inherits it ignored, and Python then installs no KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _tree(p: Path) -> dict[str, bytes]:
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


def test_staged_dir_appears_whole_or_not_at_all(tmp_path: Path) -> None:
    """Inside the block the destination does not exist (the work is in a hidden .partial sibling);
    after it, it holds everything; an exception leaves nothing, not even the parents it made."""
    out = tmp_path / "a" / "b" / "run"
    with atomic.staged_dir(out) as tmp:
        assert not out.exists() and tmp.parent == out.parent and ".partial-" in tmp.name
        (tmp / "x.txt").write_text("1")
    assert _tree(out) == {"x.txt": b"1"} and sorted(os.listdir(out.parent)) == ["run"]
    with pytest.raises(RuntimeError), atomic.staged_dir(tmp_path / "c" / "d" / "run") as tmp:
        (tmp / "x.txt").write_text("1")
        raise RuntimeError("the run failed")
    assert os.listdir(tmp_path) == ["a"]  # c/d removed with the staged folder


def test_existing_folder_refused_unless_force_and_replaced_only_when_complete(tmp_path: Path) -> None:
    """An existing destination is refused; with force it is kept as it was through a failure and
    replaced only by a complete folder."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "results.json").write_text("old")
    with pytest.raises(ValueError, match="exists.*--force"):
        atomic.check_new_dir(out, force=False)
    with pytest.raises(KeyboardInterrupt), atomic.staged_dir(out, force=True) as tmp:
        (tmp / "results.json").write_text("new, half")
        raise KeyboardInterrupt
    assert _tree(out) == {"results.json": b"old"} and os.listdir(tmp_path) == ["run"]
    with atomic.staged_dir(out, force=True) as tmp:
        (tmp / "results.json").write_text("new")
    assert _tree(out) == {"results.json": b"new"} and os.listdir(tmp_path) == ["run"]


@pytest.mark.parametrize("bad", ["", ".", "file"])
def test_new_dir_must_be_a_new_folder(tmp_path: Path, bad: str, monkeypatch: pytest.MonkeyPatch
                                      ) -> None:
    """'' and '.' (the current directory) and a file are no output folder."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="--out"):
        atomic.check_new_dir(Path(bad), force=True)


def test_atomic_file_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    """A file is replaced only by a complete one; the temporary keeps the extension."""
    f = tmp_path / "t.json"
    f.write_text("old")
    with pytest.raises(RuntimeError), atomic.atomic_file(f) as tmp:
        assert tmp.suffix == ".json" and tmp.name.startswith(".t.partial-")
        tmp.write_text("half")
        raise RuntimeError
    assert f.read_text() == "old" and os.listdir(tmp_path) == ["t.json"]
    atomic.write_text(f, "new")
    assert f.read_text() == "new" and os.listdir(tmp_path) == ["t.json"]


def test_run_into_an_existing_out_is_refused_before_work(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's case: a second run (or one that fails on its bus) into an existing --out does not
    touch it: one line, exit 1, the earlier results byte for byte as they were."""
    out = tmp_path / "keep"
    out.mkdir()
    (out / "can.log").write_text("(0.000000) can0 080# T\n")
    (out / "results.json").write_text('{"frames": 1}')
    before = _tree(out)
    for argv in (["run", "--out", str(out)],
                 ["run", "--out", str(out), "--interface", "socketcan", "--channel", "vcan0"]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error: --out:") and "--force" in err
    assert _tree(out) == before


def test_failed_run_with_force_leaves_the_old_folder(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """--force with a run that fails (no SocketCAN here): the old folder stays whole, nothing
    else is left beside it."""
    out = tmp_path / "keep"
    out.mkdir()
    (out / "results.json").write_text("old")
    assert main(["run", "--out", str(out), "--force", "--interface", "socketcan",
                 "--channel", "vcan0"]) == 1
    assert "no SocketCAN" in capsys.readouterr().err
    assert _tree(out) == {"results.json": b"old"} and os.listdir(tmp_path) == ["keep"]


def test_failed_default_run_leaves_no_runs_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's 0-byte runs/<ts>/can.log: a run that fails leaves no runs/ at all."""
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--interface", "socketcan", "--channel", "vcan0"]) == 1
    capsys.readouterr()
    assert os.listdir(tmp_path) == []


def _start(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-m", "hil", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_default_sigint)


def _signal_each_when_ready(procs: list[subprocess.Popen[bytes]], ready: list[Callable[[], bool]],
                            sigs: list[int], timeout_s: float = 120.0) -> list[bytes]:
    """Send ``sigs[i]`` to process ``i`` at its first poll where ``ready[i]()`` holds (the processes
    run side by side, each signalled at the point it would be alone); returns their stderr."""
    waiting = list(range(len(procs)))
    t_end = time.monotonic() + timeout_s
    try:
        while waiting:
            for i in [i for i in waiting if ready[i]()]:
                procs[i].send_signal(sigs[i])
                waiting.remove(i)
            if waiting:
                if time.monotonic() > t_end:
                    raise AssertionError("timed out")
                time.sleep(0.05)
        return [p.communicate(timeout=120)[1] for p in procs]
    finally:
        for p in procs:
            p.kill()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
@pytest.mark.parametrize("when", ["staged", "log-growing"])
def test_killed_run_leaves_out_absent_and_an_old_one_intact(tmp_path: Path, sig: int, when: str
                                                           ) -> None:
    """`hil run --out D` killed once the staged folder exists, or once its CAN log is growing: D is
    absent (and with --force over an earlier D, that D is as it was). SIGINT cleans up the staged
    folder and ends in one `error: interrupted` line; SIGKILL leaves it, hidden and named partial."""
    cases: list[tuple[bool, Path, Path, dict[str, bytes] | None]] = []
    for force in (False, True):
        case = tmp_path / f"force-{force}"
        case.mkdir()
        out = case / "D"
        if force:
            out.mkdir()
            (out / "report.md").write_text("the earlier run")
        cases.append((force, case, out, _tree(out) if force else None))
    # the two runs (without and with --force) side by side, each signalled once it is ready
    procs = [_start(["run", "--out", str(out), "--quiet"] + (["--force"] if force else []), case)
             for force, case, out, _ in cases]

    def staged(case: Path) -> list[Path]:
        return [p for p in case.iterdir() if ".partial-" in p.name]

    def ready(case: Path) -> bool:
        s = staged(case)
        if when == "staged":
            return bool(s)
        return bool(s) and (s[0] / "can.log").exists() and (s[0] / "can.log").stat().st_size > 0

    errs = _signal_each_when_ready(procs, [functools.partial(ready, case) for _, case, _, _ in cases],
                                   [sig, sig])
    for (force, case, out, before), proc, err in zip(cases, procs, errs):
        if force:
            assert _tree(out) == before
        else:
            assert not out.exists()
        names = [p.name for p in case.iterdir()]
        if sig == signal.SIGINT:
            assert proc.returncode == 130 and names == (["D"] if force else [])
            assert err.decode().strip().splitlines()[-1] == "error: interrupted"
            assert b"Traceback" not in err
        else:
            assert proc.returncode == -signal.SIGKILL
            assert all(n == "D" or (n.startswith(".D.partial-")) for n in names), names


def test_killed_movements_run_leaves_no_log_that_looks_whole(tmp_path: Path) -> None:
    """`--job movements --log x.log` killed while the log grows: no x.log (the frames so far are
    in a hidden .x.partial-PID.log); interrupted, not even that."""
    def growing(case: Path) -> bool:
        parts = [p for p in case.iterdir() if ".partial-" in p.name]
        return bool(parts) and parts[0].stat().st_size > 0

    sigs = [signal.SIGINT, signal.SIGKILL]
    cases = [tmp_path / sig.name for sig in sigs]
    for case in cases:
        case.mkdir()
    # the two runs side by side, each signalled once its log grows
    procs = [_start(["run", "--job", "movements", "--quiet", "--log", "x.log"], case) for case in cases]
    _signal_each_when_ready(procs, [functools.partial(growing, case) for case in cases], sigs)
    for sig, case in zip(sigs, cases):
        names = os.listdir(case)
        assert "x.log" not in names
        assert names == [] if sig == signal.SIGINT else all(".partial-" in n for n in names)
