"""The rig served to a master elsewhere: cross-process lockstep through time grants, and real time.

Here the "other process" is a thread on python-can's in-process virtual bus (the same code runs
over SocketCAN or udp_multicast in two processes: ``.ci/vm/two-process.sh`` and the namespace
test below). No test waits on the wall clock for timing; real-time tests assert outcomes only.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest

from hil.buses import can_log, fresh_virtual_channel
from hil.cli import main
from hil.cli.run_cmd import _rt_stats
from hil.rig import Rig
from hil.rig_server import serve_lockstep
from hil.session import SessionConfig, run_session
from master.lockstep import GrantingClock
from master.master import Master
from protocol import timegrant as tg
from protocol.timing import TICK_HZ
from tests.test_end_to_end import short_job

ROOT = Path(__file__).resolve().parents[1]


def test_time_grant_frames_round_trip() -> None:
    """GRANT and REACHED pack to 8 bytes on 0x7F0/0x7F1, whose node bits are no axis's."""
    cid, data = tg.Grant(123456, 7, tg.FLAG_END).encode()
    assert (cid, data.hex()) == (0x7F0, "40e20100070001" + "00")
    assert tg.decode(cid, data) == tg.Grant(123456, 7, 1)
    cid, data = tg.Reached(99, 65535, 1, 2).encode()
    assert cid == 0x7F1 and tg.decode(cid, data) == tg.Reached(99, 65535, 1, 2)
    assert tg.decode(0x7F1, data[:7]) is None and tg.decode(0x181, data) is None
    assert all(i & 0x7F not in (1, 2, 3, 4) for i in tg.TIME_GRANT_IDS)


def _lockstep_in_thread(tmp_path: Path, job, seed: int = 0):  # type: ignore[no-untyped-def]
    """The master through time grants; the rig served in a thread on the same virtual channel."""
    ch = fresh_virtual_channel()
    log_path = tmp_path / "two.log"
    errors: list[BaseException] = []
    with can_log(str(log_path)) as log:
        buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
        try:
            rig = Rig(buses, seed=seed, log=log.on_message_received if log else None)

            def serve() -> None:
                try:
                    serve_lockstep(rig, idle_timeout_s=60.0)
                except BaseException as exc:  # handed to the test
                    errors.append(exc)

            th = threading.Thread(target=serve, daemon=True)
            th.start()
            result = run_session(SessionConfig(channel=ch, external_rig=True, lockstep=True), job)
            th.join(timeout=60.0)
            assert not th.is_alive(), "the rig did not stop at the end of the session"
        finally:
            for b in buses:
                b.shutdown()
    assert not errors, errors
    return result, log_path.read_bytes()


def test_cross_process_lockstep_equals_one_process_lockstep(tmp_path: Path) -> None:
    """Same seed: the same positions and a byte-identical CAN log through time grants as with the
    rig in the master's process."""
    one_log = tmp_path / "one.log"
    # the one-process run on python-can's virtual bus (a channel named): the same transport model
    # (receive latency) as a rig in another process, not the embedded bus model
    one = run_session(SessionConfig(seed=5, log_path=str(one_log), channel=fresh_virtual_channel()),
                      short_job)
    two, two_log = _lockstep_in_thread(tmp_path, short_job, seed=5)
    assert two == one
    assert two_log == one_log.read_bytes()
    assert b"7F0" not in two_log and b"7F1" not in two_log  # the exchange is not in the log


def test_realtime_measurements_are_computed(tmp_path: Path) -> None:
    """A short embedded real-time run: the master's rt keys exist and come from measurements
    (one latency per FEEDBACK, one jitter per period); their values are not asserted."""
    held: dict[str, Master] = {}
    run_session(SessionConfig(realtime=True), short_job, started=lambda mst: held.update(m=mst))
    rt = _rt_stats(held["m"])
    assert rt is not None
    s = rt.summary("rt_")
    for key in ("rt_missed_deadlines", "rt_latency_p50_ms", "rt_latency_p99_ms", "rt_latency_max_ms",
                "rt_jitter_p99_ms", "rt_lag_max_ms"):
        assert key in s
    assert s["rt_latency_count"] >= 2 * 40  # both axes answered every SYNC of the job
    assert s["rt_jitter_count"] >= 30
    assert all(isinstance(s[k], float) and math.isfinite(s[k])  # type: ignore[arg-type]
               for k in ("rt_latency_p99_ms", "rt_jitter_p99_ms"))


def test_a_rig_too_slow_for_real_time_fails_on_both_sides(monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A rig that becomes 2x too slow after 0.3 s says so and exits non-zero; the master facing
    it reports the missing answers and exits non-zero too (both bounded by their own timeouts)."""
    original = Rig.advance_to

    def slow(self: Rig, tick: int) -> None:
        span_s = (tick - self.now) / 24000
        original(self, tick)
        if self.time_s > 0.3:
            time.sleep(span_s * 4)  # 4 s per s of protocol time, where 2 s are available

    monkeypatch.setattr(Rig, "advance_to", slow)
    ch = fresh_virtual_channel()
    common = ["--interface", "virtual", "--channel", ch, "--time-scale", "0.5"]
    rig_rc: list[int] = []
    th = threading.Thread(target=lambda: rig_rc.append(main(["rig", *common, "--duration", "60"])),
                          daemon=True)
    th.start()
    master_rc = main(["run", "--external-rig", *common, "--movements", "I"])
    th.join(timeout=60.0)
    err = capsys.readouterr().err
    assert rig_rc == [1] and master_rc == 1, err
    assert "error: rig too slow for real time" in err
    assert "rig: " in err and "master: " in err  # both printed their measurements
    assert "error: no FEEDBACK" in err or "did not boot up" in err or "error: axis" in err, err


def _netns_ok() -> bool:
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-n", "true"], capture_output=True, timeout=30)
    return r.returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(not _netns_ok(), reason="needs root and unshare -n (a private network namespace)")
def test_two_processes_in_lockstep_over_udp_multicast(tmp_path: Path) -> None:
    """`hil rig --lockstep` and `hil run --external-rig --lockstep` as two processes, over
    python-can's udp_multicast inside a private network namespace (its traffic never leaves this
    machine): the same CAN log as the one-process run. Movement I only, to stay quick."""
    one_log = tmp_path / "one.log"
    assert main(["run", "--job", "movements", "--robot", "design", "--channel", "one-process",
                 "--movements", "I", "--log", str(one_log), "--json",
                 str(tmp_path / "one.json")]) == 0
    proc = subprocess.run([str(ROOT / ".ci" / "netns-run"), "sh", "-c",
                           f"{sys.executable} -B -m hil rig --interface udp_multicast "
                           f"--channel 239.74.163.2 --lockstep --idle-timeout 60 --log {tmp_path}/two.log & "
                           f"{sys.executable} -B -m hil run --interface udp_multicast "
                           f"--channel 239.74.163.2 --external-rig --lockstep --movements I "
                           f"--json {tmp_path}/two.json && wait $!"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    import json
    one = json.loads((tmp_path / "one.json").read_text())
    two = json.loads((tmp_path / "two.json").read_text())
    assert two["movements"] == one["movements"] and two["virtual_time_s"] == one["virtual_time_s"]
    assert (tmp_path / "two.log").read_bytes() == one_log.read_bytes()


@pytest.mark.slow
@pytest.mark.skipif(not _netns_ok(), reason="needs root and unshare -n (a private network namespace)")
def test_conformance_against_a_rig_in_another_process(tmp_path: Path) -> None:
    """`hil conformance --lockstep` against `hil rig --lockstep` in another process (udp_multicast
    in a private network namespace): every check that needs no test port runs, and each passes
    exactly as it does against the embedded node in this process."""
    out = tmp_path / "c.json"
    proc = subprocess.run([str(ROOT / ".ci" / "netns-run"), "sh", "-c",
                           f"{sys.executable} -B -m hil rig --interface udp_multicast "
                           f"--channel 239.74.163.4 --lockstep --idle-timeout 60 & "
                           f"{sys.executable} -B -m hil conformance --interface udp_multicast "
                           f"--channel 239.74.163.4 --lockstep --json {out}; s=$?; wait $!; exit $s"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    import json
    two = json.loads(out.read_text())
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr
    assert main(["conformance", "--no-test-port", "--json", str(tmp_path / "one.json")]) == 0
    one = json.loads((tmp_path / "one.json").read_text())
    ran = {c["name"]: c["passed"] for c in two["checks"] if not c["skipped"]}
    assert len(ran) >= 30 and all(ran.values())
    assert ran == {c["name"]: c["passed"] for c in one["checks"] if not c["skipped"]}


def test_conformance_lockstep_needs_a_shared_bus(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["conformance", "--lockstep"]) == 1
    assert "--lockstep" in capsys.readouterr().err


def test_conformance_ends_when_the_rig_stops_answering() -> None:
    """A rig that stops serving time grants midway (here: at 1 s of virtual time) ends the suite
    at the next grant: the checks not yet run are recorded as not run, with the reason, and the
    report is cut short; the suite does not wait out the grant timeout once per remaining check."""
    import asyncio

    from hil.conformance.context import Tolerance
    from hil.conformance.embedded import LOCKSTEP_STEP_S
    from hil.conformance.link import NodeLink
    from hil.conformance.suite import all_names, run_checks

    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
    suite_bus = can.Bus(interface="virtual", channel=ch)
    try:
        rig = Rig(buses, seed=0)
        th = threading.Thread(target=serve_lockstep, args=(rig, 60.0, int(1.0 * TICK_HZ)),
                              daemon=True)
        th.start()
        granting = GrantingClock(suite_bus, grant_timeout_s=2.0)

        async def suite():  # type: ignore[no-untyped-def]
            await granting.connect()
            link = NodeLink(granting.bus, granting, 1, resolution_s=LOCKSTEP_STEP_S)
            return await run_checks(link, None, Tolerance.for_granted_lockstep(LOCKSTEP_STEP_S))

        report = asyncio.run(suite())
        th.join(timeout=10.0)
    finally:
        for b in (*buses, suite_bus):
            b.shutdown()
    assert "LinkLostError" in report.lost and "rig did not" in report.lost
    assert not report.passed
    not_run = [c.name for c in report.checks if c.detail.startswith("not run: ")]
    ran = [c.name for c in report.checks if not c.detail.startswith(("not run: ", "not measured: "))]
    assert ran and not_run  # some checks ran in the first second, the rest did not
    assert [c.name for c in report.checks] == all_names()


def _grant_steps(buses: list[can.BusABC], master_bus: can.BusABC, steps: int,
                 **clock_args: float) -> tuple[list[int], list[int], GrantingClock]:
    """A rig on ``buses`` served in a thread; the master's clock on ``master_bus`` connects and
    sleeps ``steps`` times by 5 ms. Returns the rig's tick after each sleep, what
    ``serve_lockstep`` returned (in a list, once it has), and the clock. Shuts the buses down."""
    import asyncio

    served: list[int] = []
    try:
        rig = Rig(buses, seed=0)
        th = threading.Thread(target=lambda: served.append(serve_lockstep(rig, 60.0)), daemon=True)
        th.start()
        granting = GrantingClock(master_bus, **clock_args)

        async def grants() -> list[int]:
            await granting.connect()
            reached = []
            for k in range(1, steps + 1):
                await granting.sleep_until(k * 0.005)
                reached.append(rig.now)
            granting.close()
            return reached

        reached = asyncio.run(grants())
        th.join(timeout=10.0)
    finally:
        for b in (*buses, master_bus):
            b.shutdown()
    return reached, served, granting


def test_a_lost_time_grant_is_sent_again() -> None:
    """A GRANT lost on one of the rig's sockets (a full receive queue) would leave both processes
    waiting on each other until their timeouts; the master sends it again after
    ``grant_retry_s`` and the exchange goes on, to the same instants (the rig answers the
    repeat without advancing twice)."""
    from can.interfaces.virtual import VirtualBus

    class LosesGrant3(VirtualBus):  # type: ignore[misc]
        lost = 0

        def _recv_internal(self, timeout):  # type: ignore[no-untyped-def]
            msg, filtered = super()._recv_internal(timeout)
            if (msg is not None and msg.arbitration_id == tg.GRANT_ID and not self.lost
                    and tg.decode(msg.arbitration_id, bytes(msg.data)).seq == 3):
                self.lost += 1
                return None, filtered
            return msg, filtered

    ch = fresh_virtual_channel()
    buses = [can.Bus(interface="virtual", channel=ch), LosesGrant3(channel=ch)]
    reached, served, granting = _grant_steps(buses, can.Bus(interface="virtual", channel=ch), 5,
                                             grant_timeout_s=60.0, grant_retry_s=0.5)
    assert buses[1].lost == 1 and granting.resent >= 1
    assert reached == [k * 120 for k in range(1, 6)]  # 5 ms = 120 MSRC ticks at 24 kHz, each once
    assert served == [1 + 5]  # the first grant (connect) and five, the repeat not counted


def test_a_first_grant_that_only_one_rig_bus_saw_is_no_deadlock() -> None:
    """The master repeats its first GRANT until the rig answers; one repeat can reach the rig's
    first socket before its second is open. That copy has no twin on the second socket: the rig
    must answer it as the repeat it is, not wait for its twin there and skip the next grant (both
    processes then waited for each other until their timeouts: a CI run lost 25 minutes so)."""
    ch = fresh_virtual_channel()
    master_bus = can.Bus(interface="virtual", channel=ch)
    first = can.Bus(interface="virtual", channel=ch)
    cid, data = tg.Grant(0, 0).encode()
    master_bus.send(can.Message(arbitration_id=cid, data=data, is_extended_id=False))
    buses = [first, can.Bus(interface="virtual", channel=ch)]  # the second opened after it
    reached, served, _ = _grant_steps(buses, master_bus, 3, grant_timeout_s=20.0, grant_retry_s=60.0)
    assert reached == [120, 240, 360] and served == [1 + 3]
