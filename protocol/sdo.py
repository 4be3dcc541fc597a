"""CiA 301 SDO: command specifiers, abort codes, and byte-exact frame builders for both ends.

Every SDO frame has 8 data bytes: a command byte, the index (u16, little-endian), the sub-index
(u8) and 4 bytes of data. The client (master) sends on 0x600 + node, the server (axis) answers on
0x580 + node. Expedited transfers carry up to 4 bytes in the initiate frames; longer values go in
7-byte segments with a toggle bit. Block transfer (CiA 301 7.2.4.3.9 - 7.2.4.3.16) moves up to
127 segments per sub-block, each numbered by a sequence number (1..127, bit 7 = last segment), each
sub-block acknowledged with the last sequence number received in order (the sender repeats the
rest), and checks the whole value with a CRC-16 (:func:`block_crc`).
"""

from __future__ import annotations

import struct

from protocol.errors import IcddrError

#: Client command specifiers (bits 7..5 of the request's command byte).
CCS_DOWNLOAD_SEGMENT = 0
CCS_INITIATE_DOWNLOAD = 1
CCS_INITIATE_UPLOAD = 2
CCS_UPLOAD_SEGMENT = 3
CCS_ABORT = 4
CCS_BLOCK_UPLOAD = 5
CCS_BLOCK_DOWNLOAD = 6
#: Server command specifiers (bits 7..5 of the response's command byte).
SCS_UPLOAD_SEGMENT = 0
SCS_DOWNLOAD_SEGMENT = 1
SCS_INITIATE_UPLOAD = 2
SCS_INITIATE_DOWNLOAD = 3
SCS_ABORT = 4
SCS_BLOCK_DOWNLOAD = 5
SCS_BLOCK_UPLOAD = 6

#: Bits of the command byte below the specifier.
TOGGLE_BIT = 0x10  #: t, segment frames
EXPEDITED_BIT = 0x02  #: e, initiate frames
SIZE_BIT = 0x01  #: s, initiate frames: the size is indicated
LAST_SEGMENT_BIT = 0x01  #: c, segment frames: no more segments follow

#: Block transfer: the sub-command (bits 1..0 of a block frame's command byte; CiA 301 cs / ss).
BLOCK_INITIATE = 0  #: initiate request and its response
BLOCK_END = 1  #: end request and its response
BLOCK_ACK = 2  #: sub-block acknowledgement (upload: the client's; download: the server's)
BLOCK_START = 3  #: block upload: the client's "start sending"
BLOCK_CRC_BIT = 0x04  #: cc / sc, initiate frames: this end checks the CRC
BLOCK_SIZE_BIT = 0x02  #: s, block initiate frames: the size is indicated
BLOCK_LAST_BIT = 0x80  #: c, block segment frames: no more segments follow
#: Sequence numbers of a sub-block run 1..blksize; blksize is 1..127 (CiA 301 7.2.4.3.9).
BLOCK_MAX_SEGMENTS = 127


def block_crc(data: bytes, crc: int = 0) -> int:
    """CRC-16 of a block transfer's data (CiA 301 7.2.4.3.16): CCITT polynomial x^16 + x^12 + x^5 + 1
    (0x1021), initial value 0, no reflection, no final XOR (the "XMODEM" variant).

    Over the value's data bytes only (not the padding of the last segment). Feeding the value in
    pieces gives the same result as one call: ``block_crc(b, block_crc(a)) == block_crc(a + b)``.
    """
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
        crc &= 0xFFFF
    return crc


def block_segment(seqno: int, chunk: bytes, last: bool) -> bytes:
    """One block segment (either direction): seqno 1..127, bit 7 = last; 7 data bytes, padded."""
    return bytes([seqno | (BLOCK_LAST_BIT if last else 0)]) + chunk.ljust(7, b"\x00")


def block_sub_command(command: int) -> int:
    """cs / ss of a block frame: :data:`BLOCK_INITIATE` .. :data:`BLOCK_START`.

    Two bits (1..0) where the specifier is 5 (the client's block upload frames, the server's block
    download responses); one bit (0) where it is 6 (the client's block download frames, the
    server's block upload responses), whose bit 1 is s (size indicated) in an initiate.
    """
    return command & (0x03 if command >> 5 == 5 else 0x01)


def block_end_unused(command: int) -> int:
    """n of a block end frame: bytes of the last segment that carry no data (0..7)."""
    return (command >> 2) & 0x7


def specifier(command: int) -> int:
    """The command specifier (ccs or scs) of a command byte."""
    return command >> 5


def unused_bytes(command: int) -> int:
    """n of a segment frame: how many of the 7 data bytes carry no data."""
    return (command >> 1) & 0x7


def expedited_size(command: int) -> int:
    """Data bytes of an expedited initiate frame: 4 - n if the size is indicated, else 4."""
    return 4 - ((command >> 2) & 0x3) if command & SIZE_BIT else 4


ABORT_TOGGLE = 0x0503_0000
ABORT_TIMEOUT = 0x0504_0000
ABORT_COMMAND = 0x0504_0001
ABORT_BLOCK_SIZE = 0x0504_0002
ABORT_SEQUENCE = 0x0504_0003
ABORT_CRC = 0x0504_0004
ABORT_OUT_OF_MEMORY = 0x0504_0005
ABORT_WRITE_ONLY = 0x0601_0001
ABORT_READ_ONLY = 0x0601_0002
ABORT_NO_OBJECT = 0x0602_0000
ABORT_LENGTH = 0x0607_0010
ABORT_LENGTH_HIGH = 0x0607_0012
ABORT_LENGTH_LOW = 0x0607_0013
ABORT_NOT_MAPPABLE = 0x0604_0041
ABORT_PDO_LENGTH = 0x0604_0042
ABORT_INCOMPATIBLE = 0x0604_0043
ABORT_NO_SUBINDEX = 0x0609_0011
ABORT_RANGE = 0x0609_0030
ABORT_RANGE_HIGH = 0x0609_0031
ABORT_RANGE_LOW = 0x0609_0032
ABORT_GENERAL = 0x0800_0000
ABORT_DEVICE_STATE = 0x0800_0022

#: CiA 301 abort codes the node uses, with their meaning.
ABORT_CODES: dict[int, str] = {
    ABORT_TOGGLE: "toggle bit not alternated",
    ABORT_TIMEOUT: "SDO protocol timed out",
    ABORT_COMMAND: "client/server command specifier not valid or unknown",
    ABORT_BLOCK_SIZE: "invalid block size (block mode only)",
    ABORT_SEQUENCE: "invalid sequence number (block mode only)",
    ABORT_CRC: "CRC error (block mode only)",
    ABORT_OUT_OF_MEMORY: "out of memory",
    ABORT_WRITE_ONLY: "attempt to read a write only object",
    ABORT_READ_ONLY: "attempt to write a read only object",
    ABORT_NO_OBJECT: "object does not exist in the object dictionary",
    ABORT_LENGTH: "data type does not match, length of service parameter does not match",
    ABORT_LENGTH_HIGH: "data type does not match, length of service parameter too high",
    ABORT_LENGTH_LOW: "data type does not match, length of service parameter too low",
    ABORT_NOT_MAPPABLE: "object cannot be mapped to the PDO",
    ABORT_PDO_LENGTH: "the number and length of the objects to be mapped would exceed PDO length",
    ABORT_INCOMPATIBLE: "general parameter incompatibility reason",
    ABORT_NO_SUBINDEX: "sub-index does not exist",
    ABORT_RANGE: "invalid value for parameter",
    ABORT_RANGE_HIGH: "value of parameter written too high",
    ABORT_RANGE_LOW: "value of parameter written too low",
    ABORT_GENERAL: "general error",
    ABORT_DEVICE_STATE: "data cannot be transferred or stored because of the present device state",
}


#: Largest value a segmented transfer may carry [bytes]; a longer one is refused with
#: :data:`ABORT_OUT_OF_MEMORY` (the longest object, the device name, has 43 bytes).
MAX_SEGMENTED_BYTES = 1024


def describe_abort(code: int) -> str:
    return ABORT_CODES.get(code, "unknown abort code")


class SdoAbort(IcddrError):
    """Raised inside the node to refuse an SDO access; carries the CiA 301 abort code."""

    def __init__(self, code: int) -> None:
        self.code = code
        super().__init__(f"SDO abort 0x{code:08X} ({describe_abort(code)})")


class SdoAbortedError(IcddrError):
    """Raised in the master when a node's SDO server aborted a transfer."""

    def __init__(self, node_id: int, index: int, subindex: int, code: int) -> None:
        self.node_id = node_id  #: the node whose server aborted
        self.index = index  #: object index of the transfer
        self.subindex = subindex  #: sub-index of the transfer
        self.code = code  #: CiA 301 abort code
        super().__init__(
            f"axis {node_id}: SDO 0x{index:04X}:{subindex:02X} aborted with 0x{code:08X} "
            f"({describe_abort(code)})"
        )


_HEAD = struct.Struct("<BHB")


def head(data: bytes) -> tuple[int, int, int]:
    """(command byte, index, sub-index) of an 8-byte SDO frame."""
    return _HEAD.unpack_from(data, 0)


def _frame(cmd: int, index: int, subindex: int, payload: bytes = b"") -> bytes:
    return _HEAD.pack(cmd, index, subindex) + payload.ljust(4, b"\x00")


# ----------------------------------------------------------------------------- server -> client
def initiate_upload_response(index: int, subindex: int, value: bytes) -> bytes:
    """Expedited (1..4 bytes, size indicated) or the start of a segmented upload (size in data).

    An empty value cannot travel expedited (n counts at most 3 unused bytes): it is announced as a
    segmented upload of size 0.
    """
    n = len(value)
    if 0 < n <= 4:
        return _frame(0x43 | ((4 - n) << 2), index, subindex, value)
    return _frame(0x41, index, subindex, struct.pack("<I", n))


def upload_segment_response(toggle: int, chunk: bytes, last: bool) -> bytes:
    """One segment of up to 7 bytes; n = unused bytes, c = last segment."""
    n = 7 - len(chunk)
    return bytes([(toggle << 4) | (n << 1) | int(last)]) + chunk.ljust(7, b"\x00")


def initiate_download_response(index: int, subindex: int) -> bytes:
    return _frame(0x60, index, subindex)


def download_segment_response(toggle: int) -> bytes:
    return bytes([0x20 | (toggle << 4)]) + bytes(7)


def block_upload_initiate_response(index: int, subindex: int, size: int) -> bytes:
    """Block upload accepted: scs 6, sc (the server checks the CRC), s (size indicated)."""
    return _frame(0xC0 | BLOCK_CRC_BIT | BLOCK_SIZE_BIT, index, subindex, struct.pack("<I", size))


def block_upload_end_response(unused: int, crc: int) -> bytes:
    """The server's end of a block upload: n unused bytes of the last segment, the CRC."""
    return bytes([0xC0 | (unused << 2) | BLOCK_END]) + struct.pack("<H", crc) + bytes(5)


def block_download_initiate_response(index: int, subindex: int, blksize: int) -> bytes:
    """Block download accepted: scs 5, sc (the server checks the CRC), the block size it takes."""
    return _frame(0xA0 | BLOCK_CRC_BIT, index, subindex, bytes([blksize]))


def block_download_ack(ackseq: int, blksize: int) -> bytes:
    """The server's sub-block acknowledgement: last in-order sequence number, next block size."""
    return bytes([0xA0 | BLOCK_ACK, ackseq, blksize]) + bytes(5)


def block_download_end_response() -> bytes:
    return bytes([0xA0 | BLOCK_END]) + bytes(7)


def abort_frame(index: int, subindex: int, code: int) -> bytes:
    return _frame(0x80, index, subindex, struct.pack("<I", code))


# ----------------------------------------------------------------------------- client -> server
def initiate_upload_request(index: int, subindex: int) -> bytes:
    return _frame(0x40, index, subindex)


def upload_segment_request(toggle: int) -> bytes:
    return bytes([0x60 | (toggle << 4)]) + bytes(7)


def initiate_download_request(index: int, subindex: int, value: bytes) -> bytes:
    """Expedited with size (1..4 bytes) or segmented with the size in the data bytes (also empty)."""
    n = len(value)
    if 0 < n <= 4:
        return _frame(0x23 | ((4 - n) << 2), index, subindex, value)
    return _frame(0x21, index, subindex, struct.pack("<I", n))


def download_segment_request(toggle: int, chunk: bytes, last: bool) -> bytes:
    n = 7 - len(chunk)
    return bytes([(toggle << 4) | (n << 1) | int(last)]) + chunk.ljust(7, b"\x00")


def block_upload_initiate_request(index: int, subindex: int, blksize: int, pst: int = 0) -> bytes:
    """Block upload: ccs 5, cc (the client checks the CRC), block size, protocol switch threshold."""
    return _frame(0xA0 | BLOCK_CRC_BIT, index, subindex, bytes([blksize, pst]))


def block_upload_start_request() -> bytes:
    return bytes([0xA0 | BLOCK_START]) + bytes(7)


def block_upload_ack(ackseq: int, blksize: int) -> bytes:
    """The client's sub-block acknowledgement: last in-order sequence number, next block size."""
    return bytes([0xA0 | BLOCK_ACK, ackseq, blksize]) + bytes(5)


def block_upload_end_request() -> bytes:
    return bytes([0xA0 | BLOCK_END]) + bytes(7)


def block_download_initiate_request(index: int, subindex: int, size: int) -> bytes:
    """Block download: ccs 6, cc (the client checks the CRC), s (size indicated), the size."""
    return _frame(0xC0 | BLOCK_CRC_BIT | BLOCK_SIZE_BIT, index, subindex, struct.pack("<I", size))


def block_download_end_request(unused: int, crc: int) -> bytes:
    """The client's end of a block download: n unused bytes of the last segment, the CRC."""
    return bytes([0xC0 | (unused << 2) | BLOCK_END]) + struct.pack("<H", crc) + bytes(5)
