"""The CiA 301 SDO server of one node: request frames in, response frames out, in MSRC ticks.

Pure: no bus, no clock of its own. The firmware hands every frame received on 0x600 + node id to
:meth:`SdoServer.on_request` with the tick it arrived at, calls :meth:`SdoServer.poll` every cycle,
and transmits what the server passes to ``send(can_id, data)`` (0x580 + node id, always 8 bytes).
What may be read or written, and with which abort code a request is refused, is the object store's
decision (:meth:`axis_fw.objects.ObjectStore.sdo_read` / ``sdo_write``); the server only moves the
bytes.

Supported: expedited, segmented and block upload and download (CiA 301 7.2.4.3). Block transfer:

* download: the server asks for sub-blocks of :data:`BLOCK_DOWNLOAD_BLKSIZE` segments (half the
  receive mailbox, so a sub-block sent back to back never overflows it); a segment out of sequence
  (lost, or its sequence number corrupted) and every one after it in the sub-block is ignored, and
  the acknowledgement at the sub-block's end (its last sequence number, or the last segment) names
  the last one received in order, so the client repeats the rest. The CRC (if the client checks it
  too) and the size (if indicated) are checked at the end (0x05040004 / 0x06070010);
* upload: the client's block size (1..127, else 0x05040002) is used; the segments leave
  :data:`BLOCK_UPLOAD_SEGMENTS_PER_POLL` per cycle (from :meth:`SdoServer.poll`, so a sub-block
  does not hold the node's PDOs back on the bus); an acknowledgement naming fewer segments than
  were sent makes the server resend from the first one missing (one naming more is refused with
  0x05040003). With a protocol switch threshold (pst > 0) and a value of at most pst bytes, the
  server answers as to a normal upload (CiA 301: the "protocol switch").

Rules where CiA 301 leaves a choice:

* A new initiate (upload, download, block or unknown command) while a transfer is in progress
  *replaces* it (during a block download's sub-block every frame is a segment): the old transfer
  is dropped without an abort frame (its client has given up on it, and one abort plus one
  response on the same channel would confuse the new client).
* An expedited download without size indicated (e=1, s=0) carries the object's size (at most 4).
* A segmented download whose segments add up to more or fewer bytes than its initiate indicated is
  aborted with 0x06070010; whether the value's length fits the object is the store's abort
  (0x06070012 / 0x06070013), given when the last segment arrives.
* A segment request with no transfer in progress is aborted with 0x05040001 naming 0x0000:00; one
  of the wrong kind (an upload segment during a download) with 0x05040001 naming the transfer.
* An abort from the client drops the transfer, whichever index it names, and is not answered.
* A frame that is not 8 bytes long is malformed: nothing is sent, the transfer (if any) stays, and
  :meth:`SdoServer.on_request` returns False so the firmware can count it.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from axis_fw.mailbox import MAILBOX_DEPTH
from axis_fw.objects import ObjectStore
from protocol import sdo

SDO_RX_BASE = 0x600  #: requests arrive on this + node id
SDO_TX_BASE = 0x580  #: responses leave on this + node id
#: Segments per sub-block the server asks for in a block download: half the receive mailbox, so a
#: whole sub-block sent back to back fits beside the other slow-box traffic [segments]
BLOCK_DOWNLOAD_BLKSIZE = MAILBOX_DEPTH // 2
#: Segments of a block upload sent per poll (one poll per 16-slice cycle): 2 frames of ~0.13 ms
#: in a 0.67 ms cycle at 1 Mbit/s, so the node's PDOs still find the bus [segments]
BLOCK_UPLOAD_SEGMENTS_PER_POLL = 2


@dataclass
class SdoServerStats:
    """Counters since boot."""

    requests: int = 0  #: frames handed to on_request (malformed ones included)
    malformed: int = 0  #: frames not 8 bytes long (ignored)
    uploads: int = 0  #: uploads completed
    downloads: int = 0  #: downloads completed
    aborts_sent: int = 0  #: refusals, timeouts included
    aborts_received: int = 0  #: transfers the client aborted
    timeouts: int = 0  #: segmented transfers abandoned by the client (aborted 0x05040000)
    replaced: int = 0  #: segmented transfers dropped by a new initiate
    block_uploads: int = 0  #: block uploads completed (in uploads too)
    block_downloads: int = 0  #: block downloads completed (in downloads too)
    block_retransmits: int = 0  #: sub-blocks acknowledged short (the rest sent again)
    block_out_of_sequence: int = 0  #: block download segments ignored as out of sequence


@dataclass
class _Transfer:
    """A segmented transfer in progress."""

    upload: bool  #: True: server -> client
    index: int
    subindex: int
    buffer: bytearray  #: upload: bytes still to send; download: bytes received so far
    size: int | None  #: download: the size the client indicated (None: not indicated)
    toggle: int  #: the toggle bit the next segment request must carry (0 or 1)
    last_tick: int  #: tick of the last request of this transfer [MSRC ticks]


@dataclass
class _Block:
    """A block transfer in progress."""

    upload: bool  #: True: server -> client
    index: int
    subindex: int
    data: bytearray  #: upload: the value; download: the bytes received in order so far
    size: int | None  #: download: the size the client indicated (None: not indicated)
    crc: bool  #: the client checks the CRC too (its cc bit)
    blksize: int  #: segments in the present sub-block (at most)
    phase: str  #: "initiated", "sending", "ack" (upload); "receiving", "end" (download); "done"
    last_tick: int  #: tick of the last frame of this transfer [MSRC ticks]
    start: int = 0  #: upload: byte offset of the present sub-block's first segment
    seq: int = 0  #: upload: segments of the sub-block sent; download: last in order received
    broken: bool = False  #: download: a segment of this sub-block came out of sequence

    @property
    def segments(self) -> int:
        """Upload: segments the whole value takes (an empty value takes one) [segments]."""
        return max(1, -(-len(self.data) // 7))


class SdoServer:
    """CiA 301 SDO server (expedited and segmented) of one node, over its object store."""

    def __init__(self, node_id: int, store: ObjectStore, send: Callable[[int, bytes], None],
                 timeout_ticks: int = 24000) -> None:
        if timeout_ticks <= 0:
            raise ValueError(f"timeout_ticks must be positive, got {timeout_ticks}")
        self.node_id = node_id
        self.store = store
        self._send = send
        self.tx_id = SDO_TX_BASE + node_id  #: CAN id of the responses
        #: a segmented transfer silent this long is aborted by poll() [MSRC ticks]
        self.timeout_ticks = timeout_ticks
        self.stats = SdoServerStats()
        self._transfer: _Transfer | None = None
        self._block: _Block | None = None

    @property
    def busy(self) -> bool:
        """A segmented or block transfer is in progress."""
        return self._transfer is not None or self._block is not None

    # -------------------------------------------------------------- entry points
    def on_request(self, data: bytes, now: int) -> bool:
        """Handle one request frame received at tick ``now``; False if it was malformed.

        Never raises: every refusal becomes an abort frame; an unexpected error in the store
        becomes abort 0x08000000 (general error).
        """
        self.stats.requests += 1
        if len(data) != 8:
            self.stats.malformed += 1
            return False
        data = bytes(data)
        b = self._block
        if b is not None and not b.upload and b.phase == "receiving" and data[0] != 0x80:
            self._on_block_segment(b, data, now)  # 0x80 (sequence number 0) is the client's abort
            return True
        ccs = sdo.specifier(data[0])
        if ccs in (sdo.CCS_DOWNLOAD_SEGMENT, sdo.CCS_UPLOAD_SEGMENT):
            self._on_segment(ccs, data, now)
        elif ccs == sdo.CCS_ABORT:
            if self.busy:
                self.stats.aborts_received += 1
            self._transfer = None
            self._block = None
        elif (ccs in (sdo.CCS_BLOCK_UPLOAD, sdo.CCS_BLOCK_DOWNLOAD)
              and sdo.block_sub_command(data[0]) != sdo.BLOCK_INITIATE):
            self._on_block_request(ccs, data, now)
        else:
            if self.busy:
                self.stats.replaced += 1
                self._transfer = None
                self._block = None
            _, index, subindex = sdo.head(data)
            if ccs == sdo.CCS_INITIATE_UPLOAD:
                self._guarded(index, subindex, lambda: self._initiate_upload(index, subindex, now))
            elif ccs == sdo.CCS_INITIATE_DOWNLOAD:
                self._guarded(index, subindex,
                              lambda: self._initiate_download(data, index, subindex, now))
            elif ccs == sdo.CCS_BLOCK_UPLOAD:
                self._guarded(index, subindex,
                              lambda: self._initiate_block_upload(data, index, subindex, now))
            elif ccs == sdo.CCS_BLOCK_DOWNLOAD:
                self._guarded(index, subindex,
                              lambda: self._initiate_block_download(data, index, subindex, now))
            else:  # 7, which CiA 301 does not define
                self._abort(index, subindex, sdo.ABORT_COMMAND)
        return True

    def poll(self, now: int) -> None:
        """Send a block upload's next segments; abort (0x05040000) a transfer whose client has
        been silent timeout_ticks."""
        b = self._block
        if b is not None:
            if b.phase == "sending":
                self._send_block_segments(b, now)
            elif now - b.last_tick >= self.timeout_ticks:
                self._block = None
                self.stats.timeouts += 1
                self._abort(b.index, b.subindex, sdo.ABORT_TIMEOUT)
            return
        t = self._transfer
        if t is not None and now - t.last_tick >= self.timeout_ticks:
            self._transfer = None
            self.stats.timeouts += 1
            self._abort(t.index, t.subindex, sdo.ABORT_TIMEOUT)

    # -------------------------------------------------------------- initiate
    def _initiate_upload(self, index: int, subindex: int, now: int) -> None:
        value = self.store.sdo_read(index, subindex)
        if len(value) > sdo.MAX_SEGMENTED_BYTES:
            raise sdo.SdoAbort(sdo.ABORT_OUT_OF_MEMORY)
        self._respond(sdo.initiate_upload_response(index, subindex, value))
        if 0 < len(value) <= 4:
            self.stats.uploads += 1
        else:
            self._transfer = _Transfer(True, index, subindex, bytearray(value), len(value), 0, now)

    def _initiate_download(self, data: bytes, index: int, subindex: int, now: int) -> None:
        command = data[0]
        if command & sdo.EXPEDITED_BIT:
            if command & sdo.SIZE_BIT:
                n = sdo.expedited_size(command)
            else:
                n = min(self.store.entry(index, subindex).size_bytes, 4)
            self.store.sdo_write(index, subindex, data[4:4 + n])
            self.stats.downloads += 1
            self._respond(sdo.initiate_download_response(index, subindex))
            return
        # segmented: refuse a missing or read-only object now rather than after the last segment;
        # the value's length against the object is the store's check, at the end
        entry = self.store.entry(index, subindex)
        if not entry.access.writable:
            raise sdo.SdoAbort(sdo.ABORT_READ_ONLY)
        size: int | None = None
        if command & sdo.SIZE_BIT:
            (size,) = struct.unpack_from("<I", data, 4)
            if size > sdo.MAX_SEGMENTED_BYTES:
                raise sdo.SdoAbort(sdo.ABORT_OUT_OF_MEMORY)
        self._transfer = _Transfer(False, index, subindex, bytearray(), size, 0, now)
        self._respond(sdo.initiate_download_response(index, subindex))

    def _initiate_block_upload(self, data: bytes, index: int, subindex: int, now: int) -> None:
        blksize, pst = data[4], data[5]
        if not 1 <= blksize <= sdo.BLOCK_MAX_SEGMENTS:
            raise sdo.SdoAbort(sdo.ABORT_BLOCK_SIZE)
        value = self.store.sdo_read(index, subindex)
        if len(value) > sdo.MAX_SEGMENTED_BYTES:
            raise sdo.SdoAbort(sdo.ABORT_OUT_OF_MEMORY)
        if 0 < pst and len(value) <= pst:  # the protocol switch: answer as to a normal upload
            self._initiate_upload(index, subindex, now)
            return
        self._block = _Block(True, index, subindex, bytearray(value), len(value),
                             bool(data[0] & sdo.BLOCK_CRC_BIT), blksize, "initiated", now)
        self._respond(sdo.block_upload_initiate_response(index, subindex, len(value)))

    def _initiate_block_download(self, data: bytes, index: int, subindex: int, now: int) -> None:
        entry = self.store.entry(index, subindex)
        if not entry.access.writable:
            raise sdo.SdoAbort(sdo.ABORT_READ_ONLY)
        size: int | None = None
        if data[0] & sdo.BLOCK_SIZE_BIT:
            (size,) = struct.unpack_from("<I", data, 4)
            if size > sdo.MAX_SEGMENTED_BYTES:
                raise sdo.SdoAbort(sdo.ABORT_OUT_OF_MEMORY)
        self._block = _Block(False, index, subindex, bytearray(), size,
                             bool(data[0] & sdo.BLOCK_CRC_BIT), BLOCK_DOWNLOAD_BLKSIZE, "receiving", now)
        self._respond(sdo.block_download_initiate_response(index, subindex, BLOCK_DOWNLOAD_BLKSIZE))

    # -------------------------------------------------------------- block transfer
    def _on_block_request(self, ccs: int, data: bytes, now: int) -> None:
        """A block frame other than an initiate: upload start, ack, end; download end."""
        b = self._block
        cs = sdo.block_sub_command(data[0])
        if b is None:
            self._abort(0, 0, sdo.ABORT_COMMAND)
            return
        b.last_tick = now
        if ccs == sdo.CCS_BLOCK_UPLOAD and b.upload:
            if cs == sdo.BLOCK_START and b.phase == "initiated":
                b.phase, b.start, b.seq = "sending", 0, 0
                return
            if cs == sdo.BLOCK_ACK and b.phase in ("sending", "ack"):
                self._on_block_upload_ack(b, data[1], data[2])
                return
            if cs == sdo.BLOCK_END and b.phase == "done":
                self._block = None
                self.stats.uploads += 1
                self.stats.block_uploads += 1
                return
        elif ccs == sdo.CCS_BLOCK_DOWNLOAD and not b.upload and cs == sdo.BLOCK_END and b.phase == "end":
            self._end_block_download(b, data)
            return
        self._block = None
        self._abort(b.index, b.subindex, sdo.ABORT_COMMAND)

    def _send_block_segments(self, b: _Block, now: int) -> None:
        """Up to BLOCK_UPLOAD_SEGMENTS_PER_POLL segments of the present sub-block."""
        b.last_tick = now
        for _ in range(BLOCK_UPLOAD_SEGMENTS_PER_POLL):
            b.seq += 1
            offset = b.start + 7 * (b.seq - 1)
            last = offset + 7 >= len(b.data)
            self._respond(sdo.block_segment(b.seq, bytes(b.data[offset:offset + 7]), last))
            if last or b.seq == b.blksize:
                b.phase = "ack"
                return

    def _on_block_upload_ack(self, b: _Block, ackseq: int, blksize: int) -> None:
        """The client's acknowledgement: go on after the last segment it has; end after the last."""
        if ackseq > b.seq:
            self._block = None
            self._abort(b.index, b.subindex, sdo.ABORT_SEQUENCE)
            return
        if ackseq < b.seq:
            self.stats.block_retransmits += 1
        b.start += 7 * ackseq
        if b.start >= 7 * b.segments:  # the last segment is confirmed
            unused = 7 * b.segments - len(b.data)
            b.phase = "done"
            self._respond(sdo.block_upload_end_response(unused, sdo.block_crc(bytes(b.data)) if b.crc else 0))
            return
        if not 1 <= blksize <= sdo.BLOCK_MAX_SEGMENTS:
            self._block = None
            self._abort(b.index, b.subindex, sdo.ABORT_BLOCK_SIZE)
            return
        b.blksize, b.seq, b.phase = blksize, 0, "sending"

    def _on_block_segment(self, b: _Block, data: bytes, now: int) -> None:
        """One segment of a block download's sub-block; the acknowledgement at its end."""
        b.last_tick = now
        seqno = data[0] & ~sdo.BLOCK_LAST_BIT & 0xFF
        last = bool(data[0] & sdo.BLOCK_LAST_BIT)
        if not b.broken and seqno == b.seq + 1:
            b.data += data[1:8]
            b.seq = seqno
            if len(b.data) > (sdo.MAX_SEGMENTED_BYTES if b.size is None else b.size) + 6:
                self._block = None
                self._abort(b.index, b.subindex,
                            sdo.ABORT_OUT_OF_MEMORY if b.size is None else sdo.ABORT_LENGTH)
                return
        else:
            b.broken = True
            self.stats.block_out_of_sequence += 1
        if seqno >= b.blksize or last:
            if b.broken:
                self.stats.block_retransmits += 1
            elif last:
                b.phase = "end"
            self._respond(sdo.block_download_ack(b.seq, BLOCK_DOWNLOAD_BLKSIZE))
            b.seq, b.broken, b.blksize = 0, False, BLOCK_DOWNLOAD_BLKSIZE

    def _end_block_download(self, b: _Block, data: bytes) -> None:
        """The client's end: drop the unused bytes, check size and CRC, write the value."""
        self._block = None
        unused = sdo.block_end_unused(data[0])
        if unused > len(b.data):
            self._abort(b.index, b.subindex, sdo.ABORT_LENGTH)
            return
        value = bytes(b.data[:len(b.data) - unused])
        if b.size is not None and len(value) != b.size:
            self._abort(b.index, b.subindex, sdo.ABORT_LENGTH)
            return
        if b.crc and struct.unpack_from("<H", data, 1)[0] != sdo.block_crc(value):
            self._abort(b.index, b.subindex, sdo.ABORT_CRC)
            return
        if self._guarded(b.index, b.subindex, lambda: self.store.sdo_write(b.index, b.subindex, value)):
            self.stats.downloads += 1
            self.stats.block_downloads += 1
            self._respond(sdo.block_download_end_response())

    # -------------------------------------------------------------- segments
    def _on_segment(self, ccs: int, data: bytes, now: int) -> None:
        t = self._transfer
        if t is None:
            b, self._block = self._block, None
            self._abort(*((b.index, b.subindex) if b is not None else (0, 0)), sdo.ABORT_COMMAND)
            return
        self._transfer = None  # put back below if the transfer goes on
        if t.upload != (ccs == sdo.CCS_UPLOAD_SEGMENT):
            self._abort(t.index, t.subindex, sdo.ABORT_COMMAND)
            return
        toggle = 1 if data[0] & sdo.TOGGLE_BIT else 0
        if toggle != t.toggle:
            self._abort(t.index, t.subindex, sdo.ABORT_TOGGLE)
            return
        t.last_tick = now
        t.toggle ^= 1
        if t.upload:
            chunk = bytes(t.buffer[:7])
            del t.buffer[:7]
            last = not t.buffer
            self._respond(sdo.upload_segment_response(toggle, chunk, last))
            if last:
                self.stats.uploads += 1
            else:
                self._transfer = t
            return
        t.buffer += data[1:8 - sdo.unused_bytes(data[0])]
        last = bool(data[0] & sdo.LAST_SEGMENT_BIT)
        if len(t.buffer) > (sdo.MAX_SEGMENTED_BYTES if t.size is None else t.size):
            self._abort(t.index, t.subindex,
                        sdo.ABORT_OUT_OF_MEMORY if t.size is None else sdo.ABORT_LENGTH)
            return
        if not last:
            self._transfer = t
            self._respond(sdo.download_segment_response(toggle))
            return
        if t.size is not None and len(t.buffer) != t.size:
            self._abort(t.index, t.subindex, sdo.ABORT_LENGTH)
            return
        if self._guarded(t.index, t.subindex,
                         lambda: self.store.sdo_write(t.index, t.subindex, bytes(t.buffer))):
            self.stats.downloads += 1
            self._respond(sdo.download_segment_response(toggle))

    # -------------------------------------------------------------- output
    def _guarded(self, index: int, subindex: int, action: Callable[[], None]) -> bool:
        """Run ``action``; a refusal (or any error) becomes an abort frame. True if it succeeded."""
        try:
            action()
        except sdo.SdoAbort as exc:
            self._transfer = None
            self._block = None
            self._abort(index, subindex, exc.code)
            return False
        except Exception:  # a store hook failed: the node stays up, the client learns of it
            self._transfer = None
            self._block = None
            self._abort(index, subindex, sdo.ABORT_GENERAL)
            return False
        return True

    def _abort(self, index: int, subindex: int, code: int) -> None:
        self.stats.aborts_sent += 1
        self._respond(sdo.abort_frame(index, subindex, code))

    def _respond(self, frame: bytes) -> None:
        self._send(self.tx_id, frame)
