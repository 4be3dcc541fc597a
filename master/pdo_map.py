"""PDO mappings as the master read them back from a drive (CiA 301, 0x1400.., 0x1600.., 0x1800..,
0x1A00..), and the packing of frames from them.

A :class:`MappedPdo` is built only from what the drive answered over SDO: the COB-ID (bit 31 "not
valid"), the transmission type and the mapped entries (index, subindex, length in bits; CiA 301
7.4.8.3.3). Each entry's length must equal its data type's in the drive's EDS, which also gives
its signedness, so a frame is packed and unpacked as the EDS types it. The master sends a PDO only
through one of these: no frame on a mapping it has not read back.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass

#: COB-ID bit 31: the PDO does not exist / is not valid (CiA 301 7.4.8.3.1).
COB_NOT_VALID = 0x8000_0000
#: COB-ID bit 30: no RTR allowed on this PDO.
COB_NO_RTR = 0x4000_0000
#: (bits, signed) -> struct code, little-endian as CANopen is.
_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
          (32, False): "I", (32, True): "i", (64, False): "Q", (64, True): "q"}


class MappingError(ValueError):
    """A mapping the master cannot pack (an entry's length not its EDS type's, bit fields)."""


@dataclass(frozen=True)
class MappedEntry:
    index: int
    subindex: int
    bits: int
    signed: bool


@dataclass(frozen=True)
class MappedPdo:
    """One PDO as read back from the drive."""

    number: int  #: 1-based
    tx: bool  #: True: TPDO (drive -> master)
    cob_raw: int  #: 0x14xx/0x18xx:01 as read, with bits 29..31
    transmission: int  #: 0x14xx/0x18xx:02
    entries: tuple[MappedEntry, ...]
    writable: bool  #: the mapping (0x16xx/0x1Axx:00) is writable in the EDS

    @property
    def cob_id(self) -> int:
        return self.cob_raw & 0x7FF

    @property
    def valid(self) -> bool:
        return not self.cob_raw & COB_NOT_VALID

    @property
    def objects(self) -> tuple[tuple[int, int], ...]:
        return tuple((e.index, e.subindex) for e in self.entries)

    @property
    def length(self) -> int:
        """Data length [bytes]."""
        return sum(e.bits for e in self.entries) // 8

    @property
    def packer(self) -> struct.Struct:
        return struct.Struct("<" + "".join(_CODES[(e.bits, e.signed)] for e in self.entries))

    def unpack(self, data: bytes) -> dict[tuple[int, int], int] | None:
        """The mapped values; None if the frame is shorter than the mapping (CiA 301: malformed;
        a longer one is accepted)."""
        if len(data) < self.length:
            return None
        return dict(zip(self.objects, self.packer.unpack(data[:self.length])))

    def pack(self, values: Mapping[tuple[int, int], int]) -> bytes:
        return self.packer.pack(*(values[o] for o in self.objects))

    def describe(self) -> str:
        kind = "TPDO" if self.tx else "RPDO"
        ents = ", ".join(f"0x{e.index:04X}:{e.subindex:02X}" for e in self.entries) or "nothing"
        return (f"{kind}{self.number} (COB-ID 0x{self.cob_id:03X}"
                f"{'' if self.valid else ', not valid'}) maps {ents}")


def entry_of(raw: int, type_bits: int | None, signed: bool) -> MappedEntry:
    """A mapping entry (index << 16 | subindex << 8 | length) checked against its EDS type."""
    index, subindex, bits = raw >> 16, (raw >> 8) & 0xFF, raw & 0xFF
    if type_bits is None:
        raise MappingError(f"maps 0x{index:04X}:{subindex:02X}, which its EDS does not have")
    if bits != type_bits or (bits, signed) not in _CODES:
        raise MappingError(f"maps 0x{index:04X}:{subindex:02X} with {bits} bits, its EDS type "
                           f"has {type_bits}")
    return MappedEntry(index, subindex, bits, signed)


def mapping_word(index: int, subindex: int, bits: int) -> int:
    """The 32-bit mapping entry of CiA 301 (index, subindex, length in bits)."""
    return (index << 16) | (subindex << 8) | bits
