"""The master tries an SDO transfer again when it times out (a frame lost on the bus), never
after a server abort. The loss is made on the embedded bus model by its sender filter."""

from __future__ import annotations

import asyncio

import pytest

from hil.clock import LockstepClock
from hil.embedded_bus import MASTER, EmbeddedBus
from hil.rig import Rig
from master.master import Master
from protocol.dictionary import DEVICE_TYPE, Ix
from protocol.errors import SdoTimeoutError
from protocol.sdo import SdoAbortedError


def _setup(drop: int):  # type: ignore[no-untyped-def]
    """A rig and master; the master's first ``drop`` SDO requests to node 1 are lost."""
    bus = EmbeddedBus()
    rig = Rig(bus.axis_buses(), bus_model=bus)
    mst = Master(bus.master_bus, LockstepClock(rig), node_ids=rig.node_ids)
    lost = [0]

    def filt(node, tick, can_id, data):  # type: ignore[no-untyped-def]
        if node == MASTER and can_id == 0x601 and data[0] != 0x80 and lost[0] < drop:  # not aborts
            lost[0] += 1
            return []
        return [(0, can_id, data)]

    bus.sender_filter = filt
    return bus, mst, lost


def test_a_lost_request_is_sent_again() -> None:
    bus, mst, lost = _setup(drop=1)
    try:
        assert asyncio.run(mst.read(1, Ix.DEVICE_TYPE)) == DEVICE_TYPE  # the identity, from the EDS
        assert lost[0] == 1 and mst.sdo_retried == 1
    finally:
        bus.shutdown()


def test_two_lost_requests_end_in_a_timeout() -> None:
    bus, mst, lost = _setup(drop=2)
    try:
        with pytest.raises(SdoTimeoutError, match="no SDO response"):
            asyncio.run(mst.read(1, Ix.DEVICE_TYPE))
        assert lost[0] == 2 and mst.sdo_retried == 1
    finally:
        bus.shutdown()


def test_an_abort_is_not_retried() -> None:
    bus, mst, lost = _setup(drop=0)
    try:
        with pytest.raises(SdoAbortedError):
            asyncio.run(mst.write(1, Ix.DEVICE_TYPE, 0))  # read-only: the server aborts
        assert mst.sdo_retried == 0
    finally:
        bus.shutdown()
