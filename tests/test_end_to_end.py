"""Rig and master together over python-can buses (the in-process virtual bus by default)."""

from __future__ import annotations

import asyncio
import json
import os
import re
from pathlib import Path

import can
import pytest

from hil.buses import fresh_virtual_channel
from hil.cli import main
from hil.clock import LockstepClock
from hil.rig import Rig
from hil.session import SessionConfig, run_session
from master.experiment import Experiment
from master.master import Master
from master.trajectories import MOVEMENTS
from protocol import messages as m
from protocol.cia402 import DriveState, Mode
from protocol.dictionary import Ix
from protocol.faults import FaultCode
from protocol.states import NmtState


async def short_job(mst: Master, rig: Rig) -> list[int]:
    """Configure, then cycles in mode -1 (zero demand: the arm rests, the resolver noise depends
    on the seed); returns the positions seen."""
    await Experiment(mst).configure()
    for nid in mst.axes:
        await mst.write(nid, Ix.ROT_OFFSET, 0)  # a known RotOffset: the moving modes are allowed
        await mst.set_mode(nid, Mode.CYCLIC_VOLTAGE)
    seen = []
    for _ in range(40):
        counter, fb = await mst.sync()
        seen.append(fb[1].position)
        for nid in mst.axes:
            mst.send(m.Demand(nid, 0, counter))
        await mst.end_of_period()
    return seen


def test_lockstep_logs_are_byte_identical(tmp_path: Path) -> None:
    """Same inputs and seed: byte-identical candump logs; another seed: a different log."""
    logs = []
    for i, seed in enumerate((7, 7, 8)):
        path = tmp_path / f"run{i}.log"
        run_session(SessionConfig(seed=seed, log_path=str(path)), short_job)
        logs.append(path.read_bytes())
    assert logs[0] == logs[1]
    assert logs[0] != logs[2]
    assert len(logs[0].splitlines()) > 200


@pytest.mark.parametrize("ext", [".asc", ".blf"])
def test_other_log_formats(tmp_path: Path, ext: str) -> None:
    path = tmp_path / f"run{ext}"
    run_session(SessionConfig(seed=1, log_path=str(path)), short_job)
    reader = can.LogReader(str(path))
    frames = list(reader)
    assert len(frames) > 200
    assert any(f.arbitration_id == 0x080 for f in frames)  # SYNC


def test_master_leaves_axes_safe_on_error() -> None:
    """An exception in the job still disables the drives and sends PRE-OPERATIONAL: power off."""
    holder: dict[str, Rig] = {}

    async def failing(mst: Master, rig: Rig) -> None:
        holder["rig"] = rig
        await mst.sync()
        assert all(fw.drive.state is DriveState.OPERATION_ENABLED for fw in rig.firmwares)
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        run_session(SessionConfig(), failing)
    rig = holder["rig"]
    for fw in rig.firmwares:
        assert fw.nmt.state is NmtState.PRE_OPERATIONAL
        assert fw.drive.state is DriveState.SWITCH_ON_DISABLED
        assert fw.board.duties() is None


def test_malformed_frame_over_the_bus_is_counted_and_the_loop_goes_on() -> None:
    async def job(mst: Master, rig: Rig) -> tuple[int, int, list[int]]:
        await mst.sync()
        await mst.end_of_period()
        # a DEMAND one byte short for axis 1; an unknown function code (0x500) for axis 2
        mst.bus.send(can.Message(arbitration_id=0x201, data=b"\x01", is_extended_id=False))
        mst.bus.send(can.Message(arbitration_id=0x502, data=bytes(8), is_extended_id=False))
        await mst.end_of_period()
        await mst.sync()
        await mst.end_of_period()
        faults = [e.fault for ax in mst.axes.values() for e in ax.emcys]
        return await mst.read(1, Ix.RX_ERRORS), await mst.read(2, Ix.RX_ERRORS), faults

    rx1, rx2, faults = run_session(SessionConfig(), job)
    assert (rx1, rx2) == (1, 1)
    assert faults.count(FaultCode.RX_MALFORMED) == 2


def test_discovery_checks_protocol_version(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a description the master refuses another protocol major (0x1018:03)."""
    import master.master
    from protocol.errors import ProtocolError

    monkeypatch.setattr(master.master, "PROTOCOL_VERSION", (9, 0))

    async def job(mst: Master, rig: Rig) -> None:
        return None

    with pytest.raises(ProtocolError, match="protocol 2.0"):
        run_session(SessionConfig(drives=None, profile="none"), job)


def test_start_up_checks_the_described_revision() -> None:
    """With the icddr description, a revision major other than the one it names (0x1018:03 of
    the rig: 2) is refused in one line naming the node, before any drive is enabled."""
    import dataclasses

    from master import drives
    from protocol.errors import ProtocolError

    bus = drives.load(drives.builtin("icddr"))
    bus = dataclasses.replace(bus, drives=tuple(dataclasses.replace(d, revision_major=9)
                                                for d in bus.drives))
    enabled: list[bool] = []

    async def job(mst: Master, rig: Rig) -> None:
        enabled.append(True)

    with pytest.raises(ProtocolError, match=r"^node 1: revision 0x00020000 \(0x1018:03\) has "
                       r"major 2, the description expects 9$"):
        run_session(SessionConfig(drives=bus), job)
    assert not enabled


@pytest.mark.asyncio
async def test_lockstep_clock_drives_the_rig() -> None:
    """The master's sleep is what advances virtual time; nothing waits on the wall clock."""
    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(3)]
    try:
        rig = Rig(buses[:2])
        clock = LockstepClock(rig)
        mst = Master(buses[2], clock)
        async with asyncio.timeout(10):
            await mst.discover()
            # discovery ends when both boot-ups and four SDO answers are in: a few ms of virtual time
            assert 0.001 < clock.now() == rig.time_s < 0.05
            await mst.enable()
            await mst.sync()  # the first SYNC waits for the period grid
            await mst.end_of_period()
            t0 = clock.now()
            for _ in range(10):
                await mst.sync()
                await mst.end_of_period()
            assert clock.now() - t0 == pytest.approx(0.1, abs=1e-3)
    finally:
        for b in buses:
            b.shutdown()


@pytest.mark.slow
def test_run_meets_table_5_6_acceptance(tmp_path: Path) -> None:
    """`python -m hil run --out DIR` (issue 9, acceptance 1-4): the as-built robot, identified over
    CAN; results.json with the rig's truth beside the master's estimates; the selected Θ within
    10 % of the truth and no hard stop touched; every movement under both schemes, FDC <= 5 mm and
    <= IJ / 5; report.md with its figures, and CAN logs that python-can reads back."""
    out = tmp_path / "run"
    js = tmp_path / "out.json"
    assert main(["run", "--out", str(out), "--quiet", "--json", str(js)]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert json.loads(js.read_text()) == doc
    assert doc["robot"] == "as-built"
    truth = doc["true_theta"]
    assert len(truth) == 5
    ident = doc["identification"]
    assert {(e["level"], e["structure"]) for e in ident} == {
        (lv, s) for lv in (5000.0, 6000.0) for s in ("MD", "ED", "SC", "GD", "VD", "PD")}
    for e in ident:
        assert len(e["theta"]) == len(e["ci95"]) == 5
    sel = doc["selected"]
    assert sel["structure"] in {"MD", "ED", "SC", "GD", "VD", "PD"}
    for est, tru in zip(sel["theta"], truth):
        assert abs(est / tru - 1) <= 0.10, (sel["theta"], truth)
    assert doc["hard_stop_contacts"] == 0
    assert [set(c) >= {"joint", "b1", "a1", "a2", "a3"} for c in doc["ij_coefficients"]] == [True] * 2
    mv = doc["movements"]
    assert {(r["name"], r["scheme"].split("-")[0]) for r in mv} == {
        (x.name, s) for x in MOVEMENTS for s in ("ij", "fdc")}
    for r in mv:
        assert len(r["max_joint_error_deg"]) == 2
        assert r["scheme"] in ("ij", "fdc-pd", "fdc-vd")
    for x in MOVEMENTS:
        ij = next(r for r in mv if r["name"] == x.name and r["scheme"] == "ij")
        fdc = next(r for r in mv if r["name"] == x.name and r["scheme"].startswith("fdc"))
        assert fdc["max_tip_error_mm"] <= 5.0
        assert fdc["max_tip_error_mm"] <= ij["max_tip_error_mm"] / 5
    report = (out / "report.md").read_text()
    pngs = sorted(set(re.findall(r"\(([^()]+\.png)\)", report)))
    assert len(pngs) >= 6
    for p in pngs:
        assert (out / p).stat().st_size > 0
    for name in ("can.log", "can.asc"):
        frames = list(can.LogReader(str(out / name)))
        assert len(frames) > 10000
        assert any(f.arbitration_id == 0x080 for f in frames)  # SYNC


@pytest.mark.socketcan
@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"), reason="no vcan0 on this machine")
def test_short_job_on_socketcan() -> None:
    """The same scenario over Linux SocketCAN (vcan0)."""
    seen = run_session(SessionConfig(interface="socketcan", channel="vcan0"), short_job)
    assert len(seen) == 40


def test_one_late_feedback_is_tolerated_a_silent_axis_is_not() -> None:
    """A FEEDBACK missing once (a late frame) reuses the last one; an axis that stays silent
    ends the session with a ProtocolError, and the other axis is still left safe."""
    from protocol.errors import ProtocolError

    async def job(mst: Master, rig: Rig) -> int:
        for _ in range(3):
            await mst.sync()
            await mst.end_of_period()
        fw = rig.firmwares[1]
        fw.inject_stall(40)  # 1.7 ms hiccup: its FEEDBACK misses the 1 ms window, no watchdog trip
        _, fb = await mst.sync()
        assert fb[2] is mst.axes[2].last_feedback
        await mst.end_of_period()
        for _ in range(3):
            await mst.sync()
            await mst.end_of_period()
        assert mst.stale_feedback == 1
        fw.inject_stall(10**6)  # now it hangs for good
        for _ in range(100):
            await mst.sync()
            await mst.end_of_period()
        return 0

    with pytest.raises(ProtocolError, match="axis 2"):
        run_session(SessionConfig(), job)
