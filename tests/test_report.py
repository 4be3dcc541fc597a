"""The report of `python -m hil run`: statements computed from the results, the status line, the
output folder checks, and the CAN log copy."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import can
import pytest

from hil.cli import main
from hil.report import markdown, output
from hil.report.status import StatusLine
from hil.report.thesis import STRUCTURE_ORDER

TRUTH = [436.2, 214.9, 208.4, 822.3, 1074.4]


def doc(scale: float = 1.0, fdc_tip: float = 1.5, ij_tip: float = 20.0) -> dict[str, Any]:
    """A results document with every structure at ``scale`` × the truth (ED 15 % high in Θ3)."""
    ident = []
    for lv in (5000.0, 6000.0):
        for s in STRUCTURE_ORDER:
            th = [scale * v for v in TRUTH]
            if s == "ED":
                th[2] *= 1.15
            ident.append({"level": lv, "structure": s, "theta": th, "ci95": [1.0] * 5})
    sel = next(e for e in ident if e["level"] == 6000.0 and e["structure"] == "VD")
    return {
        "robot": "as-built", "seed": 0, "fdc_model": "pd", "rate_hz": 100.0, "fdc_pole": 0.6,
        "virtual_time_s": 100.0,
        "wall_time_s": 30.0, "frames": 1234, "true_theta": TRUTH, "hard_stop_contacts": 0,
        "excitation": [{"level": lv, "samples": n, "rate_hz": 100.0,
                        "phase_shift_deg_of_joint2_period": 75.0,
                        "predicted_stop_margin_deg": 30.0, "measured_stop_margin_deg": 25.0,
                        "guard_tripped": False} for lv, n in ((5000.0, 400), (6000.0, 1000))],
        "identification": ident,
        "selected": {"structure": "VD", "level": 6000.0, "theta": sel["theta"], "rule": "a rule",
                     "prediction_rms_counts": {s: 900.0 + i for i, s in enumerate(STRUCTURE_ORDER)},
                     "output_error_deg": {s: 5.0 - i / 10 for i, s in enumerate(STRUCTURE_ORDER)}},
        "ij_coefficients": [{"joint": j, "b1": 0.9, "a1": 300.0, "a2": -297.0, "a3": 0.0,
                             "natural_hz": 8.0, "damping": 1.0, "trial_max_error_deg": 2.0}
                            for j in (1, 2)],
        "ij_trials": [{"joint": j, "natural_hz": f, "damping": z, "max_error_deg": 2.0,
                       "coefficients": [0.9, 300.0, -297.0, 0.0], "locked_excursion_deg": 1.0}
                      for j in (1, 2) for f in (7.0, 8.0) for z in (1.0, 1.3)],
        "movements": [{"name": n, "scheme": s, "max_tip_error_mm": fdc_tip if s == "fdc-pd" else ij_tip,
                       "max_joint_error_deg": [0.1, -0.2]}
                      for n in ("I", "II", "III", "IV") for s in ("ij", "fdc-pd")],
        "can_logs": ["can.log", "can.asc"],
    }


def test_report_statements_follow_the_numbers() -> None:
    """The comparison words come from the results: within/outside the 10 % and 5 mm bounds, all or
    not all movements at the factor 5, and the figures are referenced."""
    good = markdown.build(doc(), {"movement_I": "m1.png", "stepwise": "s.png"})
    W = markdown.WORDS
    assert f"worst error against the rig's is 0.0 % (Θ1), {W['within']} this report's bound of 10 %" in good
    assert f"ED at level 6000, would have been 15.0 % off (Θ3), {W['outside']}" in good
    assert f"{W['within']} this report's bound of 5 mm" in good and f"{W['all']} movements" in good
    assert "![movement I](m1.png)" in good and "![stepwise](s.png)" in good
    # cited from what a reader of the repository can look up: the thesis's tables (Table 5.6's
    # FDC column by hand: 3.86, 4.25, 4.07, 3.78 mm), no issue or errata numbers
    assert "(the thesis's FDC: 3.78 to 4.25 mm, Table 5.6)" in good and "Table 3.19" in good
    assert "issue" not in good and "errata" not in good
    assert "0 hard-stop contacts" in good
    assert "FDC on model PD (Eq 5-2, positions only) at 100 Hz, poles at z = 0.6" in good
    vd = doc()
    vd["fdc_model"] = "vd"
    assert "FDC on model VD (Eq 4-28) at 100 Hz" in markdown.build(vd, {})
    bad = markdown.build(doc(scale=1.2, fdc_tip=6.0, ij_tip=20.0), {})
    assert f"worst error against the rig's is 20.0 % (Θ1), {W['outside']}" in bad
    assert f"{W['outside']} this report's bound of 5 mm" in bad and f"{W['not_all']} movements" in bad


def test_status_line_only_on_a_terminal() -> None:
    """Nothing is written to a pipe or with --quiet; a terminal gets carriage-return updates, and
    finish() clears the line (a blank redraw, no newline: nothing is left behind)."""

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    pipe = io.StringIO()
    StatusLine(pipe).update("phase", 0.5, 1.0, 10, (1.0, 2.0, 3.0, 4.0, 5.0), force=True)
    assert pipe.getvalue() == ""
    quiet = Tty()
    dut = StatusLine(quiet, enabled=False)
    dut.update("phase", 0.5, 1.0, 10, force=True)
    dut.finish()
    assert quiet.getvalue() == ""
    tty = Tty()
    dut = StatusLine(tty)
    dut.update("identification", 0.25, 12.5, 345, (436.0, 215.0, 208.0, 822.0, 1074.0), force=True)
    dut.update("identification", 0.5, 13.0, 400, force=True)
    dut.finish()
    text = tty.getvalue()
    assert text.startswith("\ridentification  25 %") and text.count("\r") == 4
    assert "t =   13.0 s" in text and "400 frames" in text and "Θ ≈ 436 215 208 822 1074" in text
    assert "\n" not in text and text.endswith("\r") and text.split("\r")[-2].strip() == ""
    dut.finish()  # once cleared, a second finish writes nothing
    assert tty.getvalue() == text


def test_output_folder_is_checked_before_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                 ) -> None:
    """--out below a file is refused by the argument parser (exit 2, before any run); prepare()
    creates the folder and leaves it empty."""
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit) as exc:
        main(["run", "--out", str(f / "sub")])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err
    made = output.prepare(tmp_path / "a" / "b")
    assert made.is_dir() and not any(made.iterdir())


def test_can_log_copy_reads_back(tmp_path: Path) -> None:
    """convert_log copies every frame into another python-can format."""
    src = tmp_path / "a.log"
    with can.Logger(str(src)) as w:
        for i in range(20):
            w.on_message_received(can.Message(timestamp=i * 0.01, arbitration_id=0x180 + i % 3,
                                              data=bytes([i]), is_extended_id=False))
    assert output.convert_log(src, tmp_path / "a.asc") == 20
    back = list(can.LogReader(str(tmp_path / "a.asc")))
    assert [m.arbitration_id for m in back] == [0x180 + i % 3 for i in range(20)]
    assert [bytes(m.data) for m in back] == [bytes([i]) for i in range(20)]


def test_frame_count_is_the_logs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """results.json's and report.md's frame count is the number of frames in can.log (a count
    taken by the rig before the shutdown's frames said 48834 where the log held 48837)."""
    import json

    from hil.report import figures

    with can.Logger(str(tmp_path / output.LOG_NAME)) as w:
        for i in range(23):
            w.on_message_received(can.Message(timestamp=i * 0.01, arbitration_id=0x080, data=b""))
    monkeypatch.setattr(output.results, "build", lambda outcome, meta: {**doc(), "frames": 20})
    monkeypatch.setattr(figures, "write_all", lambda *a: {})
    from types import SimpleNamespace

    outcome = SimpleNamespace(result=None, true_theta=None)
    written = output.write(tmp_path, outcome, {})  # type: ignore[arg-type]
    assert written["frames"] == 23 == len((tmp_path / output.LOG_NAME).read_text().splitlines())
    assert json.loads((tmp_path / "results.json").read_text())["frames"] == 23
    assert "23 frames" in (tmp_path / "report.md").read_text()


def test_logs_written_from_the_frames_kept_equal_the_log_read_back(tmp_path: Path) -> None:
    """The ASC copy and a --log copy written from the frames the run kept in memory
    (``output.write_log``) are byte for byte what converting the candump log read back gives
    (``output.convert_log``, the second method): frames Tx and Rx, 8-byte, empty, remote and
    extended, at bit-time instants. (A remote frame's DLC is the one thing candump's text drops,
    so read back it is 0: the remote frame here has DLC 0.)"""
    from datetime import datetime

    start = datetime(2026, 12, 21, 12, 0, 0)
    frames = [can.Message(timestamp=(56 + 59 * i) / 1e6, arbitration_id=0x181 + i % 5,
                          data=bytes(range(i % 9)), is_extended_id=False, is_rx=i % 3 != 0,
                          channel=None)
              for i in range(200)]
    frames.append(can.Message(timestamp=0.02, arbitration_id=0x701, is_remote_frame=True, dlc=0,
                              is_extended_id=False))
    frames.append(can.Message(timestamp=0.03, arbitration_id=0x1ABCDE, is_extended_id=True,
                              data=b"\x01\x02"))
    log = tmp_path / "can.log"
    with can.Logger(str(log)) as w:
        for m in frames:
            w.on_message_received(m)
    for ext in (".asc", ".log"):
        assert output.write_log(frames, tmp_path / f"mem{ext}", start) == len(frames)
        assert output.convert_log(log, tmp_path / f"back{ext}", start) == len(frames)
        assert (tmp_path / f"mem{ext}").read_bytes() == (tmp_path / f"back{ext}").read_bytes()
    assert (tmp_path / "mem.log").read_bytes() == log.read_bytes()


def test_figures_drawn_in_two_processes_are_those_drawn_in_one(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch
                                                                ) -> None:
    """``figures.write_all`` with two drawing processes gives the same files, byte for byte, under
    the same keys and in the same order, as with one (the second method)."""
    from hil.report import figures
    from master.chapter5 import Chapter5Result
    from master.experiment import MovementResult

    t = [0.01 * k for k in range(50)]
    res = Chapter5Result()
    for name in ("I", "II"):
        for scheme, s in (("fdc-pd", 1.0), ("ij", 3.0)):
            res.movements.append(MovementResult(
                name, scheme, 1.0, (0.1 * s, 0.2 * s), t,
                [(0.01 * s * k, -0.02 * s * k) for k in range(50)], [0.1 * s * k for k in range(50)],
                [(k * 1.0, -k * 0.5) for k in range(50)]))
    drawn = {}
    for n in (1, 2):
        monkeypatch.setattr(figures, "workers", lambda n=n: n)
        folder = tmp_path / f"w{n}"
        folder.mkdir()
        keys = figures.write_all(folder, res, None, "run x")
        drawn[n] = (list(keys.items()), {p.name: p.read_bytes() for p in folder.iterdir()})
    assert drawn[1][0] == drawn[2][0] == [("movement_I", "fig5_8_movement_I.png"),
                                          ("movement_II", "fig5_9_movement_II.png")]
    assert drawn[1][1] == drawn[2][1]


def test_figures_drawn_into_one_figure_in_turn_are_those_drawn_afresh(tmp_path: Path) -> None:
    """``figures.movements`` and ``figures.excitations`` draw each figure into the one before
    (its axes, ticks and legends kept); every file is byte for byte the one ``movement`` /
    ``excitation`` draws in a new figure (the second method), for data of different lengths
    and ranges."""
    import numpy as np

    from hil.report import figures
    from master.experiment import MovementResult
    from master.identify_over_can import RUNS, RunData, square_inputs

    def mv(name: str, scheme: str, n: int, s: float) -> MovementResult:
        t = [0.01 * k for k in range(n)]
        return MovementResult(name, scheme, 1.0, (0.1 * s, 0.2 * s), t,
                              [(0.01 * s * k, -0.02 * s * k * k / n) for k in range(n)],
                              [0.1 * s * k for k in range(n)], [(k * s, -k * 0.5) for k in range(n)])

    items = [(tmp_path / f"turn_{k}.png", mv("I", "fdc-pd", n, s), mv("I", "ij", n, 3 * s), f"F{k}")
             for k, (n, s) in enumerate(((50, 1.0), (90, 7.0), (30, 0.02)))]
    assert figures.movements(items, "run x") == [p.name for p, *_ in items]
    for path, fdc, ij, name in items:
        figures.movement(tmp_path / "fresh.png", fdc, ij, name, "run x")
        assert path.read_bytes() == (tmp_path / "fresh.png").read_bytes()
    dt = 0.01
    runs = []
    for k, (spec, amp) in enumerate(zip(RUNS, (0.3, 1.1))):
        U = square_inputs(spec.level, spec.samples, dt, 0.25)
        A = amp * np.cumsum(np.cumsum(U, axis=0), axis=0) * 1e-7
        runs.append((tmp_path / f"exc_{k}.png", RunData(spec, 0.25, 30.0, dt, U, A), f"Fig {k}"))
    assert figures.excitations(runs, "run x") == [p.name for p, *_ in runs]
    for path, run, name in runs:
        figures.excitation(tmp_path / "fresh.png", run, name, "run x")
        assert path.read_bytes() == (tmp_path / "fresh.png").read_bytes()
