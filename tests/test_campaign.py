"""Campaigns: the grid, the overrides, and the same table however the runs were scheduled
(in this process, on a local process pool, on a Dask ``LocalCluster``)."""

from __future__ import annotations

import json

import pytest

from hil import campaign
from hil.campaign import RunSpec, grid, parse_seeds, parse_set, rig_params, run_campaign
from hil.cli import main

#: Movement I only (commissioning, homing, IJ and FDC): a run of a few seconds
SHORT = ("movements", ["I"])


def test_seeds_and_sets_parse() -> None:
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5,1-2,5") == [1, 2, 5]
    assert parse_set(["noise_bits=0,3", "arm.m2=1.1"]) == [("noise_bits", [0, 3]), ("arm.m2", [1.1])]
    for bad in ("x", "noise_bits=9", "fdc=xx", "arm.nope=2", "wat=1", "rate=0", "movements=V"):
        with pytest.raises(ValueError):
            parse_set([bad])
    with pytest.raises(ValueError):
        parse_seeds("3-1")


def test_grid_is_the_product_in_table_order() -> None:
    specs = grid([None], [1, 0], [("noise_bits", [3, 0]), ("fdc", ["pd"])])
    assert len(specs) == 4
    assert specs == sorted(specs, key=RunSpec.sort_key)
    assert {s.seed for s in specs} == {0, 1}
    assert specs[0].overrides == (("fdc", "pd"), ("noise_bits", 0))


def test_overrides_reach_the_robot() -> None:
    p = rig_params({"noise_bits": 0, "inductance": True, "arm.m2": 2.0, "motor.R": 1.5})
    base = rig_params({})
    assert p.resolver_noise_bits == 0 and p.inductance
    assert p.arm.m2 == 2 * base.arm.m2 and p.motor.R == 1.5 * base.motor.R


def test_scenario_rows_are_the_scenario_library_runs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A scenario row is the library's own run of that file on the row's seed (hil.scenario,
    evaluated directly as the second method); a file whose expected outcome does not hold, or an
    override a scenario sets itself, is a failed row that says why, never a crash."""
    import dataclasses

    from hil import scenario

    path = "hil/scenarios/00-baseline.toml"
    row = campaign.run_one(RunSpec(path, (), 1))
    fig, failed = scenario.evaluate(dataclasses.replace(scenario.load(path), seed=1))
    assert row.error is None and not failed
    assert row.tip_error_mm == {"I/fdc-pd": pytest.approx(fig["tip_error_mm"], rel=0, abs=0)}
    sc = scenario.load(path)  # the row's robot time: commissioning, the movement, then after_s
    assert row.virtual_s == fig["robot_s"] > sc.after_s + 1.0
    strict = tmp_path / "strict.toml"
    strict.write_text(open(path).read().replace("tip_error_mm_max = 1.0", "tip_error_mm_max = 0.001"))
    bad = campaign.run_one(RunSpec(str(strict), (), 0))
    assert bad.error is not None and "tip_error_mm_max = 0.001" in bad.error
    rate = campaign.run_one(RunSpec(path, (("rate", 200.0),), 0))
    assert rate.error is not None and "--set rate" in rate.error
    missing = campaign.run_one(RunSpec(str(tmp_path / "none.toml"), (), 0))
    assert missing.error is not None and "none.toml" in missing.error


def _rows(**kw):  # type: ignore[no-untyped-def]
    specs = grid([None], [0, 1], [SHORT])
    return campaign.table(run_campaign(specs, **kw))


@pytest.mark.slow
def test_same_table_in_process_pool_and_dask() -> None:
    """Workers 1 (this process), 2 (a process pool) and a Dask LocalCluster: the same table, row
    for row, float for float."""
    import dask.distributed as distributed  # a test dependency ([test] extra): never skipped
    one = _rows(workers=1)
    rows = one["rows"]
    assert [r["seed"] for r in rows] == [0, 1]
    assert all(r["error"] is None for r in rows)
    assert set(rows[0]["tip_error_mm"]) == {"I/ij", "I/fdc-pd"}
    assert rows[0]["tip_error_mm"] != rows[1]["tip_error_mm"]  # the seed matters
    assert _rows(workers=2) == one
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, death_timeout=60)
    try:
        assert _rows(dask_address=cluster) == one
    finally:
        cluster.close(timeout=60)


def test_campaign_cli_writes_the_table(tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "c.json"
    assert main(["campaign", "--seeds", "3", "--set", "noise_bits=0", "--set", "movements=I",
                 "--workers", "1", "--quiet", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    (row,) = doc["rows"]
    assert row["seed"] == 3 and row["overrides"] == {"movements": "I", "noise_bits": 0}
    assert row["tip_error_mm"]["I/ij"] > 0
    with pytest.raises(SystemExit) as exc:  # a usage error before any run
        main(["campaign", "--workers", "0"])
    assert exc.value.code == 2


@pytest.mark.parametrize("argv, needle", [
    (["--scenario", "no-such-file.toml"], "no-such-file.toml"),
    (["--scenario", "hil/scenarios/00-baseline.toml", "--set", "rate=200"], "--set rate"),
])
def test_campaign_cli_refuses_bad_scenario_arguments_before_running(argv, needle, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["campaign", "--seeds", "0", "--workers", "1", "--quiet", *argv]) == 1
    captured = capsys.readouterr()
    assert needle in captured.err and "runs in" not in captured.out
