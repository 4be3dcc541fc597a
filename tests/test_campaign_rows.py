"""Campaigns that lose nothing: each row on disk as its run ends (JSON Lines beside the table), a
dead worker's run is a row that says so, --resume runs only the missing rows, and a campaign's size
is shown (runs, estimated time) and bounded before it starts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from hil import campaign
from hil.campaign import RunSpec, grid, read_rows, row_line, rows_path, run_campaign
from hil.cli import main
from master.experiment import MovementResult

REPO = Path(__file__).resolve().parents[1]


def _default_sigint() -> None:
    """In the child before exec: SIGINT as at a terminal (a shell's background job, as CI may run
    the tests in, inherits it ignored, and Python then installs no KeyboardInterrupt handler)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def fake_default(seed: int, overrides: dict[str, Any]) -> tuple[list[MovementResult], float]:
    """A stand-in for the default experiment: seed 5's worker is killed (SIGKILL) mid-run; the
    others give a tip error of seed / 10 mm (a hand-checkable table)."""
    if seed == 5 and os.environ.get("HIL_TEST_KILL_SEED5") == "1":
        os.kill(os.getpid(), signal.SIGKILL)
    return [MovementResult("I", "fdc-pd", seed / 10, (0.0, 0.0))], 1.0


def test_dead_worker_is_a_row_and_the_others_complete(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """`campaign --seeds 0-7 --workers 2` with the worker of seed 5 killed: 8 rows in the table and
    in the .rows.jsonl, seed 5's with the signal named, the others' numbers as computed; exit 1."""
    monkeypatch.setattr(campaign, "run_default", fake_default)
    monkeypatch.setenv("HIL_TEST_KILL_SEED5", "1")
    table = tmp_path / "t.json"
    assert main(["campaign", "--seeds", "0-7", "--workers", "2", "--json", str(table),
                 "--quiet"]) == 1
    rows = json.loads(table.read_text())["rows"]
    assert [r["seed"] for r in rows] == list(range(8))
    failed = [r for r in rows if r["error"]]
    assert [r["seed"] for r in failed] == [5] and "SIGKILL" in failed[0]["error"]
    assert [r["tip_error_mm"].get("I/fdc-pd") for r in rows if not r["error"]] == [
        s / 10 for s in (0, 1, 2, 3, 4, 6, 7)]
    on_disk = read_rows(rows_path(str(table)))
    assert sorted(r.seed for r in on_disk) == list(range(8))
    out = capsys.readouterr().out
    assert out.count("FAILED: WorkerDied") == 1


def test_resume_runs_only_the_missing_rows(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C after 6 of 8 runs: the 6 rows are on disk and the message says so on a line of its
    own; a second start without --resume is refused; --resume runs seeds 6 and 7 only, and the
    table equals a campaign run in one go."""
    ran: list[int] = []

    def interrupted_at_6(seed: int, overrides: dict[str, Any]) -> tuple[list[MovementResult], float]:
        if seed == 6:
            raise KeyboardInterrupt
        ran.append(seed)
        return fake_default(seed, overrides)

    monkeypatch.setattr(campaign, "run_default", interrupted_at_6)
    table = tmp_path / "t.json"
    argv = ["campaign", "--seeds", "0-7", "--workers", "1", "--json", str(table)]
    assert main(argv) == 130
    err = capsys.readouterr().err
    last = err.strip().split("\n")[-1]
    assert last.startswith("error: interrupted; the finished rows are in ") and "--resume" in last
    assert not table.exists() and len(read_rows(rows_path(str(table)))) == 6
    assert main(argv) == 1 and "--resume" in capsys.readouterr().err
    ran.clear()
    monkeypatch.setattr(campaign, "run_default", fake_default)
    monkeypatch.setattr(campaign, "run_default", lambda s, o: (ran.append(s), fake_default(s, o))[1])
    assert main(argv + ["--resume"]) == 0
    assert ran == [6, 7]
    resumed = json.loads(table.read_text())
    one_go = campaign.table(run_campaign(grid([None], list(range(8)), []), workers=1))
    assert resumed == one_go


def test_a_cut_last_line_is_run_again(tmp_path: Path) -> None:
    """A kill while a row was being written leaves a last line without its newline: that row is
    left out (run again); a bad line elsewhere names the file and line."""
    spec = RunSpec(None, (), 3)
    row = campaign.failed_row(spec, "x")
    p = tmp_path / "r.jsonl"
    p.write_text(row_line(row) + row_line(row)[:20])
    assert read_rows(str(p)) == [row]
    p.write_text("{bad\n" + row_line(row))
    with pytest.raises(ValueError, match="r.jsonl:1"):
        read_rows(str(p))


def test_interrupted_campaign_in_a_subprocess_keeps_its_rows(tmp_path: Path) -> None:
    """SIGINT to a real `python -m hil campaign --workers 2` process once rows are on disk: exit 130,
    the last stderr line is the message alone (not glued to the bar), no traceback, the rows kept
    and well-formed."""
    script = tmp_path / "c.py"
    script.write_text(
        "import time, sys\n"
        "from hil import campaign\n"
        "from master.experiment import MovementResult\n"
        "def slow(seed, o):\n"
        "    time.sleep(0.4)\n"
        "    return [MovementResult('I', 'fdc-pd', seed / 10, (0.0, 0.0))], 1.0\n"
        "campaign.run_default = slow\n"
        "from hil.cli import main\n"
        "raise SystemExit(main(sys.argv[1:]))\n")
    table = tmp_path / "t.json"
    proc = subprocess.Popen([sys.executable, str(script), "campaign", "--seeds", "0-99",
                             "--workers", "2", "--json", str(table)], cwd=tmp_path,
                            env=dict(os.environ, PYTHONPATH=str(REPO)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_default_sigint)
    rows = Path(rows_path(str(table)))
    try:
        t_end = time.monotonic() + 120
        while not (rows.exists() and rows.read_text().count("\n") >= 3):
            assert time.monotonic() < t_end
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    text = err.decode()
    assert "Traceback" not in text
    assert text.rstrip("\n").split("\n")[-1].startswith("error: interrupted; the finished rows")
    kept = read_rows(str(rows))
    assert len(kept) >= 3 and not table.exists()


BAD_CAMPAIGNS = [
    (["--seeds", "99999999999"], "[0, 4294967295]"),  # run caps at 2**32-1; was accepted
    (["--seeds", "0-1000000"], "1000001 runs"),  # started a million runs
    (["--set", "rate=1"], "[10, 500] Hz"),  # the campaign ran it (102.8 mm, exit 0)
    (["--set", "rate=Infinity"], "[10, 500] Hz"),  # failed inside the run with an SDO abort
    (["--set", "arm.m2=NaN"], "finite number > 0"),
    (["--resume"], "--json"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD_CAMPAIGNS, ids=[" ".join(a) for a, _ in BAD_CAMPAIGNS])
def test_bad_campaign_is_one_line_before_any_run(argv: list[str], needle: str,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """One `error:` line naming the option and what it accepts; no run starts."""
    monkeypatch.setattr(campaign, "run_one", lambda spec: pytest.fail("a run started"))
    try:
        code = main(["campaign", *argv])
    except SystemExit as exc:  # a usage error (argparse's exit 2)
        code = exc.code  # type: ignore[assignment]
    assert code in (1, 2)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and needle in err, err


def test_large_campaign_shows_its_size_and_needs_confirming(monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """Beyond the bound: the count and an estimate in the refusal; under it: the count and the
    estimate on stderr before the start (runs x RUN_ESTIMATE_S / workers, by hand: 8 x 8 / 2)."""
    assert main(["campaign", "--seeds", "0-600", "--workers", "2"]) == 1
    err = capsys.readouterr().err
    assert "601 runs" in err and "--confirm-large" in err and "min on 2 workers" in err
    monkeypatch.setattr(campaign, "run_default", fake_default)
    assert main(["campaign", "--seeds", "0-7", "--workers", "2", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("campaign: 8 runs on 2 workers, about 32 s")


def test_progress_bar_is_cleared_before_rows_and_messages() -> None:
    """On a terminal the bar is redrawn in place and cleared (carriage return, erase line), so a
    row or an error message that follows starts at column 0 of an empty line; nothing on a pipe."""
    import io

    from hil.cli.campaign_cmd import _Bar

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    bar = _Bar(tty, enabled=True)
    bar(1, 8)
    bar(2, 8)
    bar.clear()
    text = tty.getvalue()
    assert "2/8 runs" in text and text.endswith("\r\033[K") and "\n" not in text
    bar.clear()
    assert tty.getvalue() == text  # nothing drawn: nothing to clear
    pipe = io.StringIO()
    _Bar(pipe, enabled=True)(1, 8)
    assert pipe.getvalue() == ""
