"""Bit-level encoding of classic CAN data and remote frames (ISO 11898-1), for their durations.

Bits are written as text, ``"0"`` = dominant and ``"1"`` = recessive, first bit on the wire first.

The frame as sent (lengths in bit times, ``n`` = data bytes; remote frames carry no data field):

========================  ===================================================================
field                     standard (11-bit id)            extended (29-bit id)
========================  ===================================================================
stuffed part              SOF 1, id 11, RTR 1, IDE 1,      SOF 1, base id 11, SRR 1, IDE 1,
(SOF .. CRC sequence)     r0 1, DLC 4, data 8n, CRC 15     ext id 18, RTR 1, r1 1, r0 1, DLC 4,
                                                           data 8n, CRC 15
fixed form                CRC delimiter 1, ACK slot 1, ACK delimiter 1, EOF 7  (10 bits)
interframe space          intermission 3 (only in :func:`frame_bits_with_ifs`)
========================  ===================================================================

Unstuffed: 44 + 8n bits (standard) and 64 + 8n (extended), excluding the intermission.

The CRC-15 (generator 0x4599 = x^15+x^14+x^10+x^8+x^7+x^4+x^3+1, initial value 0, no reflection, no final
XOR; the reveng "CRC-15/CAN") is computed over SOF .. end of data. Bit stuffing inserts a complementary
bit after every 5 equal consecutive bits from SOF to the end of the CRC sequence; a stuff bit counts
toward the next run, and a stuff bit is inserted after the CRC sequence when its last 5 bits are equal
(it falls before the CRC delimiter).

Durations are cached per frame content (``functools.lru_cache``, bounded), so a repeated frame costs a dict
look-up; a new one costs one pass over its bytes for the CRC and one for the stuffing (table-driven).
"""

from __future__ import annotations

from functools import lru_cache, reduce
from operator import getitem, xor

#: CRC-15 generator polynomial, x^15 term implied.
CRC15_POLY: int = 0x4599
#: Fixed-form tail after the CRC sequence: CRC delimiter, ACK slot, ACK delimiter, 7-bit EOF [bit times].
TAIL_BITS: int = 1 + 1 + 1 + 7
#: Intermission (interframe space between frames on a busy bus) [bit times].
IFS_BITS: int = 3
#: End of frame [bit times].
EOF_BITS: int = 7
#: Maximum data length of a classic CAN frame [bytes].
MAX_DATA: int = 8

STD_ID_MAX: int = (1 << 11) - 1
EXT_ID_MAX: int = (1 << 29) - 1


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc <<= 1
            if crc & 0x8000:
                crc ^= 0x8000 | CRC15_POLY
        table.append(crc & 0x7FFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def _crc_tables_by_position() -> tuple[tuple[int, ...], ...]:
    """``t[k][b]``: the CRC-15 of byte ``b`` followed by ``k`` zero bytes (k = 0..7).

    The CRC (initial value 0, no final XOR) is linear: a message's CRC is the XOR of its bytes'
    contributions at their positions, so a data field's CRC is ``reduce(xor, map(...))`` in C.
    """
    tables = [_CRC_TABLE]
    for _ in range(MAX_DATA - 1):
        tables.append(tuple(((c << 8) & 0x7FFF) ^ _CRC_TABLE[(c >> 7) & 0xFF] for c in tables[-1]))
    return tuple(tables)


_CRC_AT = _crc_tables_by_position()
#: for ``n`` data bytes, the table of each byte's position, first byte first
_CRC_DATA = tuple(tuple(reversed(_CRC_AT[:n])) for n in range(MAX_DATA + 1))


def crc15_int(value: int, nbits: int) -> int:
    """CRC-15/CAN of the ``nbits``-bit sequence ``value`` (first bit = most significant), byte-table driven.

    Leading zeros do not change a CRC with initial value 0, so the sequence is taken as zero-padded in
    front to a whole number of bytes and processed 8 bits at a time.
    """
    crc = 0
    table = _CRC_TABLE
    for byte in value.to_bytes((nbits + 7) // 8, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ table[((crc >> 7) ^ byte) & 0xFF]
    return crc


def crc15(bits: str) -> int:
    """CRC-15/CAN of a bit string (``"0"``/``"1"``, first bit first)."""
    return crc15_int(int(bits, 2), len(bits)) if bits else 0


def crc15_bytes(data: bytes) -> int:
    """CRC-15/CAN of whole bytes, most significant bit first (check value of b"123456789" is 0x059E)."""
    return crc15("".join(format(b, "08b") for b in data)) if data else 0


def _validate(can_id: int, data: bytes, extended: bool, remote: bool, dlc: int | None) -> int:
    limit = EXT_ID_MAX if extended else STD_ID_MAX
    if not 0 <= can_id <= limit:
        raise ValueError(f"identifier {can_id:#x} out of range for a {'29' if extended else '11'}-bit id")
    if len(data) > MAX_DATA:
        raise ValueError(f"classic CAN carries at most 8 data bytes, got {len(data)}")
    if remote:
        if data:
            raise ValueError("a remote frame carries no data")
        code = 0 if dlc is None else dlc
    else:
        code = len(data) if dlc is None else dlc
        if dlc is not None and dlc != len(data):
            raise ValueError(f"dlc {dlc} does not match {len(data)} data bytes")
    if not 0 <= code <= MAX_DATA:
        raise ValueError(f"dlc {code} out of range 0..8")
    return code


def _head_int(can_id: int, extended: bool, remote: bool, code: int) -> tuple[int, int]:
    """SOF .. DLC as an integer and its length [bits]."""
    rtr = 1 if remote else 0
    if extended:
        # SOF 0, base(11), SRR 1, IDE 1, ext(18), RTR, r1 0, r0 0, DLC(4)
        head = (((((can_id >> 18) << 2) | 0b11) << 18 | (can_id & 0x3FFFF)) << 3 | rtr << 2) << 4 | code
        return head, 1 + 11 + 2 + 18 + 3 + 4
    # SOF 0, id(11), RTR, IDE 0, r0 0, DLC(4)
    return ((can_id << 3) | (rtr << 2)) << 4 | code, 1 + 11 + 3 + 4


def _unstuffed_int(can_id: int, data: bytes, extended: bool, remote: bool,
                   dlc: int | None) -> tuple[int, int]:
    """SOF .. end of data as an integer and its length [bits]."""
    head, head_bits = _head_int(can_id, extended, remote, _validate(can_id, data, extended, remote, dlc))
    n = 8 * len(data)
    return (head << n) | int.from_bytes(data, "big"), head_bits + n


def unstuffed_bits(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                   dlc: int | None = None) -> str:
    """SOF .. end of data field, unstuffed, as a bit string (the CRC's input).

    ``dlc`` defaults to ``len(data)`` (data frames) or 0 (remote frames; give the requested length).
    """
    value, nbits = _unstuffed_int(can_id, bytes(data), extended, remote, dlc)
    return format(value, f"0{nbits}b")


def stuff(bits: str) -> str:
    """Insert stuff bits: after each run of 5 equal bits, a complementary bit that starts the next run."""
    out = []
    while True:
        i0 = bits.find("00000")
        i1 = bits.find("11111")
        if i0 < 0 and i1 < 0:
            out.append(bits)
            return "".join(out)
        i = i1 if i0 < 0 else i0 if i1 < 0 else min(i0, i1)
        out.append(bits[:i + 5])
        bits = ("1" if bits[i] == "0" else "0") + bits[i + 5:]


def _stuff_run(state: int, value: int, nbits: int) -> tuple[int, int]:
    """Run ``nbits`` bits of ``value`` (most significant first) through the stuffing automaton.

    ``state`` = 8 * last bit + run length (1..4; 0: no bit yet). Returns the new state and the number
    of stuff bits inserted. Bit by bit: it only fills the tables below.
    """
    bit, run = divmod(state, 8)
    count = 0
    for i in range(nbits - 1, -1, -1):
        b = (value >> i) & 1
        if run and b == bit:
            run += 1
        else:
            bit, run = b, 1
        if run == 5:
            count += 1
            bit, run = 1 - bit, 1
    return 8 * bit + run, count


@lru_cache(maxsize=8)
def _chunk_table(k: int) -> tuple[int, ...]:
    """The automaton ``k`` bits (1..8) at a time: ``table[state << k | chunk]`` from any state (0..12)
    = ``new state << 2 | stuff bits`` (at most 2 in 8 bits). Built on first use of each ``k``."""
    out = []
    for state in range(13):
        for chunk in range(1 << k):
            new, count = _stuff_run(state, chunk, k)
            out.append(new << 2 | count)
    return tuple(out)


_STUFF_STEP = _chunk_table(8)


def _stuff_feed(state: int, value: int, nbits: int) -> tuple[int, int]:
    """Feed the ``nbits``-bit sequence ``value`` (first bit = most significant, leading zeros count;
    ``nbits >= 1``) to the stuffing automaton in ``state``, a byte at a time through the tables.

    Returns the state after it and the number of stuff bits inserted."""
    chunks = value.to_bytes((nbits + 7) // 8, "big")
    k = nbits % 8 or 8
    e = _chunk_table(k)[state << k | chunks[0]]
    count = e & 3
    step = _STUFF_STEP
    for byte in chunks[1:]:
        e = step[(e >> 2) << 8 | byte]
        count += e & 3
    return e >> 2, count


def stuff_count_int(value: int, nbits: int) -> int:
    """Number of stuff bits :func:`stuff` would insert into the ``nbits``-bit sequence ``value`` (first
    bit = most significant; leading zeros count)."""
    return _stuff_feed(0, value, nbits)[1] if nbits > 0 else 0


def stuff_count(bits: str) -> int:
    """Number of stuff bits :func:`stuff` would insert into a bit string (:func:`stuff_count_int`)."""
    return stuff_count_int(int(bits, 2), len(bits)) if bits else 0


def stuffed_region(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                   dlc: int | None = None) -> str:
    """SOF .. CRC sequence, after bit stuffing, as a bit string."""
    raw = unstuffed_bits(can_id, data, extended=extended, remote=remote, dlc=dlc)
    return stuff(raw + format(crc15(raw), "015b"))


def frame_bitstring(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                    dlc: int | None = None) -> str:
    """The whole frame as on the bus with an acknowledging receiver (ACK slot dominant), SOF .. EOF."""
    return stuffed_region(can_id, data, extended=extended, remote=remote, dlc=dlc) + "1" + "0" + "1" + "1" * 7


@lru_cache(maxsize=4096)
def _frame_head(can_id: int, extended: bool, remote: bool, code: int,
                n_bytes: int) -> tuple[int, int, int, int]:
    """SOF .. DLC of a frame with ``n_bytes`` data bytes: its length [bits], the CRC-15 of it followed by
    ``n_bytes`` zero bytes (to XOR with the data field's), and the stuffing automaton's state and stuff
    bits after it. Cached per identifier and DLC (a bounded cache)."""
    head, head_bits = _head_int(can_id, extended, remote, code)
    crc = crc15_int(head << 8 * n_bytes, head_bits + 8 * n_bytes)
    state, count = _stuff_feed(0, head, head_bits)
    return head_bits, crc, state, count


@lru_cache(maxsize=8192)
def stuffed_len_cached(can_id: int, data: bytes, extended: bool, remote: bool, dlc: int | None) -> int:
    """:func:`stuffed_len` with every argument positional and ``data`` as ``bytes`` (the bus model's
    per-frame call: one look-up in a bounded cache of the last 8192 frame contents) [bit times].

    A new content: the header's part from :func:`_frame_head`, then the data bytes' CRC
    contributions, then the data field and CRC sequence through the stuffing automaton."""
    code = _validate(can_id, data, extended, remote, dlc)
    n = len(data)
    head_bits, crc, state, count = _frame_head(can_id, extended, remote, code, n)
    if n:
        crc ^= reduce(xor, map(getitem, _CRC_DATA[n], data))
    _, tail = _stuff_feed(state, int.from_bytes(data, "big") << 15 | crc, 8 * n + 15)
    return head_bits + 8 * n + 15 + count + tail


def stuffed_len(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                dlc: int | None = None) -> int:
    """Length of SOF .. CRC sequence after stuffing [bit times] (cached)."""
    return stuffed_len_cached(can_id, bytes(data), extended, remote, dlc)


def stuff_bits_count(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                     dlc: int | None = None) -> int:
    """Number of stuff bits the frame carries [bit times]."""
    unstuffed = (54 if extended else 34) + 8 * len(data)
    return stuffed_len(can_id, data, extended=extended, remote=remote, dlc=dlc) - unstuffed


def frame_bits(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
               dlc: int | None = None) -> int:
    """Duration of the frame SOF .. end of EOF, stuff bits included, intermission excluded [bit times]."""
    return stuffed_len(can_id, data, extended=extended, remote=remote, dlc=dlc) + TAIL_BITS


def frame_bits_with_ifs(can_id: int, data: bytes = b"", *, extended: bool = False, remote: bool = False,
                        dlc: int | None = None) -> int:
    """:func:`frame_bits` plus the 3-bit intermission: the bus time one frame takes [bit times]."""
    return frame_bits(can_id, data, extended=extended, remote=remote, dlc=dlc) + IFS_BITS


def max_frame_bits_with_ifs(n_bytes: int, *, extended: bool = False) -> int:
    """Worst-case stuffed length incl. intermission (Davis et al. 2007): g + 8n + 13 + floor((g + 8n - 1)/4).

    ``g`` = 34 (standard) or 54 (extended) bits subject to stuffing; an upper bound, not always reached.
    """
    g = 54 if extended else 34
    return g + 8 * n_bytes + 13 + (g + 8 * n_bytes - 1) // 4
