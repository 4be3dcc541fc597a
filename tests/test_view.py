"""The live view without a browser: SDO transfers put together from a real node's answers, the
state a session's frames give, a replayed log giving the same, the sampler's bounded work, the
run's log unchanged by the tap, and the server refusing what is not its own requests."""

from __future__ import annotations

import http.client
import os
import re
import socket
import struct
from pathlib import Path

import pytest

from axis_fw.firmware import AxisFirmware
from hil.canbus.bits import max_frame_bits_with_ifs
from hil.session import SessionConfig, run_session
from hil.view.replay import check_log, replay
from hil.view.sampler import FrameTap, Hub, Sampler, Stream
from hil.view.sdo_trace import SdoTracker
from hil.view.server import ViewServer
from hil.view.state import INJECTION_ROWS, SERIES_STEP_S, ViewState
from master.master import Master
from protocol import dictionary
from protocol.cia402 import state_of
from protocol.errors import DecodeError


def frame_bit_bounds(n_bytes: int) -> tuple[int, int]:
    """A standard data frame's bus time with intermission, fewest and most stuff bits [bits]:
    44 + 8n unstuffed plus 3 (ISO 11898-1), and the worst case of Davis et al. 2007."""
    return 44 + 8 * n_bytes + 3, max_frame_bits_with_ifs(n_bytes)


def _exchange(dut: AxisFirmware, state: ViewState, t_s: float, request: bytes) -> bytes:
    """One request to the node and its answer, both fed to the view as the bus would carry them."""
    nid = dut.node_id
    dut.tx.clear()
    state.feed(t_s, 0x600 + nid, request)
    dut.on_frame(0x600 + nid, request)
    dut.step(32)
    resp = [d for cid, d in dut.tx if cid == 0x580 + nid]
    dut.tx.clear()
    assert len(resp) == 1
    state.feed(t_s + 0.001, 0x580 + nid, resp[0])
    return resp[0]


def test_sdo_transfers_one_line_each(dut: AxisFirmware) -> None:
    """A segmented upload of 0x1008 (literal CiA 301 requests to the real node) is one line holding
    the whole device name of protocol.dictionary; an expedited write names the EDS entry and
    value; a read of a missing object is one line with the node's abort code and its meaning."""
    state = ViewState("test")
    resp = _exchange(dut, state, 1.0, struct.pack("<BHB", 0x40, 0x1008, 0) + bytes(4))
    assert resp[0] & 0xE0 == 0x40 and not resp[0] & 0x02  # segmented: the test is about that
    toggle, t = 0, 1.01
    while True:
        seg = _exchange(dut, state, t, bytes([0x60 | toggle]) + bytes(7))
        toggle ^= 0x10
        t += 0.01
        if seg[0] & 0x01:
            break
    _exchange(dut, state, 2.0, struct.pack("<BHBH", 0x2B, 0x2001, 0, 26000) + bytes(2))
    _exchange(dut, state, 3.0, struct.pack("<BHB", 0x40, 0x5FFF, 0) + bytes(4))
    lines = state.snapshot()["sdo"]
    assert len(lines) == 3, lines
    assert "axis 1 SDO read 0x1008:00 Manufacturer device name" in lines[0]
    assert f"= {dictionary.DEVICE_NAME!r} ({len(dictionary.DEVICE_NAME.encode())} bytes, " in lines[0]
    assert "axis 1 SDO write 0x2001:00 Demand limit = 26000 (0x6590) (2 bytes, " in lines[1]
    assert "aborted 0x06020000 (object does not exist" in lines[2]
    rtt = state.snapshot()["sdo_round_trip_ms"]
    assert rtt["max"] == pytest.approx(1.0)  # every answer fed 1 ms after its request


def test_tracker_ignores_an_answer_without_a_request() -> None:
    """A server frame with no transfer open (a log cut in the middle) makes no line."""
    tracker = SdoTracker(ViewState("t").sdo.od)
    assert tracker.feed(0.0, 1, False, bytes([0x60, 0x60, 0x60, 0, 0, 0, 0, 0])) is None


class _Frames:
    """Every frame a session's log listener saw."""

    def __init__(self) -> None:
        self.frames: list = []
        self.append = self.frames.append


def _short_session(tmp_path: Path, tap: _Frames | None, name: str) -> Path:
    """Discover and enable both axes, 0.5 s of cycles: the embedded lockstep rig with a log."""
    log = tmp_path / name

    async def job(mst: Master, rig: object) -> None:
        for _ in range(50):
            await mst.sync()
            await mst.end_of_period()

    cfg = SessionConfig(log_path=str(log), tap=None if tap is None else tap.append)
    run_session(cfg, job)
    return log


@pytest.fixture(scope="module")
def session_frames(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, _Frames, Path]:
    tmp = tmp_path_factory.mktemp("view")
    tap = _Frames()
    with_tap = _short_session(tmp, tap, "with.log")
    without = _short_session(tmp, None, "without.log")
    return with_tap, tap, without


def test_tap_leaves_the_log_unchanged(session_frames: tuple[Path, _Frames, Path]) -> None:
    """The same session with and without the view's tap writes byte-identical CAN logs, and the
    tap saw every frame the log holds."""
    with_tap, tap, without = session_frames
    assert with_tap.read_bytes() == without.read_bytes()
    assert len(tap.frames) == len(with_tap.read_text().splitlines())


def _fed(frames: list) -> ViewState:
    state = ViewState("t")
    for msg in frames:
        state.feed(msg.timestamp, msg.arbitration_id, bytes(msg.data))
    return state


def test_state_of_a_session(session_frames: tuple[Path, _Frames, Path]) -> None:
    """After discover and enable: both axes OPERATIONAL (heartbeats) and OPERATION ENABLED (the
    last FEEDBACK's statusword through protocol.cia402), the master's discovery SDO reads shown,
    every frame counted, SYNC-to-FEEDBACK inside the 1 ms feedback window, and the bus load
    between the frames' unstuffed and worst-case stuffed lengths over the window."""
    _, tap, _ = session_frames
    frames = list(tap.frames)
    snap = _fed(frames).snapshot()
    assert [n["node"] for n in snap["nodes"]] == [1, 2]
    for n in snap["nodes"]:
        assert n["nmt"] == "OPERATIONAL"
        last_fb = [f for f in frames if f.arbitration_id == 0x180 + n["node"]][-1]
        sw = int.from_bytes(last_fb.data[:2], "little")
        assert n["drive"] == state_of(sw).name == "OPERATION_ENABLED"
        delay = n["sync_to_feedback_ms"]
        assert 0 < delay["max"] < 1.0
    assert snap["frames"] == len(frames) and snap["malformed"] == 0
    # the start-up's last reads: the PDO mappings read back (the identity reads before them have
    # scrolled out of the bounded list by now)
    assert any(re.search(r"SDO read 0x1[4-9A]0[0-4]:0[0-9] [RT]PDO[1-5] (mapping|communication)", line)
               for line in snap["sdo"]), snap["sdo"]
    assert snap["arm"] is not None
    t_end = frames[-1].timestamp
    window = [f for f in frames if f.timestamp >= t_end - 0.5]
    lo = sum(frame_bit_bounds(len(f.data))[0] for f in window) / 0.5e6
    hi = sum(frame_bit_bounds(len(f.data))[1] for f in window) / 0.5e6
    assert lo <= snap["load"]["total"] <= hi
    assert snap["load"]["total"] == pytest.approx(sum(snap["load"]["by_sender"].values()))


def test_replay_shows_the_same(session_frames: tuple[Path, _Frames, Path]) -> None:
    """The session's candump log replayed into a tap gives the state the live tap gave."""
    log, tap, _ = session_frames
    check_log(str(log))
    replayed = _Frames()
    n = replay(str(log), replayed.append, speed=100.0)
    assert n == len(tap.frames)
    live, again = _fed(list(tap.frames)).snapshot(), _fed(list(replayed.frames)).snapshot()
    for key in ("frames", "sdo", "events", "master_nmt"):
        assert again[key] == live[key], key
    assert [(n["nmt"], n["drive"], n["angle_deg"]) for n in again["nodes"]] == \
        [(n["nmt"], n["drive"], n["angle_deg"]) for n in live["nodes"]]


def test_check_log_refuses(tmp_path: Path) -> None:
    """A replay refuses, in one line naming --log, a missing file, another format, no frames."""
    for path, why in ((tmp_path / "none.log", "no such file"), (tmp_path / "x.blf", "unsupported"),):
        with pytest.raises(ValueError, match=f"--log: .*{why}"):
            check_log(str(path))
    empty = tmp_path / "empty.log"
    empty.write_text("")
    with pytest.raises(ValueError, match="--log: no CAN frames"):
        check_log(str(empty))


def test_sampler_thins_the_oldest_frames_and_keeps_sdo() -> None:
    """Fed more than a sample may take, the sampler feeds the newest ``max_feed`` frames whole;
    of the older ones it drops the DEMANDs, keeps one SYNC and one FEEDBACK per plot step (hand
    count below) and every SDO frame, so an SDO transfer among them still shows."""
    state = ViewState("t")
    sampler = Sampler(state, Hub(), rate_hz=1e-6, max_feed=100)
    sampler._next_s = float("inf")  # no sample until asked
    tap = FrameTap(sampler)
    step = 2.0 ** -8  # [s] between cycles, exact in binary: 11 steps = 42.97 ms >= 40 ms
    assert 10 * step < SERIES_STEP_S <= 11 * step
    for k in range(1000):
        t = k * step
        tap.add(t, 0x080, bytes([k % 240 + 1]))
        tap.add(t, 0x181, bytes([0x37, 0x02, 0, 0, 0, 0, k % 240 + 1, 0]))
        tap.add(t, 0x201, bytes([0, 0, k % 240 + 1]))
        if k == 10:
            tap.add(t, 0x601, struct.pack("<BHB", 0x2F, 0x6060, 0) + bytes([1, 0, 0, 0]))
            tap.add(t, 0x581, struct.pack("<BHB", 0x60, 0x6060, 0) + bytes(4))
    sampler.step()
    # 3002 frames; the oldest 2902 are cycles 0..965 whole, the SDO pair, and the SYNC and
    # FEEDBACK of cycle 966. Fed of those: the SYNCs and FEEDBACKs of cycles 0, 11, ..., 957
    # (88 each; no MOVE waits for a SYNC), the 2 SDO frames; dropped: the rest.
    assert state.frames == 88 + 88 + 2 + 100
    assert state.dropped == 2902 - (88 + 88 + 2)
    assert len(state.snapshot()["sdo"]) == 1
def test_a_stream_that_falls_behind_skips_snapshots() -> None:
    """A browser that does not read: the hub's pushes never block, the snapshots its socket
    cannot take are skipped (counted), and what it does receive are whole events."""
    hub = Hub()
    ours, theirs = socket.socketpair()
    ours.setblocking(False)
    stream = Stream(ours)
    hub.add(stream)
    big = {"pad": "x" * 100_000}
    for k in range(200):
        hub.publish({"k": k, **big})
    assert stream.skipped > 0
    assert hub.data.startswith(b'{"k":199')
    theirs.setblocking(False)
    got = b""
    while True:
        try:
            chunk = theirs.recv(1 << 20)
        except BlockingIOError:
            break
        got += chunk
    events = got.split(b"\n\n")
    assert events[-1] == b"" or stream.pending  # cut only where the socket is still taking it
    for ev in events[:-1]:
        assert ev.startswith(b"data: {") and ev.endswith(b"}")
    ours.close()
    theirs.close()


def test_malformed_frame_is_counted() -> None:
    """A FEEDBACK one byte short is counted as malformed and shown, not fed as a state."""
    state = ViewState("t")
    state.feed(0.0, 0x181, bytes(7))
    snap = state.snapshot()
    assert snap["malformed"] == 1 and snap["nodes"] == []
    assert "malformed" in snap["events"][-1]
    with pytest.raises(DecodeError):
        from protocol import messages
        messages.decode(0x181, bytes(7))


# ----------------------------------------------------------------------------- the server
@pytest.fixture
def server() -> ViewServer:
    hub = Hub()
    hub.publish({"hello": 1})
    srv = ViewServer(hub).start()
    yield srv
    srv.stop()


def _request(srv: ViewServer, method: str, path: str, host: str | None = None
             ) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection(*srv.server_address[:2], timeout=10)
    headers = {} if host is None else {"Host": host}
    conn.request(method, path, headers=headers)
    resp = conn.getresponse()
    body = resp.read()
    conn.close()
    return resp.status, body


def test_server_binds_loopback_and_serves_its_files(server: ViewServer) -> None:
    """By default on 127.0.0.1; the page, its script and the newest snapshot are served."""
    assert server.server_address[0] == "127.0.0.1"
    status, body = _request(server, "GET", "/")
    assert status == 200 and b'<script src="/app.js"' in body
    assert _request(server, "GET", "/app.js")[0] == 200
    assert _request(server, "GET", "/state") == (200, b'{"hello":1}')


def test_server_refuses_what_is_not_its_own(server: ViewServer) -> None:
    """Unknown paths 404, other methods 405 (invented ones too), a foreign Host 421, and garbage
    bytes get a 4xx status or a closed connection: the server answers a proper request after."""
    assert _request(server, "GET", "/etc/passwd")[0] == 404
    assert _request(server, "GET", "/../../etc/passwd")[0] == 404
    for method in ("POST", "PUT", "DELETE", "FOO"):
        assert _request(server, method, "/")[0] == 405, method
    assert _request(server, "GET", "/", host="evil.example:80")[0] == 421
    garbage = [os.urandom(512), b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + bytes(64),
               b"GET / HTTP/1.1\r\nHost: " + b"x" * 70000 + b"\r\n\r\n", b"\r\n\r\n", b"GET\n"]
    for blob in garbage:
        with socket.create_connection(server.server_address[:2], timeout=10) as s:
            s.sendall(blob)
            s.shutdown(socket.SHUT_WR)
            answer = b""
            while chunk := s.recv(4096):
                answer += chunk
            assert answer == b"" or (answer.startswith(b"HTTP/1.")
                                     and answer[9:10] == b"4"), answer[:80]
    assert _request(server, "GET", "/state")[0] == 200


def test_server_pushes_events(server: ViewServer) -> None:
    """/events is a server-sent event stream carrying the newest snapshot."""
    conn = http.client.HTTPConnection(*server.server_address[:2], timeout=10)
    conn.request("GET", "/events")
    resp = conn.getresponse()
    assert resp.status == 200 and resp.getheader("Content-Type") == "text/event-stream"
    assert resp.fp.readline() == b'data: {"hello":1}\n'
    server.hub.publish({"hello": 2})
    assert resp.fp.readline() == b"\n"
    assert resp.fp.readline() == b'data: {"hello":2}\n'
    conn.close()


def test_cli_refuses_bad_view_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One-line errors: a missing log, --view with an external rig, a host that is no address.
    The CLI's own ``main`` in this process (``python -m hil`` is ``raise SystemExit(main())``):
    its exit status, returned or raised by the argument parser, and its whole stderr."""
    from hil.cli import main

    def run(*args: str) -> tuple[int, str]:
        try:
            code = main(list(args))
        except SystemExit as exc:  # the argument parser's usage errors
            code = exc.code if isinstance(exc.code, int) else 1
        return code, capsys.readouterr().err

    code, err = run("view", "--log", str(tmp_path / "none.log"))
    assert code == 1 and err.strip().splitlines() == [
        f"error: --log: no such file: {tmp_path / 'none.log'}"]
    code, err = run("run", "--view", "--external-rig", "--job", "movements")
    assert code == 2 and "argument --view: only with the rig in this process" in err
    code, err = run("view", "--log", "x.log", "--host", "example.org")
    assert code == 2 and "argument --host: must be an IP address" in err
    assert len(err.strip().splitlines()) == 1


def test_view_starts_and_stops() -> None:
    """A view starts, is marked done when the run finishes, and its threads end on close."""
    from hil.view.live import View
    view = View("t").start()
    view.finish()
    view.close()
    assert view.state.done
    assert not view.idle.is_alive()


def test_injections_ship_with_the_next_snapshot() -> None:
    """An injection and a clear given to the view (as ``LiveFaults`` listeners do, in the rig's
    thread) only queue; the next sample puts them in the snapshot the page gets, with their time,
    kind, parameters and window as given; of many, the newest ``INJECTION_ROWS`` stay, numbered."""
    import json

    from hil.live_faults import Injection
    from hil.view.live import View
    view = View("t")  # not started: no idle thread samples behind the test's back
    try:
        fault = {"kind": "resolver_offset", "nodes": [1], "offset_counts": 300, "until_s": 2}
        view.injected(Injection(12500, 0.5, "inject", fault, (0.5, 2.5)))
        view.injected(Injection(25000, 1.0, "clear"))
        assert view.state.snapshot()["injections"] == []  # queued: the rig did not wait
        view.sampler.step()
        expected = [
            {"n": 1, "t_s": 0.5, "tick": 12500, "command": "inject", "kind": "resolver_offset",
             "params": {"nodes": [1], "offset_counts": 300, "until_s": 2}, "window_s": [0.5, 2.5],
             "open_ended": False},
            {"n": 2, "t_s": 1.0, "tick": 25000, "command": "clear", "kind": None, "params": {},
             "window_s": None, "open_ended": False}]
        assert view.state.snapshot()["injections"] == expected
        assert json.loads(view.hub.data)["injections"] == expected  # what the page is sent
        for k in range(INJECTION_ROWS + 5):
            view.injected(Injection(30000 + k, 1.2, "inject", {"kind": "stall"}, (1.2, 1.3)))
        assert len(view.sampler.injections) == INJECTION_ROWS  # bounded while no sample comes
        view.sampler.step()
        listed = view.state.snapshot()["injections"]
        assert [e["n"] for e in listed] == list(range(8, 8 + INJECTION_ROWS))
        assert listed[-1]["open_ended"] is True and listed[-1]["params"] == {}
    finally:
        view.server.server_close()
