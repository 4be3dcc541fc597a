"""SPEC.md, modes of operation: in profile position, |0x607A reference - position| beyond 0x6065
for longer than 0x6066 ms faults with FOLLOWING_ERROR. The check runs once a cycle (slice 14 of
``schedule.SLICE_TABLE``), so the fault comes at the first check at which the excess has lasted
strictly longer than 0x6066 ms: a hand count in ticks of 1/24000 s, 16 to a cycle."""

from __future__ import annotations

import pytest

from axis_fw.firmware import AxisFirmware
from protocol.dictionary import Ix
from protocol.faults import FaultCode
from tests.test_quiet_run import _firmware, _profile


def _excess_ticks_at_fault(timeout_ms: int) -> int:
    """Ticks from the first check that saw the excess to the fault (the arm held still while the
    cycloid runs away: the error grows past a 50-count window at once)."""
    fw: AxisFirmware = _firmware(_profile(30000.0, 60000.0, 0.2, 2000, window=50,
                                          timeout_ms=timeout_ms), [])
    fw.board.rdc = lambda: 30000
    assert fw.store.get(Ix.FOLLOWING_TIMEOUT) == timeout_ms
    since = -1
    for _ in range(24 * (timeout_ms + 5)):
        fw.tick()
        if since < 0 and fw._following_since >= 0:
            since = fw._following_since
        if fw.fault is FaultCode.FOLLOWING_ERROR:
            return fw.now - since
    raise AssertionError("no following-error fault")


@pytest.mark.parametrize("timeout_ms,ticks", [
    (10, 256),  # 10 ms = 240 ticks = 15 cycles exactly: not longer at 240, so the next check
    (11, 272),  # 264 ticks = 16.5 cycles: the first check past it, at 17 cycles
    (1, 32),    # 24 ticks: 2 cycles
])
def test_following_error_faults_once_the_excess_outlasts_0x6066_ms(timeout_ms: int,
                                                                   ticks: int) -> None:
    """The fault after exactly the hand-counted ticks: 0x6066 is in ms (not ticks), and "longer
    than" is strict (an excess of exactly 0x6066 ms does not fault yet)."""
    assert _excess_ticks_at_fault(timeout_ms) == ticks
