"""SDO block transfer (CiA 301 7.2.4.3.9 - 7.2.4.3.16): the node's server byte for byte, against
python-canopen's block client (the independent reference) with lost and corrupted segments, and
the master's own client against the server.

python-canopen's ``SdoClient`` runs in this thread on a fake network: each request it sends is
handed to the server at the next virtual cycle, the server is polled cycle by cycle while it has
segments to send, and its frames go (through a filter that may drop or corrupt one) to the
client's response queue. No bus, no thread, no wall clock.
"""

from __future__ import annotations

import asyncio
import binascii
import random
import struct
from collections.abc import Callable

import canopen
import pytest
from canopen.sdo import SdoClient as CanopenSdoClient

from axis_fw.objects import ObjectStore
from axis_fw.sdo_server import BLOCK_DOWNLOAD_BLKSIZE, BLOCK_UPLOAD_SEGMENTS_PER_POLL, SdoServer
from master.sdo_client import SdoClient
from protocol.dictionary import DEVICE_NAME, Ix
from protocol.errors import ProtocolError
from protocol.sdo import MAX_SEGMENTED_BYTES, SdoAbortedError, block_crc

CYCLE_TICKS = 16  #: one task-table cycle: the server is polled once per cycle [MSRC ticks]
_RNG = random.Random(19)
#: 1 KiB of text, no two 7-byte segments alike
KIB = bytes(_RNG.choice(b"abcdefghijklmnopqrstuvwxyz0123456789 ") for _ in range(1024))


def h(text: str) -> bytes:
    return bytes.fromhex(text)


Filter = Callable[[bytes], "bytes | None"]


class FakeNetwork:
    """python-canopen's network for one SdoClient, wired straight to our server."""

    def __init__(self, store: ObjectStore | None = None) -> None:
        self.store = store or ObjectStore(1)
        self.now = 0  #: virtual time [MSRC ticks]
        self.server = SdoServer(1, self.store, self._from_server)
        self.client = CanopenSdoClient(0x601, 0x581, canopen.ObjectDictionary())
        self.client.network = self  # type: ignore[assignment]
        self.client.RESPONSE_TIMEOUT = 0.5  # only reached when the protocol is broken [s]
        self.to_server: Filter = lambda frame: frame  #: rewrites (or drops: None) a request
        self.to_client: Filter = lambda frame: frame  #: rewrites (or drops: None) a response
        self.requests: list[bytes] = []  #: what reached the server
        self.responses: list[bytes] = []  #: what the server sent (before the filter)

    def send_message(self, can_id: int, data: bytes) -> None:
        assert can_id == 0x601 and len(data) == 8
        frame = self.to_server(bytes(data))
        self.now += CYCLE_TICKS
        if frame is not None:
            self.requests.append(frame)
            self.server.on_request(frame, self.now)
        self.server.poll(self.now)
        for _ in range(1000):  # a block upload's segments leave over the next cycles
            if self.server._block is None or self.server._block.phase != "sending":
                break
            self.now += CYCLE_TICKS
            self.server.poll(self.now)

    def _from_server(self, can_id: int, data: bytes) -> None:
        assert can_id == 0x581 and len(data) == 8
        self.responses.append(data)
        frame = self.to_client(data)
        if frame is not None:
            self.client.on_response(can_id, frame, 0.0)


def once(match: Callable[[bytes], bool], action: Callable[[bytes], bytes | None]) -> Filter:
    """A filter applying ``action`` to the first frame ``match`` accepts, then letting all pass."""
    done = [False]

    def f(frame: bytes) -> bytes | None:
        if not done[0] and match(frame):
            done[0] = True
            return action(frame)
        return frame

    return f


def segment(seqno: int) -> Callable[[bytes], bool]:
    """Matches a block segment with this sequence number (bit 7, the last flag, ignored)."""
    return lambda frame: frame[0] & 0x7F == seqno


# ----------------------------------------------------------------------------- the CRC
def test_block_crc_is_ccitt_xmodem() -> None:
    """CRC-16 CCITT (0x1021, init 0): the published check value of "123456789" is 0x31C3, and it
    agrees with the standard library's crc_hqx on random data, fed whole or in pieces."""
    assert block_crc(b"123456789") == 0x31C3
    rng = random.Random(1)
    for n in (0, 1, 7, 100, 1024):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert block_crc(data) == binascii.crc_hqx(data, 0)
        assert block_crc(data[n // 2:], block_crc(data[:n // 2])) == block_crc(data)


# ----------------------------------------------------------------------------- byte for byte
def test_block_upload_frames_of_the_device_name() -> None:
    """0x1008 (43 bytes: 7 segments) with blksize 4: initiate C6 + size, start, two sub-blocks of
    4 and 3 segments each acknowledged, end C1 | n << 2 with the CRC, end response."""
    net = FakeNetwork()
    sent: list[bytes] = []
    net.server._send = lambda can_id, data: sent.append(data)
    name = DEVICE_NAME.encode("ascii")
    assert len(name) == 43
    net.server.on_request(h("A4 08 10 00 04 00 00 00"), 0)  # cc, blksize 4, pst 0
    assert sent == [h("C6 08 10 00 2B 00 00 00")]  # sc, s, size 43
    sent.clear()
    net.server.on_request(h("A3 00 00 00 00 00 00 00"), 1)  # start
    for k in range(2, 10):
        net.server.poll(k)
    assert sent == [bytes([n]) + name[7 * (n - 1):7 * n] for n in (1, 2, 3, 4)]
    assert len(sent) == 4 and BLOCK_UPLOAD_SEGMENTS_PER_POLL == 2
    sent.clear()
    net.server.on_request(h("A2 04 04 00 00 00 00 00"), 10)  # all 4 received, next blksize 4
    for k in range(11, 20):
        net.server.poll(k)
    tail = name[28:]
    assert sent == [h("01") + tail[0:7], h("02") + tail[7:14], h("83") + tail[14:15] + bytes(6)]
    sent.clear()
    net.server.on_request(h("A2 03 04 00 00 00 00 00"), 20)
    crc = block_crc(name)
    assert sent == [bytes([0xC1 | (6 << 2)]) + struct.pack("<H", crc) + bytes(5)]  # n = 6 unused
    sent.clear()
    net.server.on_request(h("A1 00 00 00 00 00 00 00"), 21)
    assert sent == [] and not net.server.busy and net.server.stats.block_uploads == 1


def test_block_download_frames() -> None:
    """A 10-byte block download to 0x2040: initiate C6 + size, response A4 + blksize, two
    segments (the second last, 0x82), ack A2 02 blksize, end C1 | n << 2 + CRC, response A1."""
    net = FakeNetwork()
    sent: list[bytes] = []
    net.server._send = lambda can_id, data: sent.append(data)
    value = b"0123456789"
    net.server.on_request(h("C6 40 20 00 0A 00 00 00"), 0)
    assert sent == [h("A4 40 20 00") + bytes([BLOCK_DOWNLOAD_BLKSIZE]) + bytes(3)]
    sent.clear()
    net.server.on_request(h("01") + value[:7], 1)
    assert sent == []
    net.server.on_request(h("82") + value[7:] + bytes(4), 2)
    assert sent == [bytes([0xA2, 2, BLOCK_DOWNLOAD_BLKSIZE]) + bytes(5)]
    sent.clear()
    net.server.on_request(bytes([0xC1 | (4 << 2)]) + struct.pack("<H", block_crc(value)) + bytes(5), 3)
    assert sent == [h("A1 00 00 00 00 00 00 00")]
    assert net.store.get(Ix.USER_DATA) == value.decode() and net.server.stats.block_downloads == 1


def test_block_size_and_sequence_refusals() -> None:
    """blksize 0 or 128 in a block upload initiate: 0x05040002; an acknowledgement naming more
    segments than were sent: 0x05040003; a block download to a constant: 0x06010002."""
    for blksize in (0, 128):
        net = FakeNetwork()
        with pytest.raises(canopen.SdoAbortedError) as info:
            net.client.request_response(bytes([0xA4, 0x08, 0x10, 0x00, blksize, 0, 0, 0]))
        assert info.value.code == 0x05040002
    net = FakeNetwork()
    sent: list[bytes] = []
    net.server._send = lambda can_id, data: sent.append(data)
    net.server.on_request(h("A4 08 10 00 04 00 00 00"), 0)
    net.server.on_request(h("A3 00 00 00 00 00 00 00"), 1)
    for k in range(2, 6):
        net.server.poll(k)
    sent.clear()
    net.server.on_request(h("A2 05 04 00 00 00 00 00"), 6)  # 5 of the 4 sent
    assert sent == [h("80 08 10 00 03 00 04 05")] and not net.server.busy
    sent.clear()
    net.server.on_request(h("C6 08 10 00 2B 00 00 00"), 7)
    assert sent == [h("80 08 10 00 02 00 01 06")]


def test_protocol_switch_threshold() -> None:
    """pst 64 >= 43 bytes of 0x1008: the server answers a normal (segmented) upload initiate;
    pst 0 or below the size: a block upload."""
    for pst, want in ((64, h("41 08 10 00 2B 00 00 00")), (42, h("C6 08 10 00 2B 00 00 00")),
                      (0, h("C6 08 10 00 2B 00 00 00"))):
        net = FakeNetwork()
        sent: list[bytes] = []
        net.server._send = lambda can_id, data, sent=sent: sent.append(data)
        net.server.on_request(bytes([0xA4, 0x08, 0x10, 0x00, 127, pst, 0, 0]), 0)
        assert sent == [want], pst


# ----------------------------------------------------------------------------- python-canopen
def canopen_read(net: FakeNetwork, index: int, subindex: int = 0) -> bytes:
    with net.client.open(index, subindex, "rb", block_transfer=True) as fp:
        return fp.read()


def canopen_write(net: FakeNetwork, index: int, data: bytes, subindex: int = 0) -> None:
    with net.client.open(index, subindex, "wb", size=len(data), block_transfer=True) as fp:
        fp.write(data)


def test_canopen_block_upload_of_the_device_name() -> None:
    """python-canopen's block upload (blksize 127, CRC) of 0x1008 gives the dictionary's name."""
    net = FakeNetwork()
    assert canopen_read(net, Ix.DEVICE_NAME) == DEVICE_NAME.encode("ascii")
    assert net.server.stats.block_uploads == 1 and not net.server.busy


def test_canopen_block_download_refused_for_a_constant() -> None:
    """A block download to 0x1008 (const) is refused at its initiate with 0x06010002."""
    net = FakeNetwork()
    with pytest.raises(canopen.SdoAbortedError) as info:
        canopen_write(net, Ix.DEVICE_NAME, b"another name")
    assert info.value.code == 0x06010002 and not net.server.busy


def test_canopen_block_round_trip_of_1_kib() -> None:
    """1 KiB into 0x2040 by python-canopen's block download (sub-blocks of the server's size),
    back by its block upload (127 segments then 20): equal, and the store holds it."""
    net = FakeNetwork()
    canopen_write(net, Ix.USER_DATA, KIB)
    assert net.store.get(Ix.USER_DATA) == KIB.decode()
    assert canopen_read(net, Ix.USER_DATA) == KIB
    acks = [f for f in net.responses if f[0] == 0xA2]
    assert len(acks) == -(-147 // BLOCK_DOWNLOAD_BLKSIZE)  # 147 segments of 7 bytes
    assert net.server.stats.block_downloads == 1 and net.server.stats.block_uploads == 1
    assert net.server.stats.block_retransmits == 0


def test_canopen_block_upload_with_a_lost_segment() -> None:
    """The server's segment 5 never reaches python-canopen: it acknowledges 4, the server sends
    again from the fifth segment, and the value arrives whole with a good CRC."""
    net = FakeNetwork()
    canopen_write(net, Ix.USER_DATA, KIB)
    net.responses.clear()
    net.to_client = once(segment(5), lambda frame: None)
    assert canopen_read(net, Ix.USER_DATA) == KIB
    assert h("A2 04 7F 00 00 00 00 00") in net.requests  # python-canopen's short acknowledgement
    resent = [f for f in net.responses if f[1:] == KIB[28:35]]
    assert len(resent) == 2  # the fifth segment, sent twice
    assert net.server.stats.block_retransmits == 1


def test_canopen_block_upload_with_a_corrupted_sequence_number() -> None:
    """Segment 3's sequence number arrives as 9 (a corrupted frame): python-canopen takes it as
    out of sequence, acknowledges 2, and the retransmitted sub-block completes the value."""
    net = FakeNetwork()
    canopen_write(net, Ix.USER_DATA, KIB)
    net.to_client = once(segment(3), lambda frame: bytes([9]) + frame[1:])
    assert canopen_read(net, Ix.USER_DATA) == KIB
    assert net.server.stats.block_retransmits == 1


def test_canopen_block_upload_with_corrupted_data_fails_the_crc() -> None:
    """A data byte of segment 3 flipped on its way: the CRC at the end tells python-canopen,
    which refuses the value and aborts with 0x05040004."""
    net = FakeNetwork()
    canopen_write(net, Ix.USER_DATA, KIB)
    net.to_client = once(segment(3), lambda frame: frame[:4] + bytes([frame[4] ^ 0x01]) + frame[5:])
    with pytest.raises(canopen.SdoCommunicationError, match="CRC"):
        canopen_read(net, Ix.USER_DATA)
    assert net.requests[-1][0] == 0x80 and net.requests[-1][4:] == h("04 00 04 05")


def test_canopen_block_download_with_a_lost_segment() -> None:
    """Segment 6 of the first sub-block lost on the way to the server: it acknowledges 5, and
    python-canopen sends the rest of that sub-block again; the store gets the exact 1 KiB."""
    net = FakeNetwork()
    net.to_server = once(segment(6), lambda frame: None)
    canopen_write(net, Ix.USER_DATA, KIB)
    assert bytes([0xA2, 5, BLOCK_DOWNLOAD_BLKSIZE]) + bytes(5) in net.responses
    assert net.store.get(Ix.USER_DATA) == KIB.decode()
    assert net.server.stats.block_retransmits == 1
    assert net.server.stats.block_out_of_sequence == BLOCK_DOWNLOAD_BLKSIZE - 6


def test_canopen_block_download_with_a_corrupted_sequence_number() -> None:
    """Segment 2's sequence number corrupted to 7: the server ignores it and the rest of the
    sub-block, acknowledges 1, and the retransmission completes the value."""
    net = FakeNetwork()
    net.to_server = once(segment(2), lambda frame: bytes([7]) + frame[1:])
    canopen_write(net, Ix.USER_DATA, KIB)
    assert bytes([0xA2, 1, BLOCK_DOWNLOAD_BLKSIZE]) + bytes(5) in net.responses
    assert net.store.get(Ix.USER_DATA) == KIB.decode()


def test_canopen_block_download_with_corrupted_data_is_refused() -> None:
    """A data byte of a segment flipped on its way to the server: the CRC of the client's end
    frame does not match, the server aborts with 0x05040004 and keeps the old value."""
    net = FakeNetwork()
    net.to_server = once(segment(3), lambda frame: frame[:2] + bytes([frame[2] ^ 0x40]) + frame[3:])
    with pytest.raises(canopen.SdoAbortedError) as info:
        canopen_write(net, Ix.USER_DATA, KIB)
    assert info.value.code == 0x05040004
    assert net.store.get(Ix.USER_DATA) == "" and not net.server.busy


def test_block_download_too_long_is_refused() -> None:
    """A block download announcing more than 1024 bytes is refused at once (0x05040005)."""
    net = FakeNetwork()
    with pytest.raises(canopen.SdoAbortedError) as info:
        canopen_write(net, Ix.USER_DATA, KIB + b"x")
    assert info.value.code == 0x05040005 and MAX_SEGMENTED_BYTES == 1024


# ----------------------------------------------------------------------------- the master's client
class Lockstep:
    """The master's client and the server in virtual time: each sleep of the client is one cycle,
    carrying its requests to the server, polling it, and its responses back (through filters)."""

    def __init__(self) -> None:
        self.t = 0.0  #: virtual time [s]
        self.store = ObjectStore(1)
        self.server = SdoServer(1, self.store, self._from_server)
        self.dut = SdoClient(1, self._from_client, self.sleep, lambda: self.t)
        self.to_server: Filter = lambda frame: frame
        self.to_client: Filter = lambda frame: frame
        self.sent: list[bytes] = []
        self._up: list[bytes] = []
        self._down: list[bytes] = []
        self.tick = 0

    def _from_client(self, can_id: int, data: bytes) -> None:
        assert can_id == 0x601 and len(data) == 8
        self.sent.append(data)
        self._up.append(data)

    def _from_server(self, can_id: int, data: bytes) -> None:
        self._down.append(data)

    async def sleep(self, dt: float) -> None:
        self.t += dt
        self.tick += CYCLE_TICKS
        up, self._up = self._up, []
        for frame in up:
            f = self.to_server(frame)
            if f is not None:
                self.server.on_request(f, self.tick)
        self.server.poll(self.tick)
        down, self._down = self._down, []
        for frame in down:
            f = self.to_client(frame)
            if f is not None:
                self.dut.on_response(f)
        await asyncio.sleep(0)


def run(aw: object) -> object:
    return asyncio.run(asyncio.wait_for(aw, 10.0))  # type: ignore[arg-type]


def test_master_block_round_trip() -> None:
    """The master's block download then block upload of 1 KiB (0x2040), and its block upload of
    0x1008, agree with the store and with python-canopen's reading of the same node."""
    ls = Lockstep()
    run(ls.dut.block_download(Ix.USER_DATA, 0, KIB))
    assert ls.store.get(Ix.USER_DATA) == KIB.decode()
    assert run(ls.dut.block_upload(Ix.USER_DATA, 0)) == KIB
    assert run(ls.dut.block_upload(Ix.DEVICE_NAME, 0, blksize=5)) == DEVICE_NAME.encode("ascii")
    run(ls.sleep(0.001))  # carries the master's end of the upload to the server
    assert ls.server.stats.block_downloads == 1 and ls.server.stats.block_uploads == 2
    net = FakeNetwork(ls.store)
    assert canopen_read(net, Ix.USER_DATA) == KIB
    assert ls.sent[0] == h("C6 40 20 00 00 04 00 00")  # initiate: cc, s, 1024 bytes


def test_master_block_upload_with_a_lost_segment() -> None:
    """A segment lost on its way to the master: it acknowledges the ones before at once, and the
    value arrives whole."""
    ls = Lockstep()
    ls.store.set(Ix.USER_DATA, 0, KIB.decode())
    ls.to_client = once(segment(9), lambda frame: None)
    assert run(ls.dut.block_upload(Ix.USER_DATA, 0)) == KIB
    assert h("A2 08 7F 00 00 00 00 00") in ls.sent and ls.server.stats.block_retransmits == 1


def test_master_block_download_with_a_lost_segment() -> None:
    """A segment of the master's lost on its way: the server's short acknowledgement makes the
    master send the rest of the sub-block again."""
    ls = Lockstep()
    ls.to_server = once(segment(4), lambda frame: None)
    run(ls.dut.block_download(Ix.USER_DATA, 0, KIB))
    assert ls.store.get(Ix.USER_DATA) == KIB.decode() and ls.server.stats.block_retransmits == 1


def test_master_block_upload_detects_a_bad_crc() -> None:
    """A data byte corrupted on its way to the master: ProtocolError, abort 0x05040004 sent."""
    ls = Lockstep()
    ls.store.set(Ix.USER_DATA, 0, KIB.decode())
    ls.to_client = once(segment(2), lambda frame: frame[:3] + bytes([frame[3] ^ 0x02]) + frame[4:])
    with pytest.raises(ProtocolError, match="CRC"):
        run(ls.dut.block_upload(Ix.USER_DATA, 0))
    assert ls.sent[-1][0] == 0x80 and ls.sent[-1][4:] == h("04 00 04 05")


def test_master_block_download_refused() -> None:
    """A block download to the constant 0x1008: SdoAbortedError with 0x06010002."""
    ls = Lockstep()
    with pytest.raises(SdoAbortedError) as info:
        run(ls.dut.block_download(Ix.DEVICE_NAME, 0, b"a name"))
    assert info.value.code == 0x06010002
