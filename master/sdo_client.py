"""The master's CiA 301 SDO client: expedited, segmented and block upload and download, on asyncio.

Why not python-canopen's ``SdoClient``: it waits for responses on a ``queue.Queue`` with a wall-clock
timeout, from the thread of a python-can ``Notifier``. In lockstep the master's own sleep is what
advances the emulation (each sleep steps the firmware and drains the bus), so a client that blocks
on wall time would stop the very clock that has to produce its answer, and its timeouts would not
be in virtual time. This client never blocks: it sends through ``send``, then awaits the master's
``sleep(poll_s)`` until the receive path has handed it the response through :meth:`SdoClient.on_response`
or ``timeout_s`` of the master's clock ``now()`` have passed. The same code runs in real time, where
``sleep`` is ``asyncio.sleep`` and ``now`` the loop's clock.

Errors:

* the server aborts -> :class:`protocol.sdo.SdoAbortedError` (node, index, sub-index, abort code);
* no response within ``timeout_s`` (per frame exchange) -> the client sends abort 0x05040000 and
  raises :class:`protocol.errors.ProtocolError`;
* a response that does not belong to the transfer (wrong command, index, sub-index, toggle or
  length) -> the client sends an abort (0x05030000 for the toggle, 0x05040001 for a wrong command,
  0x08000000 for the rest) and raises :class:`protocol.errors.ProtocolError`.

Block transfer (:meth:`SdoClient.block_upload`, :meth:`SdoClient.block_download`; CiA 301
7.2.4.3.9 - 7.2.4.3.16): the CRC is always checked (0x05040004 on a mismatch). Upload: a segment
out of sequence (one lost before it) is acknowledged at once with the last one received in order,
and what still arrives of that sub-block is ignored until the server starts again at sequence
number 1. Download: the segments the server's acknowledgement does not name are sent again.

One transfer at a time per client (CiA 301 allows one per SDO channel): calls queue on a lock.
"""

from __future__ import annotations

import asyncio
import struct
from collections import deque
from collections.abc import Awaitable, Callable

from protocol.dictionary import DICTIONARY
from protocol.errors import EncodeError, ProtocolError, SdoTimeoutError
from protocol.od import DataType, Value
from protocol.sdo import (
    ABORT_BLOCK_SIZE,
    ABORT_COMMAND,
    ABORT_CRC,
    ABORT_GENERAL,
    ABORT_LENGTH,
    ABORT_SEQUENCE,
    ABORT_TIMEOUT,
    ABORT_TOGGLE,
    BLOCK_ACK,
    BLOCK_CRC_BIT,
    BLOCK_END,
    BLOCK_INITIATE,
    BLOCK_LAST_BIT,
    BLOCK_MAX_SEGMENTS,
    BLOCK_SIZE_BIT,
    EXPEDITED_BIT,
    LAST_SEGMENT_BIT,
    MAX_SEGMENTED_BYTES,
    SCS_ABORT,
    SCS_BLOCK_DOWNLOAD,
    SCS_BLOCK_UPLOAD,
    SCS_DOWNLOAD_SEGMENT,
    SCS_INITIATE_DOWNLOAD,
    SCS_INITIATE_UPLOAD,
    SCS_UPLOAD_SEGMENT,
    SIZE_BIT,
    TOGGLE_BIT,
    SdoAbortedError,
    abort_frame,
    block_crc,
    block_download_end_request,
    block_download_initiate_request,
    block_end_unused,
    block_segment,
    block_sub_command,
    block_upload_ack,
    block_upload_end_request,
    block_upload_initiate_request,
    block_upload_start_request,
    download_segment_request,
    expedited_size,
    head,
    initiate_download_request,
    initiate_upload_request,
    specifier,
    unused_bytes,
    upload_segment_request,
)

SDO_RX_BASE = 0x600  #: the server receives requests on this + node id
SDO_TX_BASE = 0x580  #: the server answers on this + node id


class _Refused(Exception):
    """A response that breaks the transfer: carries the abort code to send and the reason."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code


class SdoClient:
    """SDO client for one node, driven by the master's sleep and clock."""

    def __init__(self, node_id: int, send: Callable[[int, bytes], None],
                 sleep: Callable[[float], Awaitable[None]], now: Callable[[], float],
                 poll_s: float = 0.0005) -> None:
        if poll_s <= 0:
            raise ValueError(f"poll_s must be positive, got {poll_s}")
        self.node_id = node_id
        self.request_id = SDO_RX_BASE + node_id  #: CAN id the client sends on
        self.response_id = SDO_TX_BASE + node_id  #: CAN id the client's responses come on
        self.poll_s = poll_s  #: how long to sleep between looks for the response [s]
        self._send = send
        self._sleep = sleep
        self._now = now
        self._responses: deque[bytes] = deque()
        self._lock = asyncio.Lock()

    def on_response(self, data: bytes) -> None:
        """Hand over a frame received on 0x580 + node id."""
        self._responses.append(bytes(data))

    # -------------------------------------------------------------- raw bytes
    async def upload(self, index: int, subindex: int = 0, timeout_s: float = 0.1) -> bytes:
        """Read an object's bytes (expedited or segmented, as the server chooses)."""
        async with self._lock:
            return await self._run(index, subindex, self._upload(index, subindex, timeout_s))

    async def download(self, index: int, subindex: int, data: bytes, timeout_s: float = 0.1) -> None:
        """Write an object's bytes: expedited for 1..4 bytes, segmented otherwise."""
        async with self._lock:
            await self._run(index, subindex, self._download(index, subindex, bytes(data), timeout_s))

    async def block_upload(self, index: int, subindex: int = 0, blksize: int = BLOCK_MAX_SEGMENTS,
                           timeout_s: float = 0.1) -> bytes:
        """Read an object's bytes by block upload, ``blksize`` (1..127) segments per sub-block."""
        if not 1 <= blksize <= BLOCK_MAX_SEGMENTS:
            raise ValueError(f"blksize must be 1..{BLOCK_MAX_SEGMENTS}, got {blksize}")
        async with self._lock:
            return await self._run(index, subindex,
                                   self._block_upload(index, subindex, blksize, timeout_s))

    async def block_download(self, index: int, subindex: int, data: bytes,
                             timeout_s: float = 0.1) -> None:
        """Write an object's bytes by block download, in the sub-blocks the server asks for."""
        async with self._lock:
            await self._run(index, subindex,
                            self._block_download(index, subindex, bytes(data), timeout_s))

    # -------------------------------------------------------------- typed values
    async def read(self, index: int, subindex: int = 0, timeout_s: float = 0.1) -> Value:
        """Upload and decode with the dictionary's entry (KeyError if it has none)."""
        entry = DICTIONARY.entry(index, subindex)
        data = await self.upload(index, subindex, timeout_s)
        if entry.data_type is not DataType.VISIBLE_STRING and len(data) != entry.size_bytes:
            raise ProtocolError(
                f"axis {self.node_id}: SDO 0x{index:04X}:{subindex:02X} ({entry.name}) answered "
                f"{len(data)} bytes, expected {entry.size_bytes}")
        return entry.decode(data)

    async def write(self, index: int, subindex: int, value: Value, timeout_s: float = 0.1) -> None:
        """Encode with the dictionary's entry and download (the node checks the range)."""
        entry = DICTIONARY.entry(index, subindex)
        try:
            data = entry.encode(value)
        except (struct.error, ValueError, TypeError) as exc:
            raise EncodeError(
                f"0x{index:04X}:{subindex:02X} ({entry.name}, {entry.data_type.name}) cannot "
                f"hold {value!r}: {exc}") from None
        await self.download(index, subindex, data, timeout_s)

    # -------------------------------------------------------------- transfers
    async def _run(self, index: int, subindex: int, transfer: Awaitable[bytes | None]) -> bytes:
        try:
            result = await transfer
        except _Refused as exc:
            self._send(self.request_id, abort_frame(index, subindex, exc.code))
            raise ProtocolError(f"axis {self.node_id}: SDO 0x{index:04X}:{subindex:02X}: {exc}; "
                                f"aborted with 0x{exc.code:08X}") from None
        return result if result is not None else b""

    async def _upload(self, index: int, subindex: int, timeout_s: float) -> bytes:
        resp = await self._exchange(initiate_upload_request(index, subindex), index, subindex,
                                    timeout_s)
        self._expect(resp, SCS_INITIATE_UPLOAD, index, subindex)
        command = resp[0]
        if command & EXPEDITED_BIT:
            return resp[4:4 + expedited_size(command)]
        size: int | None = struct.unpack_from("<I", resp, 4)[0] if command & SIZE_BIT else None
        value = bytearray()
        toggle = 0
        while True:
            resp = await self._exchange(upload_segment_request(toggle), index, subindex, timeout_s)
            self._expect_segment(resp, SCS_UPLOAD_SEGMENT, toggle)
            value += resp[1:8 - unused_bytes(resp[0])]
            if len(value) > (MAX_SEGMENTED_BYTES if size is None else size):
                raise _Refused(ABORT_LENGTH, f"segments carry more than the {size} bytes announced"
                               if size is not None else f"segments carry more than "
                               f"{MAX_SEGMENTED_BYTES} bytes (no size announced)")
            if resp[0] & LAST_SEGMENT_BIT:
                break
            toggle ^= 1
        if size is not None and len(value) != size:
            raise _Refused(ABORT_LENGTH, f"segments carry {len(value)} bytes, {size} announced")
        return bytes(value)

    async def _download(self, index: int, subindex: int, data: bytes, timeout_s: float) -> None:
        resp = await self._exchange(initiate_download_request(index, subindex, data), index,
                                    subindex, timeout_s)
        self._expect(resp, SCS_INITIATE_DOWNLOAD, index, subindex)
        if 0 < len(data) <= 4:
            return
        toggle = 0
        offset = 0
        while True:
            chunk = data[offset:offset + 7]
            offset += len(chunk)
            last = offset >= len(data)
            resp = await self._exchange(download_segment_request(toggle, chunk, last), index,
                                        subindex, timeout_s)
            self._expect_segment(resp, SCS_DOWNLOAD_SEGMENT, toggle)
            if last:
                return
            toggle ^= 1

    async def _block_upload(self, index: int, subindex: int, blksize: int, timeout_s: float) -> bytes:
        resp = await self._exchange(block_upload_initiate_request(index, subindex, blksize),
                                    index, subindex, timeout_s)
        self._expect(resp, SCS_BLOCK_UPLOAD, index, subindex)
        if block_sub_command(resp[0]) != BLOCK_INITIATE:
            raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to a block upload initiate")
        size: int | None = struct.unpack_from("<I", resp, 4)[0] if resp[0] & BLOCK_SIZE_BIT else None
        value = bytearray()
        self._responses.clear()
        self._send(self.request_id, block_upload_start_request())
        seq = 0  # last sequence number of this sub-block received in order
        resync = False  # after a short acknowledgement: ignore the old sub-block's rest
        while True:
            resp = await self._next_response(index, subindex, timeout_s)
            seqno = resp[0] & ~BLOCK_LAST_BIT & 0xFF
            last = bool(resp[0] & BLOCK_LAST_BIT)
            if resync and seqno != 1:
                continue
            if seqno != seq + 1:  # one went missing: the server repeats from the one after seq
                self._send(self.request_id, block_upload_ack(seq, blksize))
                seq, resync = 0, True
                continue
            resync = False
            seq = seqno
            value += resp[1:8]
            if len(value) > (MAX_SEGMENTED_BYTES if size is None else size) + 6:
                raise _Refused(ABORT_LENGTH, f"segments carry more than the {size} bytes announced")
            if last or seq == blksize:
                self._responses.clear()
                self._send(self.request_id, block_upload_ack(seq, blksize))
                seq = 0
                if last:
                    break
        resp = await self._next_response(index, subindex, timeout_s)
        if specifier(resp[0]) != SCS_BLOCK_UPLOAD or block_sub_command(resp[0]) != BLOCK_END:
            raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to the last sub-block "
                           "(a block upload end expected)")
        unused = block_end_unused(resp[0])
        del value[len(value) - unused:]
        if size is not None and len(value) != size:
            raise _Refused(ABORT_LENGTH, f"segments carry {len(value)} bytes, {size} announced")
        (crc,) = struct.unpack_from("<H", resp, 1)
        if crc != block_crc(bytes(value)):
            raise _Refused(ABORT_CRC, f"CRC 0x{crc:04X} announced, 0x{block_crc(bytes(value)):04X} "
                           "received")
        self._send(self.request_id, block_upload_end_request())
        return bytes(value)

    async def _block_download(self, index: int, subindex: int, data: bytes, timeout_s: float) -> None:
        resp = await self._exchange(block_download_initiate_request(index, subindex, len(data)),
                                    index, subindex, timeout_s)
        self._expect(resp, SCS_BLOCK_DOWNLOAD, index, subindex)
        if block_sub_command(resp[0]) != BLOCK_INITIATE:
            raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to a block download initiate")
        crc = bool(resp[0] & BLOCK_CRC_BIT)
        chunks = [data[k:k + 7] for k in range(0, len(data), 7)] or [b""]
        pos = 0  # chunks the server has confirmed
        blksize = resp[4]
        while pos < len(chunks):
            if not 1 <= blksize <= BLOCK_MAX_SEGMENTS:
                raise _Refused(ABORT_BLOCK_SIZE, f"the server asks for sub-blocks of {blksize}")
            block = chunks[pos:pos + blksize]
            for seq, chunk in enumerate(block[:-1], start=1):
                self._send(self.request_id, block_segment(seq, chunk, False))
            last = pos + len(block) == len(chunks)
            resp = await self._exchange(block_segment(len(block), block[-1], last), index,
                                        subindex, timeout_s)
            if specifier(resp[0]) != SCS_BLOCK_DOWNLOAD or block_sub_command(resp[0]) != BLOCK_ACK:
                raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to a sub-block "
                               "(a block acknowledgement expected)")
            ackseq, blksize = resp[1], resp[2]
            if ackseq > len(block):
                raise _Refused(ABORT_SEQUENCE, f"acknowledges {ackseq} of {len(block)} segments")
            pos += ackseq
        unused = 7 - len(chunks[-1])
        resp = await self._exchange(block_download_end_request(unused, block_crc(data) if crc else 0),
                                    index, subindex, timeout_s)
        if specifier(resp[0]) != SCS_BLOCK_DOWNLOAD or block_sub_command(resp[0]) != BLOCK_END:
            raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to a block download end")

    async def _next_response(self, index: int, subindex: int, timeout_s: float) -> bytes:
        """The next frame received (a block's segment or end), within timeout_s."""
        start = self._now()
        while not self._responses:
            if self._now() - start >= timeout_s:
                self._send(self.request_id, abort_frame(index, subindex, ABORT_TIMEOUT))
                raise SdoTimeoutError(
                    f"axis {self.node_id}: no SDO block segment for 0x{index:04X}:{subindex:02X} "
                    f"within {timeout_s * 1e3:g} ms; aborted with 0x{ABORT_TIMEOUT:08X}")
            await self._sleep(self.poll_s)
        resp = self._responses.popleft()
        if len(resp) != 8:
            raise _Refused(ABORT_GENERAL, f"a response of {len(resp)} bytes, not 8")
        if resp[0] == 0x80:  # sequence number 0 is no segment: the server's abort
            (code,) = struct.unpack_from("<I", resp, 4)
            raise SdoAbortedError(self.node_id, index, subindex, code)
        return resp

    async def _exchange(self, request: bytes, index: int, subindex: int, timeout_s: float) -> bytes:
        """Send one request and await its response; a server abort raises SdoAbortedError."""
        self._responses.clear()  # anything older belongs to no transfer of ours
        self._send(self.request_id, request)
        start = self._now()
        while not self._responses:
            if self._now() - start >= timeout_s:
                self._send(self.request_id, abort_frame(index, subindex, ABORT_TIMEOUT))
                raise SdoTimeoutError(
                    f"axis {self.node_id}: no SDO response for 0x{index:04X}:{subindex:02X} within "
                    f"{timeout_s * 1e3:g} ms; aborted with 0x{ABORT_TIMEOUT:08X}")
            await self._sleep(self.poll_s)
        resp = self._responses.popleft()
        if len(resp) != 8:
            raise _Refused(ABORT_GENERAL, f"a response of {len(resp)} bytes, not 8")
        if specifier(resp[0]) == SCS_ABORT:
            (code,) = struct.unpack_from("<I", resp, 4)
            raise SdoAbortedError(self.node_id, index, subindex, code)
        return resp

    @staticmethod
    def _expect(resp: bytes, scs: int, index: int, subindex: int) -> None:
        """An initiate response must have the command and name the object requested."""
        if specifier(resp[0]) != scs:
            raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to an initiate (scs {scs} expected)")
        _, r_index, r_sub = head(resp)
        if (r_index, r_sub) != (index, subindex):
            raise _Refused(ABORT_GENERAL, f"the response names 0x{r_index:04X}:{r_sub:02X}")

    @staticmethod
    def _expect_segment(resp: bytes, scs: int, toggle: int) -> None:
        """A segment response must have the command and the toggle bit of its request."""
        if specifier(resp[0]) != scs:
            raise _Refused(ABORT_COMMAND, f"response 0x{resp[0]:02X} to a segment (scs {scs} expected)")
        if (1 if resp[0] & TOGGLE_BIT else 0) != toggle:
            raise _Refused(ABORT_TOGGLE, f"segment response with toggle {1 - toggle}, {toggle} expected")
