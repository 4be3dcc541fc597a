"""What the suite knows of the node before it starts: its EDS (read by python-canopen's
``import_od``), and the timings of the profile the EDS belongs to.

The checks are picked from the EDS: each declares the objects it needs (``check(..., needs=...)``)
and is skipped, saying which objects the EDS lacks, when they are not all there. The controlword
travels on the RPDO that the EDS maps it to first (the icddr profile's CONTROL on 0x300 + n, a
CiA 402 drive's RPDO1 on 0x200 + n).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import canopen
from canopen.objectdictionary import ODArray, ODRecord

from protocol.dictionary import COB_INVALID, DICTIONARY, GENERIC_DICTIONARY, PROFILES, Ix
from protocol.generate import EDS_PATH, GENERIC_EDS_PATH
from protocol.od import ObjectDictionary
from protocol.timing import DISCOVERY_TIMEOUT_S, GENERIC_BOOT_MS, GENERIC_TRANSITION_MS

#: A controlword is given this long to act beyond the node's transition latency [s]: receive
#: latency + one task cycle, three times over (the icddr profile has no latency of its own).
SETTLE_S: float = 0.002
#: The icddr profile's longest enable (it is commissioned before: a few cycles) and the generic
#: one's (the first enable after boot finds the commutation offset: about 5 s; 20 s is generous).
ENABLE_TIMEOUT_S: dict[str, float] = {"icddr": SETTLE_S, "generic": 20.0}


@dataclass(frozen=True)
class NodeProfile:
    """The node under test as its EDS and profile describe it."""

    name: str  #: ``protocol.dictionary.PROFILES``
    eds: Path
    objects: frozenset[int]  #: the object indices the EDS lists
    control_cob: int  #: COB-ID base (without the node id) of the RPDO carrying the controlword
    revision: int  #: 0x1018:03 as the EDS gives it
    boot_timeout_s: float  #: the boot-up message comes within this after a reset [s]
    settle_s: float  #: a controlword has acted after this [s]
    enable_timeout_s: float  #: enable operation reaches OPERATION ENABLED within this [s]
    dictionary: ObjectDictionary  #: the profile's dictionary (defaults, ranges) as the EDS has it
    modes: tuple[int, ...]  #: the modes 0x6502 (as the EDS gives it) says the drive supports
    sync_tpdos: int  #: valid TPDOs of transmission type 1..240 at power-up (the EDS's defaults)

    def missing(self, needs: frozenset[int]) -> list[int]:
        return sorted(needs - self.objects)


def _default(od: canopen.ObjectDictionary, index: int, sub: int) -> int:
    obj = od[index]
    var = obj[sub] if isinstance(obj, (ODRecord, ODArray)) else obj
    return int(var.default or 0)


#: 0x6502 bit -> mode (CiA 402; bits 16, 17 are the icddr profile's manufacturer modes).
MODE_BITS: tuple[tuple[int, int], ...] = ((0, 1), (5, 6), (7, 8), (9, 10), (16, -1), (17, -2))


def sync_tpdos(od: canopen.ObjectDictionary) -> int:
    n = 0
    for k in range(512):
        comm = Ix.TPDO_COMM + k
        if comm in od and not _default(od, comm, 1) & COB_INVALID \
                and 1 <= _default(od, comm, 2) <= 240:
            n += 1
    return n


def controlword_rpdo(od: canopen.ObjectDictionary) -> int:
    """The COB-ID base of the first valid RPDO whose first mapped object is 0x6040."""
    for k in range(512):
        comm, mapping = Ix.RPDO_COMM + k, Ix.RPDO_MAP + k
        if comm not in od or mapping not in od:
            continue
        cob = _default(od, comm, 1)
        if not cob & COB_INVALID and _default(od, mapping, 0) >= 1 \
                and _default(od, mapping, 1) >> 16 == Ix.CONTROLWORD:
            return cob & 0x780
    raise ValueError("the EDS maps the controlword (0x6040) to no valid RPDO")


def for_profile(name: str, node: int = 1) -> NodeProfile:
    """The profile of our emulated axis, ``icddr`` or ``generic`` (bad value: ValueError)."""
    if name not in PROFILES:
        raise ValueError(f"--profile: got {name!r}; accepted: {', '.join(PROFILES)}")
    eds = GENERIC_EDS_PATH if name == "generic" else EDS_PATH
    od = canopen.import_od(str(eds), node)
    generic = name == "generic"
    supported = _default(od, Ix.SUPPORTED_MODES, 0)
    return NodeProfile(
        name, eds, frozenset(od.indices), controlword_rpdo(od), _default(od, Ix.IDENTITY, 3),
        GENERIC_BOOT_MS / 1000 + DISCOVERY_TIMEOUT_S if generic else DISCOVERY_TIMEOUT_S,
        GENERIC_TRANSITION_MS / 1000 + SETTLE_S if generic else SETTLE_S,
        ENABLE_TIMEOUT_S[name], GENERIC_DICTIONARY if generic else DICTIONARY,
        tuple(mode for bit, mode in MODE_BITS if supported >> bit & 1), sync_tpdos(od))
