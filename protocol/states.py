"""Node states, modes and NMT commands (SPEC.md, state machine)."""

from __future__ import annotations

import enum


class NmtCommand(enum.IntEnum):
    """NMT command specifiers (CiA 301 values)."""

    START = 0x01  #: -> OPERATIONAL
    STOP = 0x02  #: -> STOPPED (outputs off)
    ENTER_PREOP = 0x80  #: -> PRE_OPERATIONAL (outputs off)
    RESET_NODE = 0x81  #: full reset: clears faults and parameters, boots again
    RESET_COMM = 0x82  #: re-announce: boot-up heartbeat + IDENTITY, keeps parameters


class NodeState(enum.IntEnum):
    """Detailed axis state (HB_NodeState, FB_State)."""

    BOOT = 0
    PRE_OPERATIONAL = 1
    OPERATIONAL = 2
    STOPPED = 3
    STOPPING = 4  #: controlled stop after master-heartbeat loss, then FAULT
    FAULT = 5


#: CiA 301 heartbeat state byte for each detailed state.
HEARTBEAT_STATE: dict[NodeState, int] = {
    NodeState.BOOT: 0x00,
    NodeState.PRE_OPERATIONAL: 0x7F,
    NodeState.OPERATIONAL: 0x05,
    NodeState.STOPPED: 0x04,
    NodeState.STOPPING: 0x05,
    NodeState.FAULT: 0x04,
}


class AxisMode(enum.IntEnum):
    """Operating mode inside OPERATIONAL (MD_Mode, FB_Mode)."""

    IDLE = 0  #: phases at 0 V
    VOLTAGE = 1  #: cyclic DEMAND from the master (model-based control in the master)
    POSITION = 2  #: axis-local IJ controller (Eq 5-4) following MOVE cycloids (Eq 5-3)
    CALIBRATE = 3  #: RotOffset commissioning (appendix B)


#: Allowed transitions of the node state machine: (from, to) -> what causes it.
#: Numbers in comments are the transition numbers used in SPEC.md.
TRANSITIONS: dict[tuple[NodeState, NodeState], str] = {
    (NodeState.BOOT, NodeState.PRE_OPERATIONAL): "boot complete",  # T1
    (NodeState.PRE_OPERATIONAL, NodeState.OPERATIONAL): "NMT START",  # T2
    (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL): "NMT ENTER_PREOP",  # T3
    (NodeState.PRE_OPERATIONAL, NodeState.STOPPED): "NMT STOP",  # T4
    (NodeState.OPERATIONAL, NodeState.STOPPED): "NMT STOP",  # T5
    (NodeState.STOPPED, NodeState.PRE_OPERATIONAL): "NMT ENTER_PREOP",  # T6
    (NodeState.STOPPED, NodeState.OPERATIONAL): "NMT START",  # T7
    (NodeState.OPERATIONAL, NodeState.STOPPING): "master heartbeat lost",  # T8
    (NodeState.STOPPING, NodeState.FAULT): "controlled stop finished, or a fault",  # T9
    (NodeState.PRE_OPERATIONAL, NodeState.FAULT): "fault",  # T10
    (NodeState.OPERATIONAL, NodeState.FAULT): "fault",  # T11
    (NodeState.STOPPED, NodeState.FAULT): "fault",  # T12
    (NodeState.FAULT, NodeState.PRE_OPERATIONAL): "MODE with fault reset, cause cleared",  # T13
}


def outputs_enabled(state: NodeState) -> bool:
    """Whether the power stage may drive the phases in this state."""
    return state in (NodeState.OPERATIONAL, NodeState.STOPPING)
