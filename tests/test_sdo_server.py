"""The node's SDO server: scripted CiA 301 exchanges byte for byte, then python-canopen's client.

The scripts are lists of (request, expected response) written as the bytes on the wire (CiA 301
7.2.4.3), node 1: requests on 0x601, responses on 0x581. ``None`` means no response is expected.
"""

from __future__ import annotations

import dataclasses
import threading
import uuid
from collections.abc import Iterator

import can
import canopen
import pytest
from canopen import objectdictionary as cod

from axis_fw.objects import ObjectStore
from axis_fw.sdo_server import SdoServer
from protocol import sdo as codes
from protocol.dictionary import DEVICE_NAME, DICTIONARY, Ix
from protocol.od import Access, DataType, Entry, ObjectType
from protocol.sdo import SdoAbort, initiate_download_request, initiate_upload_response

TIMEOUT_TICKS = 2400  #: 0.1 s of MSRC ticks


def h(text: str) -> bytes:
    """Bytes from hex as CiA 301 writes them: ``"43 00 10 00 92 01 02 00"``."""
    return bytes.fromhex(text)


class Recorder:
    """The server's ``send``: keeps what it queued."""

    def __init__(self) -> None:
        self.frames: list[tuple[int, bytes]] = []

    def __call__(self, can_id: int, data: bytes) -> None:
        assert len(data) == 8
        self.frames.append((can_id, data))

    def take(self) -> list[bytes]:
        assert all(can_id == 0x581 for can_id, _ in self.frames)
        out = [d for _, d in self.frames]
        self.frames.clear()
        return out


@pytest.fixture
def store() -> ObjectStore:
    return ObjectStore(1)


@pytest.fixture
def tx() -> Recorder:
    return Recorder()


@pytest.fixture
def dut(store: ObjectStore, tx: Recorder) -> SdoServer:
    """The SDO server of node 1 (overrides the firmware ``dut`` of conftest)."""
    return SdoServer(1, store, tx, timeout_ticks=TIMEOUT_TICKS)


def run(dut: SdoServer, tx: Recorder, script: list[tuple[str, str | None]], tick: int = 0) -> None:
    """Replay ``script``, one request per tick; each must get exactly its expected response."""
    for k, (request, expected) in enumerate(script):
        assert dut.on_request(h(request), tick + k) is True
        dut.poll(tick + k)
        got = tx.take()
        want = [] if expected is None else [h(expected)]
        assert got == want, f"step {k}: request {request}"


# ----------------------------------------------------------------------------- uploads
def test_expedited_uploads(dut: SdoServer, tx: Recorder) -> None:
    """Expedited upload: 0x43/0x47/0x4B/0x4F by size, value little-endian, index echoed."""
    run(dut, tx, [
        ("40 00 10 00 00 00 00 00", "43 00 10 00 92 01 02 00"),  # device type 0x00020192
        ("40 01 10 00 00 00 00 00", "4F 01 10 00 00 00 00 00"),  # error register, u8
        ("40 17 10 00 00 00 00 00", "4B 17 10 00 64 00 00 00"),  # producer heartbeat 100 ms, u16
        ("40 18 10 04 00 00 00 00", "43 18 10 04 01 00 91 19"),  # serial 0x19910000 + node 1
        ("40 18 10 00 00 00 00 00", "4F 18 10 00 04 00 00 00"),  # identity: highest sub-index 4
        ("40 7D 60 01 00 00 00 00", "43 7D 60 01 1C 87 FF FF"),  # min position limit -30948
        ("40 00 1A 01 00 00 00 00", "43 00 1A 01 10 00 41 60"),  # TPDO1 map 1: 0x6041:00, 16 bit
    ])
    assert dut.stats.uploads == 7 and dut.stats.aborts_sent == 0


def test_segmented_upload_of_the_device_name(dut: SdoServer, tx: Recorder) -> None:
    """0x1008 (43 bytes): 0x41 with the size, then 7-byte segments toggling, the last c=1, n=6."""
    run(dut, tx, [
        ("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00"),
        ("60 00 00 00 00 00 00 00", "00 49 43 20 44 44 52 20"),  # "IC DDR "
        ("70 00 00 00 00 00 00 00", "10 61 78 69 73 20 63 6F"),  # "axis co"
        ("60 00 00 00 00 00 00 00", "00 6E 74 72 6F 6C 6C 65"),  # "ntrolle"
        ("70 00 00 00 00 00 00 00", "10 72 20 28 65 6D 75 6C"),  # "r (emul"
        ("60 00 00 00 00 00 00 00", "00 61 74 65 64 20 54 4D"),  # "ated TM"
        ("70 00 00 00 00 00 00 00", "10 53 33 32 30 43 32 35"),  # "S320C25"
        ("60 00 00 00 00 00 00 00", "0D 29 00 00 00 00 00 00"),  # ")", n = 6 unused, c = 1
    ])
    assert DEVICE_NAME == "IC DDR axis controller (emulated TMS320C25)"
    assert not dut.busy and dut.stats.uploads == 1


def test_an_empty_value_is_announced_segmented() -> None:
    """n has 2 bits: 0 bytes cannot go expedited, so the builders announce a segmented size 0."""
    assert initiate_upload_response(0x1234, 0, b"") == h("41 34 12 00 00 00 00 00")
    assert initiate_download_request(0x1234, 0, b"") == h("21 34 12 00 00 00 00 00")


# ----------------------------------------------------------------------------- downloads
def test_expedited_downloads(dut: SdoServer, tx: Recorder, store: ObjectStore) -> None:
    """0x2F/0x2B/0x23 by size; with e=1, s=0 (0x22) the object's own size is taken."""
    run(dut, tx, [
        ("2F 60 60 00 01 00 00 00", "60 60 60 00 00 00 00 00"),  # modes of operation = 1
        ("2B 01 20 00 20 4E 00 00", "60 01 20 00 00 00 00 00"),  # demand limit = 20000
        ("23 04 20 02 00 00 C0 3F", "60 04 20 02 00 00 00 00"),  # a1 = 1.5
        ("23 7D 60 01 00 80 FF FF", "60 7D 60 01 00 00 00 00"),  # min position limit = -32768
        ("22 0A 20 00 2C 01 FF FF", "60 0A 20 00 00 00 00 00"),  # hold time = 300, size not given
    ])
    assert store.get(Ix.MODES) == 1 and store.get(Ix.DEMAND_LIMIT) == 20000
    assert store.get(Ix.IJ, 2) == 1.5 and store.get(Ix.SOFT_LIMITS, 1) == -32768
    assert store.get(Ix.STOP_HOLD_MS) == 300
    assert dut.stats.downloads == 5


def test_segmented_download_of_a_number(dut: SdoServer, tx: Recorder, store: ObjectStore) -> None:
    """A client may send any value segmented: 0x21 with the size, one segment c=1, n=3."""
    run(dut, tx, [
        ("21 06 10 00 04 00 00 00", "60 06 10 00 00 00 00 00"),
        ("07 20 4E 00 00 00 00 00", "20 00 00 00 00 00 00 00"),  # cycle period = 20000 us
    ])
    assert store.get(Ix.CYCLE_PERIOD) == 20000 and not dut.busy


class WritableNameStore(ObjectStore):
    """No string is writable in the dictionary; this store makes 0x1008 writable, to test the path."""

    @staticmethod
    def entry(index: int, subindex: int) -> Entry:
        e = ObjectStore.entry(index, subindex)
        return dataclasses.replace(e, access=Access.RW) if index == Ix.DEVICE_NAME else e


def test_segmented_download_of_a_string(tx: Recorder) -> None:
    """Two segments toggling 0 then 1, the last with n = 2 unused and c = 1 (0x15)."""
    store = WritableNameStore(1)
    dut = SdoServer(1, store, tx)
    run(dut, tx, [
        ("21 08 10 00 0C 00 00 00", "60 08 10 00 00 00 00 00"),
        ("00 6E 65 77 20 6E 61 6D", "20 00 00 00 00 00 00 00"),  # "new nam"
        ("15 65 20 31 32 33 00 00", "30 00 00 00 00 00 00 00"),  # "e 123"
    ])
    assert store.get(Ix.DEVICE_NAME) == "new name 123"
    run(dut, tx, [  # size not indicated (0x20): the segments decide
        ("20 08 10 00 00 00 00 00", "60 08 10 00 00 00 00 00"),
        ("0B 61 62 00 00 00 00 00", "20 00 00 00 00 00 00 00"),  # "ab", n = 5, c = 1
    ])
    assert store.get(Ix.DEVICE_NAME) == "ab"


# ----------------------------------------------------------------------------- aborts
def test_every_store_refusal_is_its_abort_code(dut: SdoServer, tx: Recorder, store: ObjectStore) -> None:
    """Each abort echoes the request's index and sub-index; nothing refused is stored."""
    run(dut, tx, [
        # 0x06020000 object does not exist
        ("40 34 12 00 00 00 00 00", "80 34 12 00 00 00 02 06"),
        ("2F 34 12 00 01 00 00 00", "80 34 12 00 00 00 02 06"),
        # 0x06090011 sub-index does not exist
        ("40 18 10 07 00 00 00 00", "80 18 10 07 11 00 09 06"),
        ("40 00 10 01 00 00 00 00", "80 00 10 01 11 00 09 06"),
        # 0x06010002 attempt to write a read only object (RO, CONST; expedited and segmented)
        ("2F 01 10 00 01 00 00 00", "80 01 10 00 02 00 01 06"),
        ("23 00 10 00 00 00 00 00", "80 00 10 00 02 00 01 06"),
        ("21 08 10 00 05 00 00 00", "80 08 10 00 02 00 01 06"),
        # 0x06090031 value too high: demand limit > 32767
        ("2B 01 20 00 40 9C 00 00", "80 01 20 00 31 00 09 06"),
        # 0x06090032 value too low: cycle period < 1000 us
        ("23 06 10 00 E7 03 00 00", "80 06 10 00 32 00 09 06"),
        # 0x06090030 invalid value: mode 5 is not a mode; NaN for a1
        ("2F 60 60 00 05 00 00 00", "80 60 60 00 30 00 09 06"),
        ("23 04 20 02 00 00 C0 7F", "80 04 20 02 30 00 09 06"),
        # 0x06070012 length too high: 4 bytes for a u16
        ("23 01 20 00 20 4E 00 00", "80 01 20 00 12 00 07 06"),
        # 0x06070013 length too low: 1 byte for a u16
        ("2F 01 20 00 20 00 00 00", "80 01 20 00 13 00 07 06"),
    ])
    assert store.get(Ix.DEMAND_LIMIT) == 26000 and store.get(Ix.MODES) == 0
    assert store.get(Ix.CYCLE_PERIOD) == 10000 and dut.stats.aborts_sent == 13


def test_length_of_a_segmented_download(dut: SdoServer, tx: Recorder, store: ObjectStore) -> None:
    """Indicated 5 bytes and sent 5 for a u32: the store's 0x06070012; sent 4 of 5: 0x06070010."""
    run(dut, tx, [
        ("21 06 10 00 05 00 00 00", "60 06 10 00 00 00 00 00"),
        ("05 20 4E 00 00 00 00 00", "80 06 10 00 12 00 07 06"),
        ("21 06 10 00 05 00 00 00", "60 06 10 00 00 00 00 00"),
        ("07 20 4E 00 00 00 00 00", "80 06 10 00 10 00 07 06"),  # 4 bytes, c = 1, 5 announced
        ("21 06 10 00 03 00 00 00", "60 06 10 00 00 00 00 00"),
        ("00 01 02 03 04 05 06 07", "80 06 10 00 10 00 07 06"),  # 7 bytes of 3 announced
        ("21 06 10 00 00 08 00 00", "80 06 10 00 05 00 04 05"),  # 2048 bytes: out of memory
    ])
    assert store.get(Ix.CYCLE_PERIOD) == 10000 and not dut.busy


def test_write_only(dut: SdoServer, tx: Recorder) -> None:
    """The dictionary has no WO entry; a store that has one refuses uploads with 0x06010001."""
    assert not any(e.access is Access.WO for e in DICTIONARY.entries())

    class WriteOnly(ObjectStore):
        @staticmethod
        def entry(index: int, subindex: int) -> Entry:
            e = ObjectStore.entry(index, subindex)
            return dataclasses.replace(e, access=Access.WO) if index == Ix.ROT_OFFSET else e

    wo = SdoServer(1, WriteOnly(1), tx)
    run(wo, tx, [
        ("40 00 20 00 00 00 00 00", "80 00 20 00 01 00 01 06"),
        ("2B 00 20 00 34 12 00 00", "60 00 20 00 00 00 00 00"),
    ])


def test_hook_refusals(dut: SdoServer, tx: Recorder, store: ObjectStore) -> None:
    """A write hook's own abort passes through; any other error of a hook becomes 0x08000000."""
    def refuse(value: object) -> None:
        raise SdoAbort(codes.ABORT_DEVICE_STATE)

    def crash(value: object) -> None:
        raise RuntimeError("bug in a hook")

    store.write_hooks[(Ix.CONTROLWORD, 0)] = refuse
    store.write_hooks[(Ix.ROT_OFFSET, 0)] = crash
    run(dut, tx, [
        ("2B 40 60 00 06 00 00 00", "80 40 60 00 22 00 00 08"),
        ("2B 00 20 00 34 12 00 00", "80 00 20 00 00 00 00 08"),
    ])


def test_command_specifier_7() -> None:
    """ccs 7, which CiA 301 does not define, is refused with 0x05040001 (block transfer, ccs 5
    and 6, is tests/test_sdo_block.py's)."""
    tx = Recorder()
    run(SdoServer(1, ObjectStore(1), tx, timeout_ticks=TIMEOUT_TICKS), tx, [
        ("E0 00 10 00 00 00 00 00", "80 00 10 00 01 00 04 05"),
    ])


def test_segments_out_of_place(dut: SdoServer, tx: Recorder) -> None:
    """A segment with no transfer: 0x05040001 naming 0x0000:00; of the wrong kind: the transfer."""
    run(dut, tx, [
        ("60 00 00 00 00 00 00 00", "80 00 00 00 01 00 04 05"),
        ("00 01 02 03 04 05 06 07", "80 00 00 00 01 00 04 05"),
        ("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00"),
        ("00 01 02 03 04 05 06 07", "80 08 10 00 01 00 04 05"),  # a download segment in an upload
        ("60 00 00 00 00 00 00 00", "80 00 00 00 01 00 04 05"),  # and the upload is gone
    ])


def test_toggle_error(dut: SdoServer, tx: Recorder) -> None:
    """A segment whose toggle bit did not alternate: 0x05030000, and the transfer ends."""
    run(dut, tx, [
        ("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00"),
        ("70 00 00 00 00 00 00 00", "80 08 10 00 00 00 03 05"),  # first segment must have t = 0
        ("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00"),
        ("60 00 00 00 00 00 00 00", "00 49 43 20 44 44 52 20"),
        ("60 00 00 00 00 00 00 00", "80 08 10 00 00 00 03 05"),  # repeated t = 0
        ("21 06 10 00 08 00 00 00", "60 06 10 00 00 00 00 00"),
        ("10 01 02 03 04 05 06 07", "80 06 10 00 00 00 03 05"),  # download: first segment t = 1
    ])
    assert not dut.busy


def test_timeout_through_poll(dut: SdoServer, tx: Recorder) -> None:
    """A segmented transfer silent for timeout_ticks is aborted with 0x05040000, once."""
    run(dut, tx, [("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00")], tick=1000)
    dut.poll(1000 + TIMEOUT_TICKS - 1)
    assert tx.take() == []
    run(dut, tx, [("60 00 00 00 00 00 00 00", "00 49 43 20 44 44 52 20")], tick=1000 + TIMEOUT_TICKS - 1)
    dut.poll(1000 + 2 * TIMEOUT_TICKS - 2)  # each segment restarts the timer
    assert tx.take() == []
    dut.poll(1000 + 2 * TIMEOUT_TICKS - 1)
    assert tx.take() == [h("80 08 10 00 00 00 04 05")]
    dut.poll(1000 + 3 * TIMEOUT_TICKS)
    assert tx.take() == [] and not dut.busy and dut.stats.timeouts == 1
    run(dut, tx, [("70 00 00 00 00 00 00 00", "80 00 00 00 01 00 04 05")], tick=10**6)


def test_client_abort_and_replacement(dut: SdoServer, tx: Recorder) -> None:
    """An abort from the client is not answered; a new initiate replaces the transfer silently."""
    run(dut, tx, [
        ("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00"),
        ("80 00 00 00 00 00 04 05", None),  # python-canopen's abort names 0x0000:00
        ("60 00 00 00 00 00 00 00", "80 00 00 00 01 00 04 05"),
        ("80 08 10 00 00 00 04 05", None),  # with no transfer: ignored as well
        ("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00"),
        ("40 00 10 00 00 00 00 00", "43 00 10 00 92 01 02 00"),  # replaces the upload of 0x1008
        ("60 00 00 00 00 00 00 00", "80 00 00 00 01 00 04 05"),
    ])
    assert dut.stats.aborts_received == 1 and dut.stats.replaced == 1


def test_malformed_frames(dut: SdoServer, tx: Recorder) -> None:
    """A frame not 8 bytes long: False, nothing sent, counted, and a transfer in progress goes on."""
    run(dut, tx, [("40 08 10 00 00 00 00 00", "41 08 10 00 2B 00 00 00")])
    for frame in (b"", h("40 00 10"), h("60 00 00 00 00 00 00"), h("60") + bytes(8)):
        assert dut.on_request(frame, 5) is False
    assert tx.take() == [] and dut.stats.malformed == 4 and dut.busy
    run(dut, tx, [("60 00 00 00 00 00 00 00", "00 49 43 20 44 44 52 20")], tick=6)


def test_abort_codes_are_the_stores(store: ObjectStore) -> None:
    """The codes the scripts expect are the ones protocol.sdo names."""
    assert (codes.ABORT_NO_OBJECT, codes.ABORT_NO_SUBINDEX, codes.ABORT_READ_ONLY,
            codes.ABORT_WRITE_ONLY) == (0x06020000, 0x06090011, 0x06010002, 0x06010001)
    assert (codes.ABORT_RANGE, codes.ABORT_RANGE_HIGH,
            codes.ABORT_RANGE_LOW) == (0x06090030, 0x06090031, 0x06090032)
    assert (codes.ABORT_LENGTH_HIGH, codes.ABORT_LENGTH_LOW,
            codes.ABORT_COMMAND) == (0x06070012, 0x06070013, 0x05040001)


# ----------------------------------------------------------------------------- python-canopen
def canopen_od() -> cod.ObjectDictionary:
    """python-canopen's object dictionary built from ours (the EDS is not generated yet)."""
    od = cod.ObjectDictionary()
    for obj in DICTIONARY:
        def variable(e: Entry, index: int = obj.index) -> cod.ODVariable:
            v = cod.ODVariable(e.name, index, e.subindex)
            v.data_type = int(e.data_type)
            v.access_type = e.access.value
            return v
        if obj.object_type is ObjectType.VAR:
            od.add_object(variable(obj.entries[0]))
            continue
        group = (cod.ODRecord if obj.object_type is ObjectType.RECORD else cod.ODArray)(obj.name, obj.index)
        for e in obj.entries:
            group.add_member(variable(e))
        od.add_object(group)
    return od


class Pump:
    """The node's side of a virtual bus: a thread feeding 0x601 to the server, sending its answers."""

    def __init__(self, channel: str, store: ObjectStore) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.out: list[tuple[int, bytes]] = []
        self.server = SdoServer(1, store, lambda can_id, data: self.out.append((can_id, data)))
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="sdo-pump", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        tick = 0
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(timeout=0.01)
                if msg is None or msg.arbitration_id != 0x601:
                    continue
                tick += 16
                self.server.on_request(bytes(msg.data), tick)
                self.server.poll(tick)
                while self.server.busy and self.server._block is not None \
                        and self.server._block.phase == "sending":  # a block upload's segments
                    tick += 16
                    self.server.poll(tick)
                for can_id, data in self.out:
                    self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
                self.out.clear()
        except BaseException as exc:  # reported by the fixture
            self.error = exc

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=10)
        self.bus.shutdown()
        assert not self.thread.is_alive(), "pump thread did not stop"
        assert self.error is None, f"pump thread failed: {self.error!r}"


@dataclasses.dataclass
class Reference:
    node: canopen.RemoteNode
    store: ObjectStore
    server: SdoServer


def _reference(store: ObjectStore) -> Iterator[Reference]:
    channel = f"sdo-{uuid.uuid4().hex}"
    pump = Pump(channel, store)
    network = canopen.Network()
    network.NOTIFIER_CYCLE = 0.02  # how often its notifier looks at the stop flag [s]
    try:
        network.connect(interface="virtual", channel=channel)
        node = network.add_node(1, canopen_od())
        node.sdo.RESPONSE_TIMEOUT = 5.0  # generous: only a broken server ever waits this long
        yield Reference(node, store, pump.server)
    finally:
        network.disconnect()
        pump.close()


@pytest.fixture
def ref(store: ObjectStore) -> Iterator[Reference]:
    """python-canopen's SdoClient (node 1) talking over a virtual bus to our server."""
    yield from _reference(store)


@pytest.fixture
def ref_writable_name() -> Iterator[Reference]:
    yield from _reference(WritableNameStore(1))


def test_canopen_uploads_every_readable_entry(ref: Reference) -> None:
    """python-canopen's raw upload of every entry equals the store's bytes (expedited or not)."""
    n = 0
    for e in DICTIONARY.entries():
        assert ref.node.sdo.upload(e.index, e.subindex) == ref.store.sdo_read(e.index, e.subindex)
        n += 1
    assert n == len(list(DICTIONARY.entries())) and ref.server.stats.uploads == n


def test_canopen_decodes_our_types(ref: Reference) -> None:
    """Through its own OD, python-canopen decodes each entry to the store's value."""
    for e in DICTIONARY.entries():
        obj = ref.node.sdo[e.index]
        got = obj.raw if DICTIONARY[e.index].object_type is ObjectType.VAR else obj[e.subindex].raw
        want = ref.store.get(e.index, e.subindex)
        if e.data_type is DataType.REAL32:
            assert got == pytest.approx(want)
        else:
            assert got == want, f"0x{e.index:04X}:{e.subindex:02X}"
    assert ref.node.sdo[Ix.DEVICE_NAME].raw == DEVICE_NAME  # segmented


def test_canopen_downloads_and_reads_back(ref: Reference) -> None:
    """Every writable entry: a value inside its range, downloaded and read back."""
    for e in DICTIONARY.entries():
        if not e.access.writable or e.data_type is DataType.VISIBLE_STRING:
            continue  # strings: test_canopen_segmented_download
        if e.allowed is not None:
            value: int | float = e.allowed[-1]
        elif e.data_type is DataType.REAL32:
            value = 0.25
        else:
            lo, hi = e.limits() or (0, 0)
            value = int(hi) if hi < 2**20 else int(lo) + 1
        data = e.encode(value)
        ref.node.sdo.download(e.index, e.subindex, data)
        assert ref.node.sdo.upload(e.index, e.subindex) == data
        assert ref.store.get(e.index, e.subindex) == pytest.approx(value)
    ref.node.sdo[Ix.MODES].raw = -1
    assert ref.store.get(Ix.MODES) == -1


def test_canopen_segmented_download(ref_writable_name: Reference) -> None:
    """python-canopen's segmented download (size indicated) of a string our store accepts."""
    ref = ref_writable_name
    ref.node.sdo.download(Ix.DEVICE_NAME, 0, b"a name longer than seven bytes")
    assert ref.store.get(Ix.DEVICE_NAME) == "a name longer than seven bytes"
    ref.node.sdo.download(Ix.DEVICE_NAME, 0, b"abcdefg", force_segment=True)  # exactly one segment
    assert ref.node.sdo[Ix.DEVICE_NAME].raw == "abcdefg"


@pytest.mark.parametrize("index,subindex,data,code", [
    pytest.param(0x1234, 0, None, 0x06020000, id="no-object"),
    pytest.param(0x1018, 7, None, 0x06090011, id="no-subindex"),
    pytest.param(0x1001, 0, b"\x01", 0x06010002, id="read-only"),
    pytest.param(0x1008, 0, b"longer than four", 0x06010002, id="const-segmented"),
    pytest.param(0x2001, 0, b"\x40\x9c", 0x06090031, id="too-high"),
    pytest.param(0x1006, 0, b"\xe7\x03\x00\x00", 0x06090032, id="too-low"),
    pytest.param(0x6060, 0, b"\x05", 0x06090030, id="invalid"),
    pytest.param(0x2001, 0, b"\x20\x4e\x00\x00", 0x06070012, id="length-high"),
    pytest.param(0x2001, 0, b"\x20", 0x06070013, id="length-low"),
    pytest.param(0x1006, 0, b"\x20\x4e\x00\x00\x00", 0x06070012, id="length-high-segmented"),
])
def test_canopen_sees_our_aborts(ref: Reference, index: int, subindex: int, data: bytes | None,
                                 code: int) -> None:
    """Each refusal reaches python-canopen as SdoAbortedError with the code."""
    with pytest.raises(canopen.SdoAbortedError) as info:
        if data is None:
            ref.node.sdo.upload(index, subindex)
        else:
            ref.node.sdo.download(index, subindex, data)
    assert info.value.code == code
    assert not ref.server.busy


def test_canopen_block_upload_over_a_bus(ref: Reference) -> None:
    """python-canopen's block upload of 0x1008 over a virtual bus (its notifier thread, its queue)
    gives the name; tests/test_sdo_block.py covers block transfer in depth."""
    with ref.node.sdo[Ix.DEVICE_NAME].open("rb", block_transfer=True) as fp:
        assert fp.read() == DEVICE_NAME.encode("ascii")
