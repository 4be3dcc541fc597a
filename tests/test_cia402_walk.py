"""Every (state, event) pair of the CiA 402 drive against the one transition table.

The firmware is put in each state through the wire (NMT, SDO, CONTROL RPDO, the board's shutdown
input, the master-heartbeat timeout), given each event, and its statusword is decoded with
python-canopen's CiA 402 masks. Where python-canopen's own transition table names a controlword
for a transition, the command we sent must be that controlword's: an independent check of the
table's content, not only of its use.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import pytest
from canopen.profiles.p402 import State402

from axis_fw.drive import Drive
from axis_fw.firmware import AxisFirmware
from protocol.cia402 import TRANSITIONS, DriveState, Event, command_of
from protocol.timing import TICK_HZ
from tests.helpers import FixedRdc, control, master_heartbeat, nmt, sdo_write, statusword

MS = TICK_HZ // 1000
S, E = DriveState, Event
NAMES = {
    S.NOT_READY_TO_SWITCH_ON: "NOT READY TO SWITCH ON", S.SWITCH_ON_DISABLED: "SWITCH ON DISABLED",
    S.READY_TO_SWITCH_ON: "READY TO SWITCH ON", S.SWITCHED_ON: "SWITCHED ON",
    S.OPERATION_ENABLED: "OPERATION ENABLED", S.QUICK_STOP_ACTIVE: "QUICK STOP ACTIVE",
    S.FAULT_REACTION_ACTIVE: "FAULT REACTION ACTIVE", S.FAULT: "FAULT",
}
#: The controlword each command is sent as (CiA 402 device control commands).
CONTROLWORD = {E.SHUTDOWN: 0x06, E.SWITCH_ON: 0x07, E.ENABLE_OPERATION: 0x0F,
               E.DISABLE_VOLTAGE: 0x00, E.QUICK_STOP: 0x02, E.FAULT_RESET: 0x80}


def observed(dut: AxisFirmware) -> str:
    sw = statusword(dut)
    return next(n for n, (mask, bits) in State402.SW_MASK.items() if sw & mask == bits)


def fresh() -> AxisFirmware:
    board_rdc = FixedRdc(0)
    dut = AxisFirmware(1)
    dut.board.rdc = board_rdc
    nmt(dut, 0x01)
    assert sdo_write(dut, 0x2000, 0, struct.pack("<H", 0)) == 0  # calibrated: holds are possible
    # quick stop option 2: the quick stop ends by itself (T12) at standstill, as the table says
    assert sdo_write(dut, 0x605A, 0, struct.pack("<h", 2)) == 0
    return dut


def to_state(state: DriveState) -> AxisFirmware:
    """A firmware in ``state``, reached through the wire only."""
    dut = fresh()
    path = {S.SWITCH_ON_DISABLED: [], S.READY_TO_SWITCH_ON: [0x06], S.SWITCHED_ON: [0x06, 0x07],
            S.OPERATION_ENABLED: [0x06, 0x07, 0x0F], S.QUICK_STOP_ACTIVE: [0x06, 0x07, 0x0F, 0x02],
            S.FAULT_REACTION_ACTIVE: [0x06, 0x07, 0x0F], S.FAULT: [0x06, 0x07, 0x0F]}[state]
    for cw in path:
        control(dut, cw)
    if state is S.FAULT_REACTION_ACTIVE:  # the controlled stop after master-heartbeat loss
        master_heartbeat(dut)
        dut.step(520 * MS)
    elif state is S.FAULT:
        dut.board.external_shutdown = True
        dut.step(32)
        dut.board.external_shutdown = False
    assert observed(dut) == NAMES[state]
    return dut


def internal(event: Event) -> Callable[[AxisFirmware], None] | None:
    """How an internal event is caused from outside."""
    def fault(dut: AxisFirmware) -> None:
        dut.board.external_shutdown = True
        dut.step(32)
        dut.board.external_shutdown = False

    def hold_expires(dut: AxisFirmware) -> None:
        dut.step(520 * MS)

    return {E.FAULT: fault, E.QUICK_STOP_DONE: hold_expires, E.REACTION_DONE: hold_expires}.get(event)


REACHABLE = [s for s in S if s is not S.NOT_READY_TO_SWITCH_ON]


@pytest.mark.parametrize("state", REACHABLE, ids=[NAMES[s] for s in REACHABLE])
@pytest.mark.parametrize("event", [e for e in E if e is not E.INIT_DONE], ids=lambda e: e.name)
def test_every_state_event_pair_follows_the_table(state: DriveState, event: Event) -> None:
    """The state after (state, event) is the table's, or unchanged where the table has no entry."""
    dut = to_state(state)
    if event in CONTROLWORD:
        if event is E.FAULT_RESET:
            control(dut, 0x00)  # bit 7 low first: the reset is its rising edge
        before = observed(dut)
        if event is not E.FAULT_RESET:
            assert before == NAMES[state]
        control(dut, CONTROLWORD[event])
    else:
        cause = internal(event)
        assert cause is not None
        if event in (E.QUICK_STOP_DONE, E.REACTION_DONE):
            # only meaningful while a hold runs; elsewhere, time passing changes nothing else,
            # except that a drive enabled without heartbeats would lose its master: feed it
            for _ in range(6):
                master_heartbeat(dut)
                dut.step(90 * MS)
        else:
            cause(dut)
    hit = TRANSITIONS.get((state, event))
    want = hit[0] if hit is not None else state
    if event is E.FAULT_RESET and state is not S.FAULT:
        # the low controlword sent first is "disable voltage": its own transition applies
        first = TRANSITIONS.get((state, E.DISABLE_VOLTAGE))
        want = first[0] if first is not None else state
    if state is S.FAULT_REACTION_ACTIVE and event in CONTROLWORD:
        want = S.FAULT_REACTION_ACTIVE  # the reaction is not interrupted by commands
    got = observed(dut)
    if state is S.OPERATION_ENABLED and want is not state and got == NAMES[state]:
        # T5, T8, T9 with option code 1 (0x605B, 0x605C) brake to standstill first: the axis is
        # still, so five standstill windows (50 ms) and the transition follows
        assert dut.stop is not None
        dut.step(80 * MS)
        got = observed(dut)
    if want in (S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE) and got != NAMES[want]:
        # a reaction that needs no hold (an uncontrolled fault, option code 0) or a hold that was
        # already running completes through the table's own "done" transition
        want = TRANSITIONS[(want, E.QUICK_STOP_DONE if want is S.QUICK_STOP_ACTIVE
                            else E.REACTION_DONE)][0]
        if got != NAMES[want]:
            dut.step(520 * MS)
            got = observed(dut)
    assert got == NAMES[want]


def test_table_agrees_with_python_canopen() -> None:
    """Every transition python-canopen knows a controlword for is in our table with that command,
    and every command transition of ours that python-canopen lists uses its controlword."""
    for (frm, to), cw in State402.TRANSITIONTABLE.items():
        if frm in ("START", "NOT READY TO SWITCH ON", "FAULT REACTION ACTIVE"):
            continue  # automatic transitions
        ours = [(s, e) for (s, e), (t, _) in TRANSITIONS.items()
                if NAMES[s] == frm and NAMES[t] == to and e in CONTROLWORD]
        if (frm, to) == ("QUICK STOP ACTIVE", "OPERATION ENABLED"):
            assert not ours  # T16 deliberately not offered (SPEC.md)
            continue
        assert ours, (frm, to)
        assert any(command_of(cw, 0x00) is e for _, e in ours), (frm, to, hex(cw))


def test_power_up_passes_through_not_ready_to_switch_on() -> None:
    """T1: the drive starts in NOT READY TO SWITCH ON and is in SWITCH ON DISABLED after init."""
    d = Drive()
    assert d.state is S.NOT_READY_TO_SWITCH_ON
    assert d.event(E.INIT_DONE) == "T1" and d.state is S.SWITCH_ON_DISABLED
    dut = AxisFirmware(1)
    assert observed(dut) == "SWITCH ON DISABLED"


def test_switching_on_needs_nmt_operational() -> None:
    """In PRE-OPERATIONAL the drive may be shut down but not switched on (SDO controlword): a
    switching-on command is answered 0x08000022, not acknowledged and ignored (issue 15 item 7)."""
    dut = AxisFirmware(1)
    dut.board.rdc = FixedRdc(0)
    assert sdo_write(dut, 0x6040, 0, struct.pack("<H", 0x06)) == 0
    for cw in (0x07, 0x0F):
        assert sdo_write(dut, 0x6040, 0, struct.pack("<H", cw)) == 0x0800_0022
    assert observed(dut) == "READY TO SWITCH ON"


def test_fault_reset_needs_rising_edge() -> None:
    """CiA 402: a fault reset is the 0->1 edge of controlword bit 7, not its level. A drive
    reset with 0x80 that faults again while 0x80 stands (sent again, as a master repeating its
    controlword would) stays in FAULT; only 0x00 then 0x80 resets it."""
    dut = to_state(S.FAULT)
    control(dut, 0x00)
    control(dut, 0x80)
    assert observed(dut) == NAMES[S.SWITCH_ON_DISABLED]
    internal(E.FAULT)(dut)  # type: ignore[misc]
    assert observed(dut) == NAMES[S.FAULT]
    control(dut, 0x80)  # bit 7 still high: no edge
    dut.step(32)
    assert observed(dut) == NAMES[S.FAULT]
    assert command_of(0x80, 0x80) is None and command_of(0x80, 0x00) is E.FAULT_RESET
    control(dut, 0x00)
    control(dut, 0x80)
    assert observed(dut) == NAMES[S.SWITCH_ON_DISABLED]
