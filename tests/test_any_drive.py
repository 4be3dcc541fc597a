"""The master against a CiA 402 drive that is not ours (``tests/cia402_drive.py``: python-canopen's
LocalNode and the CiA 301/402 text, with the mapping CiA 402 drives commonly ship), in virtual
time: start-up from a bus description, enable, one movement in cyclic synchronous torque, one in
profile position, homing, stop; the refusals, each one line and before any drive is enabled; the
supervision that needs no extension; and, frame by frame, that nothing reaches a drive's
controlword but through a mapping the master read back."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest

from master import drives as descr
from master.master import Master
from protocol import messages as m
from protocol.cia402 import Mode
from protocol.errors import ProtocolError
from tests.cia402_drive import (
    PRODUCT,
    VENDOR,
    Behaviour,
    Cia402Drive,
    MasterBus,
    VirtualClock,
    object_dictionary,
    write_eds,
)

DESCRIPTION = f"""
[defaults]
device_type = 0x00020192
vendor_id = {VENDOR:#x}
product_code = {PRODUCT:#x}
fdc_mode = 10
demand_scale = 32
reference = "homing"
bootup_s = 1.0
transition_s = 0.05
enable_s = 0.05
feedback_window_ms = 1.0
sdo_timeout_s = 0.1
homing = {{ method = 35, speed_switch = 1000, speed_zero = 100, acceleration = 1000 }}

[[drive]]
node_id = 1
joint = 1
eds = "drive1.eds"

[[drive]]
node_id = 2
joint = 2
eds = "drive2.eds"
"""


def _run(tmp: Path, job: Callable[[Master], Awaitable[Any]], *, od_kw: dict[str, Any] | None = None,
         behaviour: Behaviour | None = None, described: bool = True, description: str = DESCRIPTION,
         ) -> tuple[Any, list[Cia402Drive], MasterBus]:
    """Drives 1 and 2 on a virtual bus, a master started from the description; ``job`` runs
    after discovery and enable, and the axes are always left safe."""
    nodes = []
    for n in (1, 2):
        od = object_dictionary(n, **(od_kw or {}))
        write_eds(str(tmp / f"drive{n}.eds"), od)
        nodes.append(Cia402Drive(n, od, behaviour if behaviour is not None and n == 1 else Behaviour()))
    (tmp / "bus.toml").write_text(description)
    bus = MasterBus()
    clock = VirtualClock(bus, nodes)
    mst = Master(bus, clock, period_s=0.01, drives=descr.load(tmp / "bus.toml") if described else None,
                 eds_path=str(tmp / "drive1.eds"))

    async def main() -> Any:
        try:
            await mst.sleep(0.01)
            await mst.discover()
            await mst.enable()
            return await job(mst)
        finally:
            await mst.safe_stop()

    return asyncio.run(main()), nodes, bus


async def _torque_move(mst: Master, node: int, target: int, seconds: float) -> list[int]:
    """A PD position loop in the master at 100 Hz, demands in controller counts (0x6071 is
    sent in per mille: demand_scale 32)."""
    await mst.set_mode(node, Mode.CYCLIC_VOLTAGE)
    prev = mst.axes[node].position or 0
    seen = []
    for _ in range(int(round(seconds / mst.period_s))):
        counter, _fb = await mst.sync()
        pos = mst.axes[node].position or 0
        vel = (pos - prev) / mst.period_s
        prev = pos
        seen.append(pos)
        u = 20.0 * (target - pos) - 1.6 * vel
        mst.send(m.Demand(node, int(max(-32768, min(32767, round(u)))), counter))
        await mst.end_of_period()
    mst.send(m.Demand(node, 0, 0))
    return seen


def test_start_up_enable_move_stop(tmp_path: Path) -> None:
    """The whole cycle on a drive that is not ours: it boots (0.3 s), is checked and its PDOs set
    up over SDO, enabled, homed (mode 6), moved 5000 counts in cyclic torque by the master's own
    loop and 3000 counts in profile position by the drive's, and left disabled; each drive saw no
    RPDO on a mapping the master had not read back."""

    async def job(mst: Master) -> tuple[list[int], int]:
        await mst.home(1)
        seen = await _torque_move(mst, 1, 5000, 2.0)
        await mst.set_mode(2, Mode.PROFILE_POSITION)
        await mst.move(2, 3000, 500)
        assert not mst.streams_position(2)  # ij_mode defaults to 1: profile position
        for _ in range(80):
            await mst.sync()
            await mst.end_of_period()
        return seen, mst.axes[2].position or 0

    (seen, pos2), nodes, bus = _run(tmp_path, job)
    assert abs(seen[-1] - 5000) < 100, seen[-10:]
    assert max(seen) > 4000 and seen[0] < 100
    assert pos2 == 3000
    for d in nodes:
        assert d.enabled_ever and d.state != "operation enabled"
        assert d.rpdo_frames > 0 and d.unread_rpdos == 0
        # the master set the PDOs up: RPDO1 controlword, target torque, target position
        assert [w >> 16 for w in (d.raw(0x1600, s) for s in range(1, d.raw(0x1600, 0) + 1))] == [
            0x6040, 0x6071, 0x607A]
    # frame by frame: every master frame on one of a drive's RPDO ids was sent after the master
    # last read back that PDO's mapping (the drive counts any other in unread_rpdos, asserted 0)
    rpdo_ids = {0x201, 0x202}
    assert sum(1 for _, i, _ in bus.sent if i in rpdo_ids) == sum(d.rpdo_frames for d in nodes)


#: the description with the IJ in cyclic synchronous position
CSP_DESCRIPTION = DESCRIPTION.replace("fdc_mode = 10\n", "fdc_mode = 10\nij_mode = 8\n")


def test_csp_follows_the_streamed_set_points(tmp_path: Path) -> None:
    """``ij_mode = 8``: the IJ's mode is cyclic synchronous position (0x6060 = 8); the master
    sends a cycloid's (Eq 5-3) set-points, one per SYNC, in 0x607A of the RPDO it set up and read
    back; the drive takes each at the SYNC after it and is there at the SYNC after that (its
    idealised loop), so the position at each SYNC is the set-point sent two SYNCs before, and the
    move ends on its target. Without ``ij_mode`` the master does not stream (profile position)."""
    from master.trajectories import cycloid

    points = [int(round(float(p))) for p in cycloid([0.01 * k for k in range(1, 51)], 0.0,
                                                     4000.0, 0.5)[0]]

    async def job(mst: Master) -> tuple[list[int], list[int], bool]:
        await mst.set_mode(2, Mode.PROFILE_POSITION)  # the description's IJ mode
        sent, seen = [], []
        for k in range(60):
            await mst.sync()
            seen.append(mst.axes[2].position or 0)
            sent.append(points[min(k, len(points) - 1)])
            mst.set_point(2, sent[-1])
            await mst.end_of_period()
        return sent, seen, mst.streams_position(2)

    (sent, seen, streams), nodes, bus = _run(tmp_path, job, description=CSP_DESCRIPTION)
    d = nodes[1]
    assert streams and d.raw(0x6060) == 8
    assert [w >> 16 for w in (d.raw(0x1600, s) for s in range(1, d.raw(0x1600, 0) + 1))] == [
        0x6040, 0x6071, 0x607A]
    assert d.unread_rpdos == 0 and d.rpdo_frames >= 60
    assert seen[0] == 0 and seen[-1] == 4000
    for k in range(2, len(seen)):
        assert seen[k] == sent[k - 2], (k, seen[k], sent[k - 2])
    # and the drive really moved with the cycloid: half way (Eq 5-3 at t = T/2 = 25 periods,
    # sent after SYNC 24) at SYNC 26
    assert seen[26] == 2000


def test_csp_refused_without_its_0x6502_bit(tmp_path: Path) -> None:
    """A description asking for cyclic synchronous position of a drive whose 0x6502 lacks bit 7
    (csp): refused in one line naming the node, 0x6502 and mode 8, before any drive is enabled."""
    text, nodes = _refused(tmp_path, od_kw={"modes": 0x2A1 & ~0x80}, description=CSP_DESCRIPTION)
    assert text == ("node 1: supported drive modes 0x00000221 (0x6502) lack mode 8, which the "
                    "description asks for")
    assert not any(d.enabled_ever for d in nodes)
    assert all(d.rpdo_frames == 0 for d in nodes)


def test_check_frames_can_fail(tmp_path: Path) -> None:
    """The frame check can fail: a master without a description (SPEC.md's IC DDR frames) sends
    its CONTROL frame to 0x300 + n, which this drive maps to its controlword and modes (RPDO2),
    on a mapping the master never read back: the drive counts it (and no drive gets enabled)."""
    _, nodes = _refused(tmp_path, od_kw={"revision": 0x0002_0000}, described=False)
    assert sum(d.unread_rpdos for d in nodes) >= 2
    assert not any(d.enabled_ever for d in nodes)


def _refused(tmp: Path, **kw: Any) -> tuple[str, list[Cia402Drive]]:
    holder: dict[str, Any] = {}
    orig = Cia402Drive.__post_init__

    def keep(self: Cia402Drive) -> None:
        orig(self)
        holder.setdefault("nodes", []).append(self)

    async def job(mst: Master) -> None:
        raise AssertionError("the job must not start")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Cia402Drive, "__post_init__", keep)
        with pytest.raises(ProtocolError) as err:
            _run(tmp, job, **kw)
    return str(err.value), holder["nodes"]


@pytest.mark.parametrize("od_kw, message", [
    ({"device_type": 0x0002_0191},
     "node 1: device type 0x00020191 (0x1000) is not a CiA 402 drive (bits 0..15 must be 0x0192)"),
    ({"product": PRODUCT + 1},
     f"node 1: product code 0x{PRODUCT + 1:08X} (0x1018:02), the description expects "
     f"0x{PRODUCT:08X}"),
    ({"fixed": ((0x6040,), (0x6040, 0x6060), (0x6041, 0x6064), (0x6041, 0x6061))},
     "node 1: no valid RPDO maps 0x6071 (target torque) (the mapping is fixed)"),
])
def test_refusals_before_enable(tmp_path: Path, od_kw: dict[str, Any], message: str) -> None:
    """Wrong device type, wrong identity, a fixed mapping without target torque: one line naming
    the node and what did not match, and no drive was ever enabled."""
    text, nodes = _refused(tmp_path, od_kw=od_kw)
    assert text == message
    assert "\n" not in text
    assert not any(d.enabled_ever for d in nodes)
    assert all(d.rpdo_frames == 0 for d in nodes)


def test_a_drive_that_ignores_its_demands_stops_the_run(tmp_path: Path) -> None:
    """A drive that takes 0x6071 and does not move: the position does not follow a large demand,
    and the run stops within 10 SYNCs with the reason; the drive is left disabled."""
    holder: dict[str, Any] = {}

    async def job(mst: Master) -> None:
        holder["t0"] = mst.clock.now()
        await _torque_move(mst, 1, 5000, 2.0)

    with pytest.raises(ProtocolError, match=r"^axis 1: position frozen at 0 counts for 10 SYNCs "
                       r"under a demand of \d+ counts \(resolver stuck or joint blocked\)$"):
        _run(tmp_path, job, behaviour=Behaviour(ignores_torque=True))


def test_a_drive_leaving_operation_enabled_stops_the_run(tmp_path: Path) -> None:
    """A drive whose statusword drops out of OPERATION ENABLED: the run stops at the first SYNC
    whose TPDO shows it, naming the statusword."""

    async def job(mst: Master) -> None:
        await _torque_move(mst, 1, 5000, 1.0)

    with pytest.raises(ProtocolError, match=r"^axis 1: statusword 0x0240 left OPERATION ENABLED "
                       r"\(SWITCH_ON_DISABLED\) at SYNC \d+$"):
        _run(tmp_path, job, behaviour=Behaviour(disables_at_sync=5))


def test_enable_reports_the_transition_and_statusword(tmp_path: Path) -> None:
    """A drive slower to switch on than the description allows is reported with the controlword
    asked for and the statusword it answered."""

    async def job(mst: Master) -> None:
        return None

    with pytest.raises(ProtocolError, match=r"^axis 1: controlword 0x0006 left the drive in "
                       r"SWITCH_ON_DISABLED \(statusword 0x0240\), not READY_TO_SWITCH_ON$"):
        _run(tmp_path, job, behaviour=Behaviour(transition_s=0.2))


def test_feedback_belongs_to_the_sync_it_follows(tmp_path: Path) -> None:
    """Without the SYNC echo each TPDO is the FEEDBACK of the SYNC before it (CiA 301): every
    SYNC of a run gets one per drive, carrying that SYNC's counter."""

    async def job(mst: Master) -> list[tuple[int, set[int], set[int]]]:
        out = []
        for _ in range(20):
            counter, fb = await mst.sync()
            out.append((counter, set(fb), {f.counter for f in fb.values()}))
            await mst.end_of_period()
        return out

    got, _, _ = _run(tmp_path, job)
    for counter, nodes, counters in got:
        assert nodes == {1, 2} and counters == {counter}
    assert [c for c, _, _ in got] == list(range(got[0][0], got[0][0] + 20))
    assert math.isfinite(got[0][0])


def test_description_errors_are_one_line(tmp_path: Path) -> None:
    """A bad description names the file, the key and what it accepts."""
    (tmp_path / "d.eds").write_text("")
    cases = {
        "[[drive]]\nnode_id = 200\njoint = 1\neds = 'd.eds'\n":
            "drive[0].node_id: must be an integer in [1, 127], got 200",
        "[[drive]]\nnode_id = 1\njoint = 1\neds = 'd.eds'\nfdc_mode = 8\n":
            "drive[0].fdc_mode: must be one of 10, -1, got 8",
        "[[drive]]\nnode_id = 1\njoint = 1\neds = 'nope.eds'\n":
            "drive[0].eds: must be an existing EDS file (relative to the description), got 'nope.eds'",
        "[[drive]]\nnode_id = 1\njoint = 1\neds = 'd.eds'\nreference = 'absolute'\nspeed = 3\n":
            "drive[0].speed: must be absent: not a key of the drive description",
        "[[drive]]\nnode_id = 1\njoint = 1\neds = 'd.eds'\nreference = 'absolute'\n"
        "tpdo = { 1 = { mapping = [[0x6041, 0]], transmission = 241 } }\n":
            "drive[0].tpdo.1.transmission: must be one of",
    }
    for text, want in cases.items():
        path = tmp_path / "bus.toml"
        path.write_text(text)
        with pytest.raises(descr.DescriptionError) as err:
            descr.load(path)
        msg = str(err.value)
        assert msg.startswith(f"{path}: {want}"), msg
        assert "\n" not in msg


def test_shipped_descriptions_load() -> None:
    """icddr.toml states the IC DDR's own timing (SPEC.md), tighter than the defaults."""
    bus = descr.load(descr.builtin("icddr"))
    assert bus.node_ids == (1, 2)
    t = bus.drives[0].timing
    assert (t.bootup_s, t.transition_s, t.feedback_window_ms, t.sdo_timeout_s) == (0.5, 0.002, 1.0, 0.1)
    assert bus.drives[0].icddr and bus.drives[0].fdc_mode == -1
    default = descr.Timing()
    assert default.bootup_s >= 1.0 and default.transition_s >= 0.01
    assert dataclasses.replace(bus.drives[0], extensions=frozenset()).icddr is False


def test_icddr_read_back_must_equal_the_dbc_layout() -> None:
    """An IC DDR drive whose read-back FEEDBACK mapping lacks the SYNC echo is refused: the
    master keeps its DBC encoders only for mappings equal to the DBC's (protocol.dictionary)."""
    from master.pdo_map import MappedEntry, MappedPdo
    from master.startup import StartupError, check_icddr
    from protocol import dictionary

    def pdo_of(d: dictionary.PdoDef, node: int, drop_last: bool = False) -> MappedPdo:
        ents = [MappedEntry(i, s, dictionary.DICTIONARY.entry(i, s).bits, False) for i, s in d.mapping]
        return MappedPdo(d.number, d.tx, d.cob_base + node, d.transmission_type,
                         tuple(ents[:-1] if drop_last else ents), False)

    good = [pdo_of(d, 1) for d in dictionary.PDOS]
    check_icddr(1, good)
    bad = [pdo_of(d, 1, drop_last=d.name == "FEEDBACK") for d in dictionary.PDOS]
    with pytest.raises(StartupError, match=r"^node 1: TPDO1 \(COB-ID 0x181\) maps 0x6041:00, "
                       r"0x6064:00, 0x2010:00, not the IC DDR FEEDBACK layout"):
        check_icddr(1, bad)


def test_readme_description_loads(tmp_path: Path) -> None:
    """The README's description of a drive that is not ours is a valid description."""
    text = (Path(__file__).parents[1] / "README.md").read_text()
    start = text.index("    [defaults]\n    eds = \"vendor_servo.eds\"")
    block = text[start:text.index("`tests/test_any_drive.py` runs", start)]
    body = "\n".join(line[4:] for line in block.splitlines())
    write_eds(str(tmp_path / "vendor_servo.eds"), object_dictionary(1))
    (tmp_path / "bus.toml").write_text(body)
    bus = descr.load(tmp_path / "bus.toml")
    d = bus.drive(1)
    assert d.counts_per_rev == 4096 and d.pdos[0].mapping == ((0x6040, 0), (0x6071, 0), (0x607A, 0))
    assert d.sdo[0].index == 0x6072 and bus.node_ids == (1, 2)
