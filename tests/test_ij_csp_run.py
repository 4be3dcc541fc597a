"""The IJ in cyclic synchronous position (``ij_mode = 8``) on the emulated generic drives, end to
end through ``hil run``: the master streams the Eq 5-3 cycloid's set-points in 0x607A and the
drives' own position loops follow them; against the same run in profile position (the drive's
trapezoid, which is not the cycloid), the IJ tip error is far lower."""

from __future__ import annotations

import json
from pathlib import Path

from hil.cli import main
from master import drives as descr


def _tip_error_mm(tmp: Path, name: str, extra: list[str]) -> tuple[float, str]:
    out = tmp / f"{name}.json"
    log = tmp / f"{name}.log"
    code = main(["run", "--job", "movements", "--movements", "I", "--profile", "generic",
                 "--robot", "design", "--quiet", "--json", str(out), "--log", str(log), *extra])
    assert code == 0
    ij = [r for r in json.loads(out.read_text())["movements"] if r["scheme"] == "ij"]
    assert len(ij) == 1
    return float(ij[0]["max_tip_error_mm"]), log.read_text()


def _mode_writes(log: str, node: int) -> set[int]:
    """The values the master wrote to 0x6060 (modes of operation) of ``node`` by expedited SDO
    download (CiA 301: 0x2F, index 0x6060 little-endian, sub 0), read from the candump log."""
    got = set()
    for line in log.splitlines():
        parts = line.split()
        if len(parts) < 3 or "#" not in parts[2]:
            continue
        frame = parts[2]
        can_id, _, data = frame.partition("#")
        if int(can_id, 16) == 0x600 + node and data[:8].upper() == "2F606000":
            got.add(int.from_bytes(bytes.fromhex(data[8:10]), "little", signed=True))
    return got


def test_csp_ij_tip_error_far_below_profile_position(tmp_path: Path) -> None:
    """generic.toml with ``ij_mode = 8``: the run completes, each drive was put in mode 8 (and
    never in profile position), and movement I's IJ tip error is under half the profile-position
    IJ's (measured 47.8 mm against 122.8 mm)."""
    src = Path(descr.builtin("generic"))
    text = src.read_text()
    assert "\nij_mode = 1 " in text
    text = text.replace("\nij_mode = 1 ", "\nij_mode = 8 ").replace(
        '"../generic_axis.eds"', f'"{(src.parent.parent / "generic_axis.eds").as_posix()}"')
    (tmp_path / "csp.toml").write_text(text)
    csp, csp_log = _tip_error_mm(tmp_path, "csp", ["--drives", str(tmp_path / "csp.toml")])
    pp, pp_log = _tip_error_mm(tmp_path, "pp", [])
    for node in (1, 2):
        assert 8 in _mode_writes(csp_log, node) and 1 not in _mode_writes(csp_log, node)
        assert 1 in _mode_writes(pp_log, node) and 8 not in _mode_writes(pp_log, node)
    assert csp < 0.5 * pp, (csp, pp)
