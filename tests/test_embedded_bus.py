"""The embedded bus (hil.embedded_bus): a `hil run`-like session's CAN log is the wire.

No two frames overlap (each frame's start, its end-of-frame timestamp minus its stuffed duration,
is at or after the previous frame's end plus the intermission), the timestamps are the model's bit
times, and the logs are byte-identical run to run.
"""

from __future__ import annotations

from pathlib import Path

import can

from hil.canbus.bits import IFS_BITS, frame_bits
from hil.session import SessionConfig, run_session
from master.master import Master
from protocol.timing import BITRATE
from tests.test_end_to_end import short_job


def _session_log(path: Path, seed: int = 3) -> list[can.Message]:
    run_session(SessionConfig(seed=seed, log_path=str(path)), short_job)
    return list(can.LogReader(str(path)))


def test_no_two_frames_overlap_and_stamps_are_bit_times(tmp_path: Path) -> None:
    frames = _session_log(tmp_path / "a.log")
    assert len(frames) > 300
    prev_end = None
    for f in frames:
        end = f.timestamp * BITRATE
        assert abs(end - round(end)) < 1e-3  # an end-of-frame instant on the bit grid
        end_bits = round(end)
        start = end_bits - frame_bits(f.arbitration_id, bytes(f.data))
        if prev_end is not None:
            assert start >= prev_end + IFS_BITS, f"frame 0x{f.arbitration_id:03X} overlaps the one before"
        prev_end = end_bits


def test_logs_byte_identical_run_to_run(tmp_path: Path) -> None:
    _session_log(tmp_path / "a.log")
    _session_log(tmp_path / "b.log")
    assert (tmp_path / "a.log").read_bytes() == (tmp_path / "b.log").read_bytes()


def test_feedback_arrives_one_frame_time_after_it_was_sent(tmp_path: Path) -> None:
    """SYNC -> FEEDBACK in the log: the two FEEDBACKs queue behind each other (arbitration by id),
    and both are in within the master's 1 ms window."""
    frames = _session_log(tmp_path / "a.log")
    syncs = [i for i, f in enumerate(frames) if f.arbitration_id == 0x080]
    assert len(syncs) >= 40
    for i in syncs[-30:]:
        t0 = frames[i].timestamp
        after = [f for f in frames[i + 1:i + 8] if f.arbitration_id in (0x181, 0x182)]
        assert [f.arbitration_id for f in after] == [0x181, 0x182]  # lower id wins
        assert all(0 < f.timestamp - t0 < 1e-3 for f in after)


def test_the_master_bus_is_the_model() -> None:
    async def job(mst: Master, rig: object) -> str:
        return type(mst.bus).__name__

    assert run_session(SessionConfig(), job) == "ModelBus"


def test_remote_and_extended_frames_cross_the_wire_but_not_the_filters(tmp_path: Path) -> None:
    """Outside the contract (SPEC.md): on the bus and in the log, filtered before the firmware."""
    async def job(mst: Master, rig: object) -> int:
        mst.bus.send(can.Message(arbitration_id=0x1ABCDE, data=b"\x01", is_extended_id=True))
        mst.bus.send(can.Message(arbitration_id=0x201, is_remote_frame=True, dlc=3, is_extended_id=False))
        await mst.sleep(0.01)
        return rig.frames_ignored  # type: ignore[attr-defined,no-any-return]

    path = tmp_path / "x.log"
    assert run_session(SessionConfig(log_path=str(path)), job) == 2
    frames = list(can.LogReader(str(path)))
    assert any(f.is_extended_id and f.arbitration_id == 0x1ABCDE for f in frames)
    assert any(f.is_remote_frame and f.arbitration_id == 0x201 for f in frames)


def test_model_bus_filters_as_python_can() -> None:
    """``ModelBus.recv`` passes what python-can's ``VirtualBus`` passes under the same filters
    (``BusABC.set_filters``: id and mask, the optional ``extended`` key; no filters: all), in
    order: the same frames sent on a ``virtual`` channel and delivered to the model's inbox."""
    from hil.buses import fresh_virtual_channel
    from hil.embedded_bus import MASTER, EmbeddedBus

    frames = [can.Message(arbitration_id=i, data=b"\x01", is_extended_id=ext)
              for i, ext in ((0x181, False), (0x182, False), (0x281, False), (0x701, False),
                             (0x181, True), (0x1ABCDE, True), (0x080, False))]
    cases = [None, [{"can_id": 0x181, "can_mask": 0x7FF}],
             [{"can_id": 0x180, "can_mask": 0x780}, {"can_id": 0x700, "can_mask": 0x700}],
             [{"can_id": 0x181, "can_mask": 0x7FF, "extended": True}],
             [{"can_id": 0x080, "can_mask": 0x7FF, "extended": False}], []]
    for filters in cases:
        channel = fresh_virtual_channel()
        tx = can.Bus(interface="virtual", channel=channel)
        rx = can.Bus(interface="virtual", channel=channel, can_filters=filters)
        hub = EmbeddedBus()
        model = hub.endpoints[MASTER]
        model.set_filters(filters)
        try:
            for f in frames:
                tx.send(f)
                model.inbox.append(f)
            want = []
            for _ in frames:  # recv(0) takes one frame from the queue: returns it if it passes
                if (msg := rx.recv(0.0)) is not None:
                    want.append((msg.arbitration_id, msg.is_extended_id))
            got = []
            while (msg := model.recv(0.0)) is not None:
                got.append((msg.arbitration_id, msg.is_extended_id))
        finally:
            tx.shutdown()
            rx.shutdown()
            for bus in hub.endpoints.values():
                bus.shutdown()
        assert got == want, filters
        assert len(want) < len(frames) or not filters
