"""Safety: watchdog, Dangerflag, external shutdown, limits, heartbeat-loss stop, fault latching."""

from __future__ import annotations

from axis_fw import defaults
from axis_fw.board import WATCHDOG_TICKS
from axis_fw.firmware import AxisFirmware
from protocol import messages as m
from protocol.faults import FaultCode
from protocol.states import AxisMode, NmtCommand, NodeState
from protocol.timing import TICK_HZ
from tests.helpers import FixedRdc, make_operational, master_heartbeat, of_type, received, send


def _emcy_faults(dut: AxisFirmware) -> list[int]:
    return [e.fault for e in of_type(received(dut), m.Emcy)]


def test_watchdog_trips_when_the_task_table_stops(dut: AxisFirmware) -> None:
    """A stalled task table stops kicking the watchdog; the hardware forces 0 V, the firmware
    latches WATCHDOG and reports it when it runs again."""
    make_operational(dut, AxisMode.VOLTAGE)
    received(dut)
    dut.inject_stall(WATCHDOG_TICKS - 2)
    dut.step(WATCHDOG_TICKS)
    assert not dut.board.watchdog_tripped  # a short hiccup is tolerated
    dut.inject_stall(WATCHDOG_TICKS + 10)
    dut.step(WATCHDOG_TICKS + 5)
    assert dut.board.watchdog_tripped
    assert dut.board.duties() == (0.5, 0.5, 0.5)  # all phases at 0 V
    dut.step(40)
    assert dut.state == NodeState.FAULT and dut.fault == FaultCode.WATCHDOG
    assert FaultCode.WATCHDOG in _emcy_faults(dut)


def test_fault_latches_until_explicit_reset(dut: AxisFirmware) -> None:
    make_operational(dut)
    dut.board.external_shutdown = True
    dut.step(2)
    assert dut.state == NodeState.FAULT and dut.fault == FaultCode.EXTERNAL_SHUTDOWN
    dut.board.external_shutdown = False
    send(dut, m.Nmt(int(NmtCommand.START), 0))
    send(dut, m.Mode(1, int(AxisMode.VOLTAGE)))
    dut.step(64)
    assert dut.state == NodeState.FAULT  # NMT START and plain MODE do not clear a fault
    send(dut, m.Mode(1, int(AxisMode.IDLE), fault_reset=True))
    dut.step(32)
    assert dut.state == NodeState.PRE_OPERATIONAL and dut.fault == FaultCode.NONE
    assert 0 in _emcy_faults(dut)  # EMCY "error reset"


def test_reset_refused_while_shutdown_request_stands(dut: AxisFirmware) -> None:
    make_operational(dut)
    dut.board.external_shutdown = True
    dut.step(2)
    send(dut, m.Mode(1, int(AxisMode.IDLE), fault_reset=True))
    dut.step(32)
    assert dut.state == NodeState.FAULT


def _voltage_demand(dut: AxisFirmware, u: int) -> None:
    send(dut, m.Sync(0, 10000))
    send(dut, m.Demand(1, 0, u))
    dut.step(32)


def test_demand_limit(dut: AxisFirmware) -> None:
    make_operational(dut, AxisMode.VOLTAGE)
    _voltage_demand(dut, 30000)
    assert dut.demand_applied == defaults.DEMAND_LIMIT and dut.demand_clipped
    _voltage_demand(dut, -1000)
    assert dut.demand_applied == -1000 and not dut.demand_clipped


def test_position_limit_stops_outward_demand(dut: AxisFirmware, rdc: FixedRdc) -> None:
    make_operational(dut, AxisMode.VOLTAGE)
    rdc.value = defaults.POSITION_MAX + 100
    dut.step(32)
    _voltage_demand(dut, 5000)
    assert dut.demand_applied == 0 and dut.limit_active
    _voltage_demand(dut, -5000)  # back inwards is allowed
    assert dut.demand_applied == -5000 and not dut.limit_active


def test_dangerflag_far_beyond_the_limit_shuts_down(dut: AxisFirmware, rdc: FixedRdc) -> None:
    make_operational(dut, AxisMode.VOLTAGE)
    received(dut)
    for p in range(0, defaults.POSITION_MAX + defaults.DANGER_MARGIN + 200, 2000):
        rdc.value = p
        dut.step(16)
    rdc.value = defaults.POSITION_MAX + defaults.DANGER_MARGIN + 200
    dut.step(64)
    assert dut.state == NodeState.FAULT and dut.fault == FaultCode.DANGERFLAG
    assert FaultCode.DANGERFLAG in _emcy_faults(dut)


def test_heartbeat_loss_forces_a_controlled_stop(dut: AxisFirmware) -> None:
    """No master heartbeat for the consumer timeout: hold position (STOPPING), EMCY, then FAULT."""
    make_operational(dut, AxisMode.VOLTAGE)
    master_heartbeat(dut)
    dut.step(int(0.4 * TICK_HZ))
    assert dut.state == NodeState.OPERATIONAL
    master_heartbeat(dut)
    dut.step(int(0.45 * TICK_HZ))
    assert dut.state == NodeState.OPERATIONAL  # heartbeats keep it alive
    received(dut)
    dut.step(int(0.1 * TICK_HZ))
    assert dut.state == NodeState.STOPPING and dut.mode == AxisMode.POSITION
    assert FaultCode.HEARTBEAT_LOST in _emcy_faults(dut)
    dut.step(defaults.STOP_HOLD_TICKS + 32)
    assert dut.state == NodeState.FAULT and dut.fault == FaultCode.HEARTBEAT_LOST


def test_demand_timeout(dut: AxisFirmware) -> None:
    make_operational(dut, AxisMode.VOLTAGE)
    for c in range(3):
        send(dut, m.Sync(c, 10000))
        send(dut, m.Demand(1, c, 0))
        dut.step(240)
    for c in range(3, 8):
        send(dut, m.Sync(c, 10000))
        dut.step(240)
    assert dut.state == NodeState.FAULT and dut.fault == FaultCode.DEMAND_TIMEOUT


def test_outputs_off_outside_operational(dut: AxisFirmware) -> None:
    assert dut.state == NodeState.PRE_OPERATIONAL
    dut.step(64)
    assert dut.board.duties() is None
    make_operational(dut)
    dut.step(32)
    assert dut.board.duties() == (0.5, 0.5, 0.5)
