"""The conformance suite (``python -m hil conformance``) against our own emulated node, and
against deliberately broken nodes: each defect fails the checks that concern it and no other."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import can
import pytest

import hil
from axis_fw import motion, reactions, stopping, tasks
from axis_fw.firmware import AxisFirmware
from axis_fw.heartbeat import HeartbeatService
from axis_fw.sdo_server import SdoServer
from hil.buses import fresh_virtual_channel
from hil.cli import main
from hil.conformance import Report, all_names, default_rig, run_embedded, run_on_bus
from hil.conformance.result import EMULATED
from hil.rig import Rig
from protocol import sdo
from protocol.cia402 import TRANSITIONS, DriveState, Event, Mode
from protocol.dictionary import Ix
from protocol.states import NmtState
from protocol.timing import TICK_HZ

#: Every check name (loads the registry before any test patches the tables it is built from).
ALL = all_names()


@pytest.fixture(scope="module")
def report() -> Report:
    """One full run against the emulated node 1 (shared: it is the slowest thing here)."""
    return run_embedded()


def test_every_check_passes_on_our_node(report: Report) -> None:
    """At least 30 named checks, every one passed, each with what it measured and its limit."""
    assert len(report.checks) >= 30
    assert [c.name for c in report.checks] == ALL
    assert report.passed, [(c.name, c.measured, c.limit, c.detail) for c in report.failed]
    for c in report.checks:
        assert c.name and c.limit
        if not c.skipped:
            assert c.measured is not None, c.name


def test_emulated_only_checks_are_skipped_without_the_test_port() -> None:
    """Against a node without the test port (as a real board) the checks that need it are
    skipped, not failed, and the others still run."""
    rep = run_embedded(only=["fault.watchdog.*", "identity.device_type"], test_port=False)
    emulated = [c for c in rep.checks if c.requires == EMULATED]
    assert emulated and all(c.skipped and c.passed for c in emulated)
    others = [c for c in rep.checks if c.requires != EMULATED]
    assert others and all(not c.skipped and c.passed for c in others)


def test_runs_unchanged_over_a_real_time_bus(report: Report) -> None:
    """The same checks, through a bus alone, on the wall clock: against the emulated axes served
    in a thread (``hil.serve``, paced to real time), as against a real board."""
    channel = fresh_virtual_channel()
    with hil.serve("virtual", channel, realtime=True):
        # checks without tight timing: a rig served by a Python thread on a busy host answers
        # SYNCs several ms late, far later than any board
        rep = run_on_bus("virtual", channel, 1, only=["identity.*", "sdo.abort.[a-r]*", "nmt.reset_*",
                                                      "cia402.T[2-6]*"],
                         rot_offset=report.rot_offset)
    assert len(rep.checks) >= 20
    assert rep.passed, [(c.name, c.measured, c.limit, c.detail) for c in rep.failed]


def test_cli_writes_the_json_report(tmp_path: Path) -> None:
    """``--json`` writes node, checks (name, passed, measured, limit, detail) and passed; exit 0."""
    path = tmp_path / "c.json"
    rc = main(["conformance", "--check", "identity.*", "--check", "sdo.expedited*",
               "--json", str(path)])
    doc = json.loads(path.read_text())
    assert rc == 0
    assert doc["node"] == 1 and doc["passed"] is True
    assert {c["name"] for c in doc["checks"]} >= {"identity.device_type", "sdo.expedited_upload"}
    for c in doc["checks"]:
        assert {"name", "passed", "measured", "limit", "detail"} <= set(c)


def test_cli_exit_code_is_1_when_a_check_fails(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A node with a wrong abort code: exit code 1, and the failed check is named in the table."""
    monkeypatch.setattr(SdoServer, "_abort", _wrong_abort)
    rc = main(["conformance", "--check", "sdo.abort.no_object"])
    assert rc == 1
    assert "sdo.abort.no_object" in capsys.readouterr().out


@pytest.mark.parametrize("argv, option, code", [
    (["--node", "0"], "--node", 1),
    (["--node", "x"], "--node", 1),
    (["--interface", "nosuchbus"], "--interface", 2),  # argparse's choices: a usage error
    (["--check", "no.such.check"], "--check", 1),
    (["--json", "/nonexistent-folder/c.json"], "--json", 1),
])
def test_bad_arguments_end_in_one_line(argv: list[str], option: str, code: int,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A bad argument: a non-zero exit code and one line ``error: ...`` naming the option."""
    try:
        rc = main(["conformance", *argv])
    except SystemExit as exc:  # argparse's usage errors exit 2
        rc = int(exc.code or 0)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == code
    assert len(err) == 1 and err[0].startswith("error: ") and option in err[0]


# ----------------------------------------------------------------------------- broken nodes
def broken_rig(cls: type[AxisFirmware]) -> Callable[[Sequence[can.BusABC]], Rig]:
    """A rig whose axis 1 runs the firmware ``cls`` (axis 2 stays ours)."""
    def factory(buses: Sequence[can.BusABC]) -> Rig:
        rig = default_rig(buses)
        dut = cls(rig.node_ids[0], rig.firmwares[0].board)
        dut.tx.clear()
        rig.firmwares[0] = dut
        return rig
    return factory


class LateSync(AxisFirmware):
    """Answers every SYNC one SendData slot (8 ticks, 0.33 ms) late."""

    def send_tpdos(self, counter: int, position: int) -> None:
        if not hasattr(self, "late"):
            self.late: list[tuple[int, int, int]] = []
        self.late.append((self.now + 8, counter, position))

    def tick(self) -> None:
        super().tick()
        late = getattr(self, "late", [])
        while late and late[0][0] <= self.now:
            _, counter, position = late.pop(0)
            super().send_tpdos(counter, position)


class FixedEcho(AxisFirmware):
    """FEEDBACK byte 6 is always 1, whatever the SYNC's counter."""

    def send_tpdos(self, counter: int, position: int) -> None:
        super().send_tpdos(1, position)


class NoBootUp(AxisFirmware):
    """Enters PRE-OPERATIONAL without sending the boot-up message."""

    def _boot_up(self) -> None:
        self.nmt.state = NmtState.PRE_OPERATIONAL
        self.hb.restart(self.now)


def _accept_any_counter(self: motion.CyclicDemand, counter: int, voltage: int, now: int) -> bool:
    self.voltage, self.last_accepted, self.followed = voltage, now, True
    return True


def _no_demand_limit(fw: AxisFirmware) -> None:
    limit = fw.store.get(Ix.DEMAND_LIMIT)
    fw.store.set(Ix.DEMAND_LIMIT, 0, 32767)
    try:
        ORIGINAL_SET_LIMITS(fw)
    finally:
        fw.store.set(Ix.DEMAND_LIMIT, 0, limit)


ORIGINAL_SET_LIMITS = tasks.set_limits
ORIGINAL_ABORT = SdoServer._abort
ORIGINAL_PERIOD = HeartbeatService.period_ticks


def _wrong_abort(self: SdoServer, index: int, subindex: int, code: int) -> None:
    ORIGINAL_ABORT(self, index, subindex, sdo.ABORT_GENERAL if code == sdo.ABORT_NO_OBJECT else code)


def _slow_heartbeat(self: HeartbeatService) -> int:
    return ORIGINAL_PERIOD(self) * 11 // 10


def _drives_in_switched_on(fw: AxisFirmware) -> None:
    ORIGINAL_SET_LIMITS(fw)
    if fw.drive.state is DriveState.SWITCHED_ON and fw.drive.mode is Mode.CYCLIC_VOLTAGE:
        fw.demand_applied = int(fw.store.get(Ix.VOLTAGE_DEMAND))  # the DEMAND taken anyway


ORIGINAL_ON_DEMAND = motion.CyclicDemand.on_demand


def _accept_next_counter(self: motion.CyclicDemand, counter: int, voltage: int, now: int) -> bool:
    if counter == self.sync_counter % 240 + 1:
        counter = self.sync_counter  # "the SYNC to come" taken as this one
    return ORIGINAL_ON_DEMAND(self, counter, voltage, now)


def _hold_8_bits(fw: AxisFirmware) -> int:
    return (int(fw.store.get(Ix.STOP_HOLD_MS)) & 0xFF) * TICK_HZ // 1000


def _hold_fixed_100(fw: AxisFirmware) -> int:
    return 100 * TICK_HZ // 1000


#: Checks of every area that these defects must leave passing (run with each defect).
CONTROLS = ["identity.*", "nmt.reset_*", "sdo.abort.[a-r]*", "cia402.T[2-9]*", "timing.*", "rpdo.*",
            "limits.*", "malformed.*", "fault.emcy", "fault.reset"]


def _patch(monkeypatch: pytest.MonkeyPatch, defect: str) -> Callable[[Sequence[can.BusABC]], Rig]:
    """Install ``defect``; returns the rig factory to run the suite on."""
    if defect == "late_sync":
        return broken_rig(LateSync)
    if defect == "fixed_echo":
        return broken_rig(FixedEcho)
    if defect == "no_boot_up":
        return broken_rig(NoBootUp)
    if defect == "stale_accepted":
        monkeypatch.setattr(motion.CyclicDemand, "on_demand", _accept_any_counter)
    elif defect == "no_demand_limit":
        monkeypatch.setattr(tasks, "set_limits", _no_demand_limit)
    elif defect == "heartbeat_period":
        monkeypatch.setattr(HeartbeatService, "period_ticks", _slow_heartbeat)
    elif defect == "wrong_abort_code":
        monkeypatch.setattr(SdoServer, "_abort", _wrong_abort)
    elif defect == "drives_in_switched_on":
        monkeypatch.setattr(tasks, "set_limits", _drives_in_switched_on)
    elif defect == "next_counter_accepted":
        monkeypatch.setattr(motion.CyclicDemand, "on_demand", _accept_next_counter)
    elif defect == "hold_8_bits":
        monkeypatch.setattr(reactions, "hold_ticks", _hold_8_bits)
    elif defect == "hold_fixed_100":
        monkeypatch.setattr(reactions, "hold_ticks", _hold_fixed_100)
    elif defect == "coasts":
        monkeypatch.setattr(stopping, "transition_brakes", lambda fw, index: False)
    elif defect == "fault_not_latched":
        monkeypatch.setitem(TRANSITIONS, (DriveState.FAULT, Event.SHUTDOWN),
                            (DriveState.READY_TO_SWITCH_ON, "T15"))
    else:
        raise AssertionError(defect)
    return default_rig


DEFECTS: dict[str, set[str]] = {
    "late_sync": {"timing.sync_to_feedback", "timing.sync_to_status"},
    "fixed_echo": {"timing.counter_echo", "timing.counter_echo_own_count"},
    "stale_accepted": {"rpdo.stale_refused", "rpdo.stale_counted", "rpdo.next_counter_refused",
                       "rpdo.next_counter_counted"},
    "no_demand_limit": {"rpdo.demand_clamp.default", "rpdo.demand_clamp.negative",
                        "rpdo.demand_clamp.internal_limit_bit", "rpdo.demand_clamp.configured"},
    "heartbeat_period": {"heartbeat.period", "heartbeat.period_follows_0x1017"},
    "no_boot_up": {"nmt.boot_up.reset_node", "nmt.boot_up.reset_comm"},
    "wrong_abort_code": {"sdo.abort.no_object"},
    "fault_not_latched": {"fault.latching"},
    "drives_in_switched_on": {"rpdo.switched_on_not_driven"},
    "next_counter_accepted": {"rpdo.next_counter_refused", "rpdo.next_counter_counted"},
    "hold_8_bits": {"fault.heartbeat_lost.hold_default"},
    "hold_fixed_100": {"fault.heartbeat_lost.hold_default"},
    "coasts": {"stop.disable_operation_option_1", "stop.shutdown_option_1",
               "stop.disable_voltage_option_1"},
}


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_a_broken_node_fails_exactly_the_checks_concerned(defect: str, report: Report,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Each defect fails the checks that concern it, and every other check run (the concerned
    ones plus a control set from every area) still passes."""
    factory = _patch(monkeypatch, defect)
    rep = run_embedded(only=[*DEFECTS[defect], *CONTROLS], rig_factory=factory,
                       rot_offset=report.rot_offset)
    failed = {c.name for c in rep.failed}
    assert failed == DEFECTS[defect], [(c.name, c.measured, c.limit, c.detail) for c in rep.failed]
    assert len(rep.checks) > 3 * len(failed)


def test_the_checks_use_the_bus_alone() -> None:
    """The checks and the link import none of the node's code: only ``protocol``, the master's
    SDO client and clock, and the suite itself (the test port and the embedded runner may)."""
    import ast

    folder = Path(__file__).resolve().parents[1] / "hil" / "conformance"
    allowed = ("protocol", "master.clock", "master.sdo_client", "hil.conformance", "can", "canopen")
    for path in folder.glob("*.py"):
        if path.stem in ("port", "embedded", "__init__"):
            continue
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module for n in ast.walk(tree)
                  if isinstance(n, ast.ImportFrom) and n.level == 0 and n.module]
        ours = [n for n in names if n.split(".")[0] in {"protocol", "axis_fw", "master", "hil"}]
        bad = [n for n in ours if not any(n == a or n.startswith(a + ".") for a in allowed)]
        assert not bad, (path.name, bad)
