"""``hil.serve`` on a busy machine: a rig thread starved for a second lets its clock slip instead of
racing through the missed second, so the heartbeats of the tool facing it keep their spacing in
virtual time and the axes' heartbeat consumer (0x1016, 500 ms) does not expire on the load."""

from __future__ import annotations

import struct
import time

import can

import hil
from hil.buses import fresh_virtual_channel
from hil.serve import slip_ticks
from protocol.faults import FAULT_TABLE, FaultCode

WAIT_S = 30.0


def test_a_starved_rig_slips_and_keeps_the_heartbeat() -> None:
    """The rig's thread blocked 1.2 s (served.call sleeping in it): an overrun is counted, the
    virtual clock ends about that far behind the wall, and no axis reports the master's
    heartbeat lost (EMCY), although it watches it with 0.5 s."""
    channel = fresh_virtual_channel()
    lost = struct.pack("<H", FAULT_TABLE[FaultCode.HEARTBEAT_LOST][0])
    with hil.serve("virtual", channel) as served:
        bus = can.Bus(interface="virtual", channel=channel)
        try:
            hb = bus.send_periodic(can.Message(arbitration_id=0x77F, data=b"\x05",
                                               is_extended_id=False), 0.1)
            deadline = time.monotonic() + WAIT_S
            while served.time_s < 0.5:
                assert time.monotonic() < deadline
                time.sleep(0.01)
            while bus.recv(0) is not None:
                pass
            t_wall, t_virtual = time.monotonic(), served.time_s
            served.call(lambda rig: time.sleep(1.2))
            time.sleep(1.0)
            behind = (time.monotonic() - t_wall) - (served.time_s - t_virtual)
            emcys = []
            while (m := bus.recv(0)) is not None:
                if 0x81 <= m.arbitration_id <= 0x82:
                    emcys.append(bytes(m.data))
            hb.stop()
        finally:
            bus.shutdown()
    assert served.overruns >= 1
    assert behind > 0.8  # slipped, not caught up
    assert not [d for d in emcys if d[:2] == lost], emcys


def test_slip_is_the_lag_beyond_the_limit() -> None:
    """Behind by 1 s with a 50 ms limit (24000 vs 1200 ticks): the clock slips 22800 ticks and
    ends 50 ms behind; within the limit it does not slip."""
    assert slip_ticks(1000, 1000 + 24000, 1200) == 22800
    assert slip_ticks(1000, 1000 + 1200, 1200) == 0
    assert slip_ticks(1000, 900, 1200) == 0


def test_serve_warms_the_robots_kernels_up_before_it_answers(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``hil.serve`` runs the throw-away warm-up rig for the robot it serves before it returns
    (``hil.serve.warm_up``), so that the served rig's first step does not stand at virtual time 0
    while the kernels load: the warm-up's record holds the robot's key once serve() has returned,
    from an empty record (not a timing: the README example's upload, which this guards, passes or
    times out depending on how fast the machine loads the kernels)."""
    import sys

    served_module = sys.modules["hil.serve"]
    monkeypatch.setattr(served_module, "_warmed", set())
    with hil.serve("virtual", fresh_virtual_channel(), realtime=False):
        assert served_module._warmed == {(repr(None), (1, 2))}
