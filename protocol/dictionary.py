"""The IC DDR axis's object dictionary (data model in ``protocol.od``) and its fixed PDO mapping.

Units: positions in RDC counts (65536 per motor revolution, unwrapped multi-turn in 0x6064);
voltage demands in demand counts (32768 = half the supply per phase, truncated to 11 bits by
PhaseDemands, thesis 5.1.2); times in ms or us as the name says.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.od import (
    CONST,
    F32,
    I8,
    I16,
    I32,
    RO,
    RW,
    STR,
    U8,
    U16,
    U32,
    Entry,
    NodeIdPlus,
    Object,
    ObjectDictionary,
    ObjectType,
    record,
    sub,
    var,
)

#: Protocol version (major must match between master and node; minor may differ). It is carried in
#: the identity object's revision number, 0x1018:03 = major << 16 | minor.
PROTOCOL_VERSION: tuple[int, int] = (2, 0)
#: Firmware version (major, minor, patch).
FIRMWARE_VERSION: tuple[int, int, int] = (2, 0, 0)
#: CiA 301 device type: profile 402 (0x0192), additional information 0x0002 = servo drive.
DEVICE_TYPE: int = 0x0002_0192
#: "ICDD": not a CiA-assigned vendor id (an emulator); non-zero because CANopen tools read 0 as
#: "no vendor" (issue 15, item 7). Both profiles.
VENDOR_ID: int = 0x4943_4444
PRODUCT_CODE: int = 0x1CDD_0001
DEVICE_NAME: str = "IC DDR axis controller (emulated TMS320C25)"
HARDWARE_VERSION: str = "IC DDR axis board (Kim 1991, emulated)"
SOFTWARE_VERSION: str = "axis_fw {}.{}.{}".format(*FIRMWARE_VERSION)
#: The generic profile (SPEC.md, "The generic profile"): identity, modes, homing methods.
GENERIC_PRODUCT_CODE: int = 0x1CDD_0402
GENERIC_REVISION: int = 0x0001_0000
GENERIC_DEVICE_NAME: str = "IC DDR axis, generic CiA 402 profile (emulated)"
#: 0x6060 values: no mode, pp, homing, csp, cst.
GENERIC_MODES: tuple[int, ...] = (0, 1, 6, 8, 10)
#: 0x6502: bit 0 pp | bit 5 hm | bit 7 csp | bit 9 cst.
GENERIC_SUPPORTED_MODES: int = 0x0000_02A1
#: Homing (0x6098): -1 (manufacturer-specific) sets 0x6064 from the absolute resolver angle;
#: 35 and 37 (CiA 402 "homing on the current position") set it to the home offset.
HOMING_ABSOLUTE: int = -1
HOMING_METHODS: tuple[int, ...] = (HOMING_ABSOLUTE, 35, 37)
#: Error history depth (0x1003 sub-indices 1..N).
ERROR_HISTORY_DEPTH: int = 8


class Ix:
    """Object indices, by name."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    ERROR_HISTORY = 0x1003
    COB_ID_SYNC = 0x1005
    CYCLE_PERIOD = 0x1006
    DEVICE_NAME = 0x1008
    HARDWARE_VERSION = 0x1009
    SOFTWARE_VERSION = 0x100A
    COB_ID_EMCY = 0x1014
    CONSUMER_HEARTBEAT = 0x1016
    PRODUCER_HEARTBEAT = 0x1017
    IDENTITY = 0x1018
    ERROR_BEHAVIOUR = 0x1029
    SYNC_OVERFLOW = 0x1019
    RPDO_COMM = 0x1400
    RPDO_MAP = 0x1600
    TPDO_COMM = 0x1800
    TPDO_MAP = 0x1A00
    ROT_OFFSET = 0x2000
    DEMAND_LIMIT = 0x2001
    DANGER_MARGIN = 0x2002
    CAL_DEMAND = 0x2003
    IJ = 0x2004
    RX_ERRORS = 0x2005
    FAULT_CODE = 0x2006
    EXTERNAL_SHUTDOWN = 0x2007
    POSITION_RAW = 0x2008
    STALE_DEMANDS = 0x2009
    STOP_HOLD_MS = 0x200A
    SYNC_ECHO = 0x2010
    AXIS_FLAGS = 0x2011
    DEMAND_APPLIED = 0x2012
    VOLTAGE_DEMAND = 0x2020
    DEMAND_COUNTER = 0x2021
    MOVE_DURATION = 0x2030
    MOVE_START = 0x2031
    USER_DATA = 0x2040
    ERROR_CODE = 0x603F
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    QUICK_STOP_OPTION = 0x605A
    SHUTDOWN_OPTION = 0x605B
    DISABLE_OPERATION_OPTION = 0x605C
    HALT_OPTION = 0x605D
    FAULT_REACTION_OPTION = 0x605E
    MODES = 0x6060
    MODES_DISPLAY = 0x6061
    POSITION = 0x6064
    FOLLOWING_WINDOW = 0x6065
    FOLLOWING_TIMEOUT = 0x6066
    TARGET_POSITION = 0x607A
    SOFT_LIMITS = 0x607D
    QUICK_STOP_DECELERATION = 0x6085
    FOLLOWING_ERROR = 0x60F4
    SUPPORTED_MODES = 0x6502
    # -- CiA 402 objects of the generic profile only
    VELOCITY = 0x606C
    TARGET_TORQUE = 0x6071
    MAX_TORQUE = 0x6072
    TORQUE_ACTUAL = 0x6077
    HOME_OFFSET = 0x607C
    PROFILE_VELOCITY = 0x6081
    PROFILE_ACCELERATION = 0x6083
    PROFILE_DECELERATION = 0x6084
    HOMING_METHOD = 0x6098
    HOMING_SPEEDS = 0x6099
    HOMING_ACCELERATION = 0x609A


class AxisFlag:
    """Bits of 0x2011 (axis flags, in FEEDBACK)."""

    CALIBRATED = 0x01  #: RotOffset is known (commissioned or written)
    DEMAND_CLIPPED = 0x02  #: SetLimits clipped the demand this cycle
    LIMIT_ACTIVE = 0x04  #: a soft position limit blocked the demand
    MOVE_DONE = 0x08  #: the local cycloid (profile position) has ended
    #: mode -1: no DEMAND was accepted in the period that this SYNC ends: the axis held the one
    #: before (a lost or stale DEMAND), so the master's demand for that period was not applied
    DEMAND_HELD = 0x10
    #: mode -1: the same for the period before that one (reported again, so that one lost FEEDBACK
    #: or SYNC does not hide it)
    DEMAND_HELD_BEFORE = 0x20


# ----------------------------------------------------------------------------- PDOs
@dataclass(frozen=True)
class PdoDef:
    """One PDO with its fixed mapping."""

    name: str  #: the DBC message name prefix (FEEDBACK, DEMAND, ...)
    number: int  #: 1-based PDO number
    tx: bool  #: True: TPDO (node -> master)
    cob_base: int  #: function-code base id (COB-ID = base + node id)
    transmission_type: int  #: 1 = every SYNC; 255 = event-driven (device profile)
    mapping: tuple[tuple[int, int], ...]  #: (index, subindex) in frame order
    doc: str = ""

    @property
    def comm_index(self) -> int:
        return (Ix.TPDO_COMM if self.tx else Ix.RPDO_COMM) + self.number - 1

    @property
    def map_index(self) -> int:
        return (Ix.TPDO_MAP if self.tx else Ix.RPDO_MAP) + self.number - 1


PDOS: tuple[PdoDef, ...] = (
    PdoDef("FEEDBACK", 1, True, 0x180, 1,
           ((Ix.STATUSWORD, 0), (Ix.POSITION, 0), (Ix.SYNC_ECHO, 0), (Ix.AXIS_FLAGS, 0)),
           "answers every SYNC: statusword, position latched at the SYNC, the SYNC's counter, flags"),
    PdoDef("STATUS", 2, True, 0x280, 1,
           ((Ix.DEMAND_APPLIED, 0), (Ix.MODES_DISPLAY, 0), (Ix.ERROR_CODE, 0)),
           "answers every SYNC: the demand applied after limits, the mode, the CiA 402 error code"),
    PdoDef("DEMAND", 1, False, 0x200, 255, ((Ix.VOLTAGE_DEMAND, 0), (Ix.DEMAND_COUNTER, 0)),
           "voltage demand of mode -1, with the counter of the SYNC it answers"),
    PdoDef("CONTROL", 2, False, 0x300, 255, ((Ix.CONTROLWORD, 0),), "the CiA 402 controlword"),
    PdoDef("MOVE", 3, False, 0x400, 255,
           ((Ix.TARGET_POSITION, 0), (Ix.MOVE_DURATION, 0), (Ix.MOVE_START, 0)),
           "profile position: a cycloid (Eq 5-3) to the target in the duration, from the SYNC named"),
)
TPDOS: tuple[PdoDef, ...] = tuple(p for p in PDOS if p.tx)
RPDOS: tuple[PdoDef, ...] = tuple(p for p in PDOS if not p.tx)


def _pdo_objects() -> list[Object]:
    out: list[Object] = []
    for p in sorted(PDOS, key=lambda q: q.comm_index):
        ci = p.comm_index
        members = [sub(ci, 1, "COB-ID used by PDO", U32, RO, NodeIdPlus(p.cob_base)),
                   sub(ci, 2, "Transmission type", U8, RO, p.transmission_type)]
        if p.tx:
            members += [sub(ci, 3, "Inhibit time", U16, RO, 0, "[100 us]"),
                        sub(ci, 5, "Event timer", U16, RO, 0, "[ms]")]
        kind = "TPDO" if p.tx else "RPDO"
        out.append(record(ci, f"{kind}{p.number} communication parameter", members, p.doc))
    for p in sorted(PDOS, key=lambda q: q.map_index):
        mi = p.map_index
        maps = [sub(mi, k + 1, f"Mapped object {k + 1}", U32, RO,
                    (i << 16) | (s << 8) | DICTIONARY_NO_PDO.entry(i, s).bits)
                for k, (i, s) in enumerate(p.mapping)]
        kind = "TPDO" if p.tx else "RPDO"
        out.append(record(mi, f"{kind}{p.number} mapping parameter", maps, p.doc))
    return out


def _objects_without_pdo(generic: bool = False) -> list[Object]:
    """Every object but the PDO parameters, of the icddr profile or (``generic``) of the generic
    one: the same definitions, with the generic profile's identity, modes and extra CiA 402
    objects (the generic profile hides the 0x20xx objects from the wire: :data:`GENERIC_HIDDEN`)."""
    ij = Ix.IJ
    fl = Ix.SOFT_LIMITS
    hist = Ix.ERROR_HISTORY
    return [
        var(Ix.DEVICE_TYPE, "Device type", U32, RO, DEVICE_TYPE, "CiA 402 servo drive"),
        var(Ix.ERROR_REGISTER, "Error register", U8, RO, 0, "CiA 301 bits: 0 generic, 4 communication"),
        Object(hist, "Pre-defined error field", ObjectType.ARRAY, (
            sub(hist, 0, "Number of errors", U8, RW, 0, "write 0 to clear the history",
                allowed=(0,)),
            *(sub(hist, k, f"Standard error field {k}", U32, RO, 0,
                  "bits 0-15 error code, bits 16-23 fault code (newest first)")
              for k in range(1, ERROR_HISTORY_DEPTH + 1)))),
        var(Ix.COB_ID_SYNC, "COB-ID SYNC", U32, RO, 0x80, "the node consumes SYNC on 0x080"),
        var(Ix.CYCLE_PERIOD, "Communication cycle period", U32, RW, 10_000,
            "the master's SYNC period [us], 1000..1000000, or 0 = not used (CiA 301; the node then "
            "assumes the default 10000); the demand timeout is three periods", minimum=1000,
            maximum=1_000_000, also=(0,)),
        var(Ix.DEVICE_NAME, "Manufacturer device name", STR, CONST,
            GENERIC_DEVICE_NAME if generic else DEVICE_NAME),
        var(Ix.HARDWARE_VERSION, "Manufacturer hardware version", STR, CONST, HARDWARE_VERSION),
        var(Ix.SOFTWARE_VERSION, "Manufacturer software version", STR, CONST, SOFTWARE_VERSION),
        var(Ix.COB_ID_EMCY, "COB-ID EMCY", U32, RO, NodeIdPlus(0x80)),
        record(Ix.CONSUMER_HEARTBEAT, "Consumer heartbeat time", [
            sub(Ix.CONSUMER_HEARTBEAT, 1, "Consumer heartbeat time 1", U32, RW, (0x7F << 16) | 500,
                "bits 16-23 the producer's node id (127 = master), bits 0-15 the timeout [ms]; "
                "0 ms disables", maximum=0x007F_FFFF)], object_type=ObjectType.ARRAY),
        var(Ix.PRODUCER_HEARTBEAT, "Producer heartbeat time", U16, RW, 100, "[ms]; 0 disables"),
        record(Ix.IDENTITY, "Identity object", [
            sub(Ix.IDENTITY, 1, "Vendor-ID", U32, RO, VENDOR_ID),
            sub(Ix.IDENTITY, 2, "Product code", U32, RO,
                GENERIC_PRODUCT_CODE if generic else PRODUCT_CODE),
            sub(Ix.IDENTITY, 3, "Revision number", U32, RO, GENERIC_REVISION, "1.0")
            if generic else
            sub(Ix.IDENTITY, 3, "Revision number", U32, RO,
                (PROTOCOL_VERSION[0] << 16) | PROTOCOL_VERSION[1], "protocol major << 16 | minor"),
            sub(Ix.IDENTITY, 4, "Serial number", U32, RO, NodeIdPlus(0x1991_0000))]),
        record(Ix.ERROR_BEHAVIOUR, "Error behaviour", [
            sub(Ix.ERROR_BEHAVIOUR, 1, "Communication error", U8, RW, 0,
                "the NMT state after the node's own bus-off: 0 PRE-OPERATIONAL (if it was "
                "OPERATIONAL), 1 no change, 2 STOPPED; the drive faults (BUS_OFF) either way and "
                "reacts by 0x605E", allowed=(0, 1, 2))], object_type=ObjectType.ARRAY),
        var(Ix.SYNC_OVERFLOW, "Synchronous counter overflow value", U8, RW, 240,
            "0: SYNC without counter (the node counts 1..240 itself); 2..240: SYNC carries a counter",
            allowed=(0, *range(2, 241))),
        # -- manufacturer objects: the thesis's signals
        var(Ix.ROT_OFFSET, "RotOffset", U16, RW, 0,
            "field-angle offset [RDC counts] (appendix B); written or commissioned, it marks the "
            "axis calibrated"),
        var(Ix.DEMAND_LIMIT, "Demand limit", U16, RW, 26000,
            "|voltage demand| limit [counts] of SetLimits (chapter 5: 26000)", maximum=32767),
        var(Ix.DANGER_MARGIN, "Danger margin", U16, RW, 910,
            "Dangerflag is raised this far beyond a soft limit [counts] (5 deg)"),
        var(Ix.CAL_DEMAND, "Commissioning demand", U16, RW, 12000,
            "phase amplitude of RotOffset commissioning [counts]; clipped to the demand limit",
            maximum=32767),
        record(ij, "IJ coefficients", [
            sub(ij, 1, "b1", F32, RW, 0.0, "Eq 5-4 b1 [1]", minimum=-10.0, maximum=10.0),
            sub(ij, 2, "a1", F32, RW, 0.0, "Eq 5-4 a1 [counts/count]", minimum=-1e6, maximum=1e6),
            sub(ij, 3, "a2", F32, RW, 0.0, "Eq 5-4 a2 [counts/count]", minimum=-1e6, maximum=1e6),
            sub(ij, 4, "a3", F32, RW, 0.0, "Eq 5-4 a3 [counts/count]", minimum=-1e6, maximum=1e6)],
            "the local independent-joint controller of Eq 5-4 (1.5 kHz)"),
        var(Ix.RX_ERRORS, "Receive error count", U32, RO, 0, "malformed or unknown frames since boot"),
        var(Ix.FAULT_CODE, "Fault code", U8, RO, 0, "the latched fault (protocol.faults.FaultCode)"),
        var(Ix.EXTERNAL_SHUTDOWN, "External shutdown input", U8, RO, 0, "1 = shutdown requested"),
        var(Ix.POSITION_RAW, "Filtered RDC position", U16, RO, 0, "[counts, 16 bit, one turn]"),
        var(Ix.STALE_DEMANDS, "Refused demand count", U32, RO, 0,
            "DEMANDs refused because their counter was not the last SYNC's"),
        var(Ix.STOP_HOLD_MS, "Controlled stop hold time", U16, RW, 500,
            "how long a controlled stop holds the position before the power stage is disabled [ms]",
            minimum=1),
        var(Ix.SYNC_ECHO, "SYNC counter echo", U8, RO, 0, "counter of the SYNC a FEEDBACK answers",
            pdo_mappable=True),
        var(Ix.AXIS_FLAGS, "Axis flags", U8, RO, 0, "bit 0 calibrated, 1 demand clipped, "
            "2 position limit active, 3 move done, 4 demand held (last period), 5 demand held "
            "(the period before)", pdo_mappable=True),
        var(Ix.DEMAND_APPLIED, "Demand applied", I16, RO, 0, "after SetLimits [counts]",
            pdo_mappable=True),
        var(Ix.VOLTAGE_DEMAND, "Voltage demand", I16, RW, 0, "mode -1 target [counts]",
            pdo_mappable=True),
        var(Ix.DEMAND_COUNTER, "Demand counter", U8, RW, 0,
            "counter of the SYNC the demand answers (1..240; 0 = never applied)", pdo_mappable=True),
        var(Ix.MOVE_DURATION, "Move duration", U16, RW, 1000, "cycloid duration t_f [ms] (Eq 5-3)",
            minimum=1, pdo_mappable=True),
        var(Ix.MOVE_START, "Move start counter", U8, RW, 0,
            "start the move at the SYNC with this counter (1..240); 0 = at once", maximum=240,
            pdo_mappable=True),
        var(Ix.USER_DATA, "User data", STR, RW, "",
            "free text a tool may keep on the node (commissioning notes), up to 1024 bytes "
            "(protocol.sdo.MAX_SEGMENTED_BYTES); not used by the axis; read and written segmented "
            "or by block transfer"),
        # -- CiA 402
        var(Ix.ERROR_CODE, "Error code", U16, RO, 0, "CiA 402 error code of the latched fault",
            pdo_mappable=True),
        var(Ix.CONTROLWORD, "Controlword", U16, RW, 0, "CiA 402 controlword", pdo_mappable=True),
        var(Ix.STATUSWORD, "Statusword", U16, RO, 0, "CiA 402 statusword", pdo_mappable=True),
        # -- stops (CiA 402 option codes; every "slow down" is dynamic braking here: axis_fw.stopping)
        var(Ix.QUICK_STOP_OPTION, "Quick stop option code", I16, RW, 6,
            "0: disable the drive function at once (the arm coasts); 1, 2: brake to standstill, then "
            "switch on disabled; 5, 6: brake to standstill and stay in quick stop active, braked "
            "(statusword bit 10 at standstill), until disable voltage",
            allowed=(0, 1, 2, 5, 6)),
        var(Ix.SHUTDOWN_OPTION, "Shutdown option code", I16, RW, 1,
            "shutdown (T8) and disable voltage (T9) from operation enabled: 0 disable the drive "
            "function at once; 1 brake to standstill, then the transition", allowed=(0, 1)),
        var(Ix.DISABLE_OPERATION_OPTION, "Disable operation option code", I16, RW, 1,
            "disable operation (T5): 0 disable the drive function at once; 1 brake to standstill, "
            "then the transition", allowed=(0, 1)),
        var(Ix.HALT_OPTION, "Halt option code", I16, RW, 1,
            "controlword bit 8 in operation enabled: 1, 2 brake to standstill and stay there while "
            "the bit is set", allowed=(1, 2)),
        var(Ix.FAULT_REACTION_OPTION, "Fault reaction option code", I16, RW, 2,
            "0: disable the drive function at once (the arm coasts, phases floating in FAULT); 1, 2: "
            "brake to standstill, then FAULT (which keeps braking); heartbeat loss holds 0x200A ms "
            "first", allowed=(0, 1, 2)),
        var(Ix.QUICK_STOP_DECELERATION, "Quick stop deceleration", U32, RW, 25_000,
            "the mean deceleration [counts/s^2] dynamic braking reaches from the movements' peak "
            "speeds (250-410 deg/s: 140-320 deg/s^2 measured, hil/stops.py): a braked stop from "
            "there is at standstill within v / 0x6085; braking cannot be made gentler or harder, "
            "so the value states the drive's guarantee", minimum=1),
        var(Ix.MODES, "Modes of operation", I8, RW, 0,
            "0 no mode (0 V), 1 profile position (trapezoid, 0x6081/0x6083/0x6084), 6 homing, "
            "8 cyclic synchronous position, 10 cyclic synchronous torque", allowed=GENERIC_MODES,
            pdo_mappable=True) if generic else
        var(Ix.MODES, "Modes of operation", I8, RW, 0,
            "0 no mode (0 V), 1 profile position (local IJ on a cycloid), -1 cyclic voltage demand "
            "(manufacturer), -2 RotOffset commissioning (manufacturer)", allowed=(-2, -1, 0, 1),
            pdo_mappable=True),
        var(Ix.MODES_DISPLAY, "Modes of operation display", I8, RO, 0, pdo_mappable=True),
        var(Ix.POSITION, "Position actual value", I32, RO, 0, "filtered, unwrapped [counts]",
            pdo_mappable=True),
        var(Ix.FOLLOWING_WINDOW, "Following error window", U32, RW, 0xFFFF_FFFF,
            "profile position: |target - position| allowed [counts]; 0xFFFFFFFF switches it off"),
        var(Ix.FOLLOWING_TIMEOUT, "Following error time out", U16, RW, 10, "[ms]"),
        var(Ix.TARGET_POSITION, "Target position", I32, RW, 0, "profile position target [counts]",
            pdo_mappable=True),
        record(fl, "Software position limit", [
            sub(fl, 1, "Min position limit", I32, RW, -30948, "[counts] (-170 deg)"),
            sub(fl, 2, "Max position limit", I32, RW, 30948, "[counts] (+170 deg)")],
            object_type=ObjectType.ARRAY),
        var(Ix.FOLLOWING_ERROR, "Following error actual value", I32, RO, 0, "[counts]"),
        var(Ix.SUPPORTED_MODES, "Supported drive modes", U32, RO, GENERIC_SUPPORTED_MODES,
            "bit 0 pp, bit 5 hm, bit 7 csp, bit 9 cst") if generic else
        var(Ix.SUPPORTED_MODES, "Supported drive modes", U32, RO, 0x0003_0001,
            "bit 0 profile position; manufacturer bits 16 (mode -1) and 17 (mode -2)"),
    ] + (_generic_only_objects() if generic else [])


def _generic_only_objects() -> list[Object]:
    """The CiA 402 objects of the generic profile's modes (10, 8, 1, 6) beyond the icddr ones."""
    hs = Ix.HOMING_SPEEDS
    return [
        var(Ix.VELOCITY, "Velocity actual value", I32, RO, 0,
            "[counts/s], the position's change over the last 16 cycles (10.7 ms)", pdo_mappable=True),
        var(Ix.TARGET_TORQUE, "Target torque", I16, RW, 0,
            "cst: [per mille]; 1 per mille = 32 voltage demand counts (the drive's torque is the "
            "phase voltage amplitude), taken at each SYNC", pdo_mappable=True),
        var(Ix.MAX_TORQUE, "Max torque", U16, RW, 812,
            "[per mille] (812 = 25984 demand counts, chapter 5's 26000 limit to the per mille)",
            maximum=1023),
        var(Ix.TORQUE_ACTUAL, "Torque actual value", I16, RO, 0,
            "[per mille] the demand in force after the limits", pdo_mappable=True),
        var(Ix.HOME_OFFSET, "Home offset", I32, RW, 0,
            "[counts] 0x6064 after homing = the home position + this offset"),
        var(Ix.PROFILE_VELOCITY, "Profile velocity", U32, RW, 32768, "pp: [counts/s]",
            pdo_mappable=True),
        var(Ix.PROFILE_ACCELERATION, "Profile acceleration", U32, RW, 65536, "pp: [counts/s^2]",
            minimum=1),
        var(Ix.PROFILE_DECELERATION, "Profile deceleration", U32, RW, 65536, "pp: [counts/s^2]",
            minimum=1),
        var(Ix.HOMING_METHOD, "Homing method", I8, RW, HOMING_ABSOLUTE,
            "-1 (manufacturer) absolute resolver: 0x6064 := the resolver's joint angle + 0x607C, "
            "no motion; 35 and 37 current position: 0x6064 := 0x607C", allowed=HOMING_METHODS),
        record(hs, "Homing speeds", [
            sub(hs, 1, "Speed during search for switch", U32, RW, 8192, "[counts/s] (no method "
                "supported moves)"),
            sub(hs, 2, "Speed during search for zero", U32, RW, 1024, "[counts/s]")],
            object_type=ObjectType.ARRAY),
        var(Ix.HOMING_ACCELERATION, "Homing acceleration", U32, RW, 65536, "[counts/s^2]"),
    ]


DICTIONARY_NO_PDO = ObjectDictionary(tuple(_objects_without_pdo()))
_GENERIC_ALL = _objects_without_pdo(generic=True)
#: The generic profile's objects that the firmware keeps but the wire never shows (0x2000..0x5FFF:
#: the limits, RotOffset, the Eq 5-4 coefficients ...): an SDO to one gets 0x06020000.
GENERIC_HIDDEN = ObjectDictionary(tuple(o for o in _GENERIC_ALL if 0x2000 <= o.index <= 0x5FFF))
_GENERIC_NO_PDO = ObjectDictionary(tuple(o for o in _GENERIC_ALL if not 0x2000 <= o.index <= 0x5FFF))
#: The node's complete object dictionary.
DICTIONARY = ObjectDictionary(tuple(sorted(_objects_without_pdo() + _pdo_objects(),
                                           key=lambda o: o.index)))


def mapped_entries(pdo: PdoDef) -> tuple[Entry, ...]:
    """The entries a PDO carries, in frame order."""
    return tuple(DICTIONARY.entry(i, s) for i, s in pdo.mapping)


def pdo_length(pdo: PdoDef) -> int:
    """Data length of a PDO [bytes]."""
    return sum(e.size_bytes for e in mapped_entries(pdo))


# ----------------------------------------------------------------------------- the generic profile
#: CiA 301: at most 8 objects per PDO, 64 bits of data.
MAX_MAPPED: int = 8
MAX_PDO_BITS: int = 64
#: Transmission types a PDO accepts: 0 (acyclic synchronous), 1..240 (every n-th SYNC),
#: 254/255 (event-driven, manufacturer / device profile).
TRANSMISSION_TYPES: tuple[int, ...] = (*range(0, 241), 254, 255)
#: COB-ID bit 31: the PDO does not exist (invalid); bit 30: no RTR; bit 29: 29-bit id.
COB_INVALID: int = 0x8000_0000
COB_NO_RTR: int = 0x4000_0000
COB_EXTENDED: int = 0x2000_0000


@dataclass(frozen=True)
class GenericPdo:
    """One PDO of the generic profile with its default (writable) parameters."""

    number: int  #: 1-based
    tx: bool
    cob_base: int  #: COB-ID = base + node id (CiA 301 pre-defined connection set)
    valid: bool  #: COB-ID bit 31 clear at power-up
    transmission_type: int
    mapping: tuple[tuple[int, int], ...]

    @property
    def comm_index(self) -> int:
        return (Ix.TPDO_COMM if self.tx else Ix.RPDO_COMM) + self.number - 1

    @property
    def map_index(self) -> int:
        return (Ix.TPDO_MAP if self.tx else Ix.RPDO_MAP) + self.number - 1


#: The default mapping, as CiA 402 drives ship it: CiA 402's pre-defined PDO mapping as
#: ros-industrial/ros_canopen's CiA 402 test slave (canopen_tests/config/cia402/cia402_slave.eds)
#: gives it, with its transmission types, and PDO 1 valid (the others invalid, as there).
#: One deviation: RPDO4 carries the target torque (0x6071) where the source has the target
#: velocity (0x60FF) of a velocity mode this drive does not have.
GENERIC_PDOS: tuple[GenericPdo, ...] = (
    GenericPdo(1, False, 0x200, True, 255, ((Ix.CONTROLWORD, 0),)),
    GenericPdo(2, False, 0x300, False, 255, ((Ix.CONTROLWORD, 0), (Ix.MODES, 0))),
    GenericPdo(3, False, 0x400, False, 255, ((Ix.CONTROLWORD, 0), (Ix.TARGET_POSITION, 0))),
    GenericPdo(4, False, 0x500, False, 254, ((Ix.CONTROLWORD, 0), (Ix.TARGET_TORQUE, 0))),
    GenericPdo(1, True, 0x180, True, 1, ((Ix.STATUSWORD, 0),)),
    GenericPdo(2, True, 0x280, False, 1, ((Ix.STATUSWORD, 0), (Ix.MODES_DISPLAY, 0))),
    GenericPdo(3, True, 0x380, False, 1, ((Ix.STATUSWORD, 0), (Ix.POSITION, 0))),
    GenericPdo(4, True, 0x480, False, 254, ((Ix.STATUSWORD, 0), (Ix.VELOCITY, 0))),
)


def mapping_value(index: int, subindex: int, bits: int) -> int:
    """A mapping entry (CiA 301): index << 16 | sub-index << 8 | length [bits]."""
    return (index << 16) | (subindex << 8) | bits


def _generic_pdo_objects() -> list[Object]:
    out: list[Object] = []
    for p in GENERIC_PDOS:
        ci, kind = p.comm_index, "TPDO" if p.tx else "RPDO"
        members = [sub(ci, 1, "COB-ID used by PDO", U32, RW,
                       NodeIdPlus(p.cob_base | (0 if p.valid else COB_INVALID)),
                       "bit 31 set: the PDO does not exist (write it before changing the mapping)"),
                   sub(ci, 2, "Transmission type", U8, RW, p.transmission_type,
                       "0 acyclic synchronous, 1..240 every n-th SYNC, 254/255 event-driven",
                       allowed=TRANSMISSION_TYPES)]
        if p.tx:
            members += [sub(ci, 3, "Inhibit time", U16, RW, 0, "[100 us]"),
                        sub(ci, 5, "Event timer", U16, RW, 0, "[ms]; 0 = off")]
        out.append(record(ci, f"{kind}{p.number} communication parameter", members))
    for p in GENERIC_PDOS:
        mi, kind = p.map_index, "TPDO" if p.tx else "RPDO"
        maps = [sub(mi, k, f"Mapped object {k}", U32, RW,
                    mapping_value(*p.mapping[k - 1], _GENERIC_NO_PDO.entry(*p.mapping[k - 1]).bits)
                    if k <= len(p.mapping) else 0)
                for k in range(1, MAX_MAPPED + 1)]
        obj = record(mi, f"{kind}{p.number} mapping parameter", maps,
                     "writable in NMT PRE-OPERATIONAL with the PDO invalid (CiA 301)")
        count = Entry(mi, 0, "Number of mapped objects", U8, RW, len(p.mapping), maximum=MAX_MAPPED)
        out.append(Object(obj.index, obj.name, obj.object_type, (count, *obj.entries[1:]), obj.doc))
    return out


#: The generic profile's object dictionary as the wire shows it (and its EDS).
GENERIC_DICTIONARY = ObjectDictionary(tuple(sorted(
    list(_GENERIC_NO_PDO) + _generic_pdo_objects(), key=lambda o: o.index)))
GENERIC_TPDOS: tuple[GenericPdo, ...] = tuple(p for p in GENERIC_PDOS if p.tx)
GENERIC_RPDOS: tuple[GenericPdo, ...] = tuple(p for p in GENERIC_PDOS if not p.tx)
#: The profiles of the emulated axis.
PROFILES: tuple[str, ...] = ("icddr", "generic")
