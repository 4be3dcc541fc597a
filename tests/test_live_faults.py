"""Faults injected into a running rig (``hil rig --control``, ``hil inject / clear / state``).

The reference for "the same effect" is a scenario file: its ``[[fault]]`` loaded by
``hil.scenario`` and applied by the scenario's injector on the simulated bus, with the frames the
axes then send (the EMCY a stalled task table causes, the boot-up of a reset axis) compared with
those of a live rig given the same fault through its control interface.
"""

from __future__ import annotations

import json
import random
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from hil import scenario
from hil.buses import fresh_virtual_channel, node_buses
from hil.cli import main
from hil.embedded_bus import EmbeddedBus
from hil.faults import Injector
from hil.live_faults import ControlServer, LiveFaults, send_request
from hil.rig import Rig
from hil.rig_server import DEFAULT_CONTROL_HOST, RealTimeServer, advance_with
from protocol.timing import TICK_HZ

WAIT_S = 30.0  #: generous wall-clock bound for what a live rig must do (never reached if it works)

SCENARIO = """
name = "live-equivalence"
seed = 0
[[fault]]
kind = "stall"
nodes = [1]
duration_ms = 5
[[fault]]
kind = "axis_reset"
nodes = [2]
"""


def axis_events(frames: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
    """What a master sees of a fault: the EMCYs, and each heartbeat whose state changed (from
    PRE-OPERATIONAL, where the axes are before the faults)."""
    out: list[tuple[int, bytes]] = []
    last: dict[int, bytes] = {0x701: b"\x7f", 0x702: b"\x7f"}
    for can_id, data in frames:
        if 0x81 <= can_id <= 0x82:
            out.append((can_id, data))
        elif 0x701 <= can_id <= 0x702 and last.get(can_id) != data:
            last[can_id] = data
            out.append((can_id, data))
    return sorted(out, key=lambda f: f[0] & 0x7F)  # node by node, each in time order


def scenario_frames(tmp_path: Path) -> list[tuple[int, bytes]]:
    """The scenario file's faults on the simulated bus, armed at 0.2 s; the axes' frames to 0.6 s."""
    path = tmp_path / "live.toml"
    path.write_text(SCENARIO)
    sc = scenario.load(path)
    frames: list[tuple[int, bytes]] = []
    bus = EmbeddedBus(log=lambda m: frames.append((m.arbitration_id, bytes(m.data))))
    try:
        rig = Rig(bus.axis_buses(), seed=0, bus_model=bus)
        inj = Injector(list(sc.faults), bus, rig, random.Random(sc.seed))
        rig.advance_to(int(0.2 * TICK_HZ))
        before = len(frames)
        inj.arm(rig.now)
        rig.advance_to(int(0.6 * TICK_HZ))
    finally:
        bus.shutdown()
    return [(i, d) for i, d in frames[before:] if i & 0x7F in (1, 2)]


@dataclass
class LiveRig:
    rig: Rig
    live: LiveFaults
    control: ControlServer
    observer: can.BusABC
    port: int

    def frames(self) -> list[tuple[int, bytes]]:
        out = []
        while (m := self.observer.recv(0)) is not None:
            out.append((m.arbitration_id, bytes(m.data)))
        return out


@pytest.fixture
def live_rig() -> Iterator[LiveRig]:
    """A rig served in real time (slowed x0.5, lag tolerated: a loaded machine must not stop it)
    on a virtual bus, with its control interface on a free loopback port."""
    channel = fresh_virtual_channel()
    stop = threading.Event()
    with node_buses("virtual", channel, 2) as buses:
        observer = can.Bus(interface="virtual", channel=channel)
        rig = Rig(buses, seed=0)
        live = LiveFaults(rig)
        control = ControlServer(live, DEFAULT_CONTROL_HOST, 0).start()
        server = RealTimeServer(rig, time_scale=0.5, max_lag_s=1000.0, live=live)
        errors: list[BaseException] = []

        def serve() -> None:
            try:
                server.run(None, stop.is_set)
            except BaseException as exc:  # reported below
                errors.append(exc)

        thread = threading.Thread(target=serve, name="live-rig", daemon=True)
        thread.start()
        try:
            yield LiveRig(rig, live, control, observer, control.address[1])
        finally:
            stop.set()
            thread.join(timeout=WAIT_S)
            control.stop()
            observer.shutdown()
        assert not errors, errors


def wait_for(cond, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + WAIT_S
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def hil(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_inject_matches_the_scenario_file(live_rig: LiveRig, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """`hil inject stall --node 1 --duration-ms 5` and `hil inject axis_reset --node 2` on a
    running rig: the master sees the same EMCY (watchdog, fault code 1) and the same boot-up and
    heartbeat states as with the same two faults in a scenario file."""
    want = axis_events(scenario_frames(tmp_path))
    assert (0x81, bytes.fromhex("1060810100000000")) in want and (0x702, b"\x00") in want
    lr = live_rig
    wait_for(lambda: lr.rig.now > int(0.2 * TICK_HZ), "the rig to run 0.2 s")
    lr.frames()  # before the faults
    port = str(lr.port)
    code, out, err = hil(capsys, "inject", "stall", "--node", "1", "--duration-ms", "5", "--port", port)
    assert code == 0 and out.startswith("injected stall at t=") and err == ""
    assert hil(capsys, "inject", "axis_reset", "--node", "2", "--port", port)[0] == 0
    t_inject = lr.live.events[-1].tick
    wait_for(lambda: lr.rig.now > t_inject + int(0.4 * TICK_HZ), "0.4 s after the faults")
    got = axis_events([(i, d) for i, d in lr.frames() if i & 0x7F in (1, 2)])
    assert got == want


def test_injections_are_logged_and_cleared(live_rig: LiveRig, capsys: pytest.CaptureFixture[str]) -> None:
    """Each injection and clear is an event with its virtual time (tick boundary), listed by
    `hil state` with the active faults; `hil clear` restores the healthy resolver."""
    lr = live_rig
    seen: list[object] = []
    lr.live.listeners.append(seen.append)
    port = str(lr.port)
    healthy = lr.rig.firmwares[0].board.rdc
    code, out, _ = hil(capsys, "inject", "resolver_offset", "--node", "1", "--offset-counts", "300",
                       "--port", port)
    assert code == 0
    assert lr.rig.firmwares[0].board.rdc is not healthy
    code, out, _ = hil(capsys, "state", "--port", port)
    state = json.loads(out)
    assert [a["kind"] for a in state["active"]] == ["resolver_offset"]
    ev = state["events"][0]
    assert ev["command"] == "inject" and ev["fault"]["offset_counts"] == 300
    assert ev["time_s"] == pytest.approx(ev["tick"] / TICK_HZ) and ev["tick"] <= state["tick"]
    assert hil(capsys, "clear", "--port", port)[0] == 0
    assert lr.rig.firmwares[0].board.rdc is healthy
    state = json.loads(hil(capsys, "state", "--port", port)[1])
    assert state["active"] == [] and [e["command"] for e in state["events"]] == ["inject", "clear"]
    assert len(seen) == 2


@pytest.mark.parametrize("argv,needle", [
    (["inject", "stall", "--duration-ms", "-1"], "duration_ms -1 out of range; accepted: 0 .. 10000"),
    (["inject", "supply_sag", "--fraction", "1.5"], "fraction 1.5 out of range"),
    (["inject", "stall", "--fraction", "0.5"], "unknown key(s) ['fraction'] for stall"),
    (["inject", "corrupt"], "kind 'corrupt' acts on the simulated bus of a scenario run"),
    (["inject", "master_crash"], "a live rig takes: stall"),
])
def test_bad_injections_get_one_line(live_rig: LiveRig, capsys: pytest.CaptureFixture[str],
                                     argv: list[str], needle: str) -> None:
    """Out of range, a parameter of another kind, a kind only the simulated bus has: one line
    `error: ...`, exit 1, nothing injected."""
    code, out, err = hil(capsys, *argv, "--port", str(live_rig.port))
    assert code == 1 and out == "" and err.startswith("error: ") and needle in err
    assert len(err.strip().splitlines()) == 1
    assert live_rig.live.events == []


def test_unknown_kind_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown kind is refused before any connection: a usage line naming KIND, exit 2."""
    with pytest.raises(SystemExit) as info:
        main(["inject", "meltdown"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) <= 2 and "KIND" in err[-1] and "meltdown" in err[-1]


def test_no_rig_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """No rig listening: `error: no live rig on 127.0.0.1:PORT ...`, exit 1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    code, out, err = hil(capsys, "state", "--port", str(port))
    assert code == 1 and err.startswith(f"error: no live rig on 127.0.0.1:{port}")


def raw(port: int, payload: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=WAIT_S) as s:
        s.sendall(payload)
        s.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    return data


def test_control_interface_is_loopback_and_refuses_garbage(live_rig: LiveRig) -> None:
    """It binds 127.0.0.1 (the default of `hil rig --control-host`); an HTTP request, binary
    noise, an over-long line, JSON that is not a request, a request with a stray key: each gets
    one JSON line {"ok": false, "error": ...}; the rig runs on, nothing injected."""
    lr = live_rig
    assert lr.control.address[0] == "127.0.0.1"
    for payload in (b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n", bytes(range(256)) + b"\n",
                    b"x" * 10_000 + b"\n", b"[1, 2, 3]\n", b'{"cmd": "reboot"}\n',
                    b'{"cmd": "state", "extra": 1}\n', b'{"cmd": "inject", "fault": 5}\n', b""):
        answer = raw(lr.port, payload)
        assert answer.endswith(b"\n") and answer.count(b"\n") == 1, payload[:20]
        doc = json.loads(answer)
        assert doc["ok"] is False and isinstance(doc["error"], str) and "\n" not in doc["error"]
    t = lr.rig.now
    wait_for(lambda: lr.rig.now > t, "the rig to run on")
    assert send_request({"cmd": "state"}, port=lr.port)["ok"] is True
    assert lr.live.events == []


def test_lockstep_injection_is_at_a_tick_boundary_and_replays() -> None:
    """In lockstep the fault acts at the tick it is applied at: two runs with the injection at
    the same virtual time give byte-identical frames, and the EMCY equals the scenario's."""
    runs = []
    for _ in range(2):
        frames: list[tuple[float, int, bytes]] = []
        with node_buses("virtual", fresh_virtual_channel(), 2) as buses:
            rig = Rig(buses, seed=0, log=lambda m, frames=frames: frames.append(
                (m.timestamp, m.arbitration_id, bytes(m.data))))
            live = LiveFaults(rig)
            advance_with(rig, live, int(0.2 * TICK_HZ))
            answer = live.apply({"cmd": "inject", "fault": {"kind": "stall", "nodes": [1],
                                                             "duration_ms": 5}})
            assert answer["tick"] == int(0.2 * TICK_HZ)
            advance_with(rig, live, int(0.5 * TICK_HZ))
        runs.append(frames)
    assert runs[0] == runs[1]
    assert (0x81, bytes.fromhex("1060810100000000")) in [(i, d) for _, i, d in runs[0]]


def test_an_injection_acts_at_the_tick_it_is_applied_at() -> None:
    """A window that starts now acts at this tick boundary: right after `apply` returns, before
    the rig advances at all, axis 1 reads through the offset resolver (not one service later)."""
    with node_buses("virtual", fresh_virtual_channel(), 2) as buses:
        rig = Rig(buses, seed=0)
        live = LiveFaults(rig)
        advance_with(rig, live, int(0.1 * TICK_HZ))
        healthy = rig.firmwares[0].board.rdc
        tick = rig.now
        live.apply({"cmd": "inject", "fault": {"kind": "resolver_offset", "nodes": [1],
                                                "offset_counts": 300}})
        assert rig.now == tick
        assert rig.firmwares[0].board.rdc is not healthy
        assert rig.firmwares[1].board.rdc is rig._readers[1]


def test_rig_cli_logs_injections_in_its_output_and_json(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """`hil rig --control 0 --json FILE`: the control line names the port; an injection is
    printed with its virtual time and listed in the JSON under "injections"."""
    out_json = tmp_path / "rig.json"
    result: list[int] = []
    argv = ["rig", "--interface", "virtual", "--channel", fresh_virtual_channel(), "--control", "0",
            "--duration", "2", "--time-scale", "0.5", "--max-lag", "1000", "--json", str(out_json)]
    thread = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    thread.start()
    err = ""
    deadline = time.monotonic() + WAIT_S
    while "control interface on" not in err:
        assert time.monotonic() < deadline, err
        time.sleep(0.02)
        err += capsys.readouterr().err
    port = int(err.split("control interface on 127.0.0.1:")[1].split()[0])
    assert main(["inject", "stall", "--node", "2", "--duration-ms", "1", "--port", str(port)]) == 0
    thread.join(timeout=WAIT_S * 4)
    assert result == [0]
    err += capsys.readouterr().err
    doc = json.loads(out_json.read_text())
    (ev,) = doc["injections"]
    assert ev["fault"] == {"kind": "stall", "nodes": [2], "duration_ms": 1}
    assert f"rig: t={ev['time_s']:.6f} s inject stall nodes=[2] duration_ms=1" in err


def test_an_over_long_request_is_answered_every_time() -> None:
    """The server answers an over-long line, then reads the rest before it closes: closed with
    those bytes unread, the connection would reset and the client lose the answer (before, 11 in
    300 such requests here ended in ENOTCONN or ECONNRESET)."""
    srv = ControlServer(None, "127.0.0.1", 0).start()  # type: ignore[arg-type]  # refused before use
    try:
        for _ in range(400):  # 11 in 300 lost before: all 400 kept by chance about once in 10^6
            answer = json.loads(raw(srv.address[1], b"x" * 10_000 + b"\n"))
            assert answer["ok"] is False and "at most 4096 bytes" in answer["error"]
    finally:
        srv.stop()
