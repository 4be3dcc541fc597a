"""CiA 402 device control: the drive state machine as one table, the controlword and the statusword.

The firmware's drive state machine is driven by :data:`TRANSITIONS` and nothing else; a test walks
every (state, event) pair against it. Transition numbers are CiA 402's (Figure "state machine").

Deviations, each deliberate and stated in SPEC.md:

* T16 (quick stop active -> operation enabled) is not offered: the quick stop option codes this
  drive supports (0 and 2) end in switch on disabled.
* Switching on (T3, T3+T4, T4) needs NMT OPERATIONAL; any NMT command that leaves OPERATIONAL is a
  quick stop for the drive.
"""

from __future__ import annotations

import enum


class DriveState(enum.IntEnum):
    NOT_READY_TO_SWITCH_ON = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


class Event(enum.IntEnum):
    """Controlword commands (decoded by :func:`command_of`) and internal events."""

    SHUTDOWN = 1  #: controlword xxxx x110
    SWITCH_ON = 2  #: controlword xxxx 0111 (also "disable operation" from OPERATION ENABLED)
    ENABLE_OPERATION = 3  #: controlword xxxx 1111
    DISABLE_VOLTAGE = 4  #: controlword xxxx xx0x
    QUICK_STOP = 5  #: controlword xxxx x01x
    FAULT_RESET = 6  #: controlword bit 7, rising edge
    INIT_DONE = 7  #: internal: initialisation finished
    FAULT = 8  #: internal: a fault was detected
    REACTION_DONE = 9  #: internal: the fault reaction has finished
    QUICK_STOP_DONE = 10  #: internal: the quick stop has finished


S, E = DriveState, Event

#: (state, event) -> (next state, CiA 402 transition). Pairs not listed leave the state unchanged.
TRANSITIONS: dict[tuple[DriveState, Event], tuple[DriveState, str]] = {
    (S.NOT_READY_TO_SWITCH_ON, E.INIT_DONE): (S.SWITCH_ON_DISABLED, "T1"),
    (S.SWITCH_ON_DISABLED, E.SHUTDOWN): (S.READY_TO_SWITCH_ON, "T2"),
    (S.READY_TO_SWITCH_ON, E.SWITCH_ON): (S.SWITCHED_ON, "T3"),
    (S.READY_TO_SWITCH_ON, E.ENABLE_OPERATION): (S.OPERATION_ENABLED, "T3+T4"),
    (S.SWITCHED_ON, E.ENABLE_OPERATION): (S.OPERATION_ENABLED, "T4"),
    (S.OPERATION_ENABLED, E.SWITCH_ON): (S.SWITCHED_ON, "T5"),
    (S.SWITCHED_ON, E.SHUTDOWN): (S.READY_TO_SWITCH_ON, "T6"),
    (S.READY_TO_SWITCH_ON, E.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, "T7"),
    (S.READY_TO_SWITCH_ON, E.QUICK_STOP): (S.SWITCH_ON_DISABLED, "T7"),
    (S.OPERATION_ENABLED, E.SHUTDOWN): (S.READY_TO_SWITCH_ON, "T8"),
    (S.OPERATION_ENABLED, E.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, "T9"),
    (S.SWITCHED_ON, E.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, "T10"),
    (S.SWITCHED_ON, E.QUICK_STOP): (S.SWITCH_ON_DISABLED, "T10"),
    (S.OPERATION_ENABLED, E.QUICK_STOP): (S.QUICK_STOP_ACTIVE, "T11"),
    (S.QUICK_STOP_ACTIVE, E.QUICK_STOP_DONE): (S.SWITCH_ON_DISABLED, "T12"),
    (S.QUICK_STOP_ACTIVE, E.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, "T12"),
    **{(s, E.FAULT): (S.FAULT_REACTION_ACTIVE, "T13")
       for s in S if s not in (S.FAULT_REACTION_ACTIVE, S.FAULT)},
    (S.FAULT_REACTION_ACTIVE, E.REACTION_DONE): (S.FAULT, "T14"),
    (S.FAULT, E.FAULT_RESET): (S.SWITCH_ON_DISABLED, "T15"),
}

#: Transitions that switch the power stage on: refused unless NMT is OPERATIONAL.
SWITCHING_ON: frozenset[str] = frozenset({"T3", "T3+T4", "T4"})

#: Statusword bits 0..6 of each state (CiA 402: ready to switch on, switched on, operation enabled,
#: fault, voltage enabled, quick stop (1 = not active), switch on disabled).
STATE_BITS: dict[DriveState, int] = {
    S.NOT_READY_TO_SWITCH_ON: 0x00,
    S.SWITCH_ON_DISABLED: 0x40,
    S.READY_TO_SWITCH_ON: 0x21,
    S.SWITCHED_ON: 0x23,
    S.OPERATION_ENABLED: 0x37,
    S.QUICK_STOP_ACTIVE: 0x17,
    S.FAULT_REACTION_ACTIVE: 0x1F,
    S.FAULT: 0x08,
}


class Status:
    """Statusword bits beyond the state bits."""

    WARNING = 1 << 7
    CALIBRATED = 1 << 8  #: manufacturer: RotOffset known
    REMOTE = 1 << 9  #: the controlword is processed (always set)
    TARGET_REACHED = 1 << 10  #: profile position: the cycloid has ended
    INTERNAL_LIMIT = 1 << 11  #: demand clipped or a soft position limit active
    MODE_BIT12 = 1 << 12  #: pp: set-point acknowledge; -1: demand followed; -2: commissioning done
    MODE_BIT13 = 1 << 13  #: pp: following error; -2: commissioning failed


class Mode(enum.IntEnum):
    """Modes of operation (0x6060 / 0x6061)."""

    NO_MODE = 0  #: power stage on at 0 V
    PROFILE_POSITION = 1  #: the axis-local IJ controller (Eq 5-4) on its own cycloid (Eq 5-3)
    CYCLIC_VOLTAGE = -1  #: manufacturer: the master's voltage demand, once per SYNC (FDC)
    COMMISSIONING = -2  #: manufacturer: RotOffset commissioning (appendix B)
    HOMING = 6  #: generic profile: homing (0x6098 methods)
    CYCLIC_SYNC_POSITION = 8  #: generic profile: csp, 0x607A taken at each SYNC
    CYCLIC_SYNC_TORQUE = 10  #: generic profile: cst, 0x6071 taken at each SYNC


#: Modes that move the arm under closed-loop commutation and therefore need a known RotOffset.
NEEDS_CALIBRATION: frozenset[Mode] = frozenset({Mode.PROFILE_POSITION, Mode.CYCLIC_VOLTAGE})


class PowerStage(enum.Enum):
    OFF = "off"  #: phases floating
    DRIVE = "drive"  #: phases driven by the demand
    BRAKE = "brake"  #: all three phases at the same duty (0 V): dynamic braking


def power_stage(state: DriveState) -> PowerStage:
    """What the power stage does in each state (the single definition the firmware uses)."""
    if state in (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE, S.FAULT_REACTION_ACTIVE):
        return PowerStage.DRIVE
    if state is S.FAULT:
        return PowerStage.BRAKE
    return PowerStage.OFF


def command_of(controlword: int, previous: int) -> Event | None:
    """Decode a controlword (CiA 402 device control commands). ``previous`` gives the bit 7 edge."""
    if controlword & 0x80:
        return E.FAULT_RESET if not previous & 0x80 else None
    if controlword & 0x02 == 0:
        return E.DISABLE_VOLTAGE
    if controlword & 0x04 == 0:
        return E.QUICK_STOP
    if controlword & 0x01 == 0:
        return E.SHUTDOWN
    return E.ENABLE_OPERATION if controlword & 0x08 else E.SWITCH_ON


def state_of(statusword: int) -> DriveState | None:
    """The state a statusword shows (the masks of CiA 402)."""
    for state, bits in STATE_BITS.items():
        mask = 0x4F if state in (S.NOT_READY_TO_SWITCH_ON, S.SWITCH_ON_DISABLED, S.FAULT,
                                 S.FAULT_REACTION_ACTIVE) else 0x6F
        if statusword & mask == bits & mask:
            return state
    return None


#: Controlword values a master sends for each command.
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_FAULT_RESET = 0x0080
#: Profile position: bit 4 "new set-point" starts a move to 0x607A in 0x2030 ms.
CW_NEW_SETPOINT = 0x0010
