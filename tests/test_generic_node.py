"""The generic profile's node, frame by frame (no bus): boot-up time, what the wire shows, the
CiA 301 PDO mapping procedure and its aborts, the 402 transition latency, and the node details of
issue 15 item 7 in both profiles. SDO requests are literal CiA 301 bytes (``tests.helpers``);
expected values come from CiA 301 / CiA 402 and the contract, not from the firmware's code."""

from __future__ import annotations

import struct

import pytest

from axis_fw.board import Board
from axis_fw.firmware import AxisFirmware
from axis_fw.generic import GenericAxisFirmware
from hil.cli import main
from hil.rig import axis_factory
from protocol.timing import TICK_HZ
from tests.helpers import FixedRdc, master_heartbeat, nmt, sdo_exchange, sdo_write

MS = TICK_HZ // 1000  #: ticks per ms


def sdo_read(dut: AxisFirmware, index: int, sub: int) -> tuple[int, int]:
    """Expedited upload: (abort code or 0, value as little-endian unsigned)."""
    resp = sdo_exchange(dut, struct.pack("<BHB", 0x40, index, sub) + bytes(4))
    if resp[0] == 0x80:
        return int(struct.unpack_from("<I", resp, 4)[0]), 0
    n = 4 - ((resp[0] >> 2) & 3) if resp[0] & 0x01 else 4
    return 0, int.from_bytes(resp[4:4 + n], "little")


def u32(v: int) -> bytes:
    return struct.pack("<I", v)


def generic(boot_ms: int = 0, transition_ms: int = 0, node: int = 1) -> GenericAxisFirmware:
    board = Board()
    board.rdc = FixedRdc(0)
    fw = GenericAxisFirmware(node, board, boot_ms=boot_ms, transition_ms=transition_ms)
    fw.step(32)
    fw.tx.clear()
    return fw


def icddr() -> AxisFirmware:
    board = Board()
    board.rdc = FixedRdc(0)
    fw = AxisFirmware(1, board)
    fw.tx.clear()
    return fw


def test_boot_up_comes_after_the_boot_time() -> None:
    """Default 1000 ms: nothing is sent (and no SDO answered) before it; then the boot-up message
    (0x701, state 0) once; a settable time moves it."""
    for boot_ms in (1000, 250):
        board = Board()
        board.rdc = FixedRdc(0)
        fw = GenericAxisFirmware(1, board) if boot_ms == 1000 else GenericAxisFirmware(
            1, board, boot_ms=boot_ms)
        fw.step(boot_ms * MS - 32)
        fw.on_frame(0x601, bytes([0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0]))
        fw.on_frame(0x381, bytes(8))  # an id it does not consume: no EMCY yet either
        fw.step(16)
        assert fw.tx == [], boot_ms
        fw.step(48)
        assert fw.tx == [(0x701, b"\x00")], boot_ms


def test_identity_and_no_manufacturer_object_on_the_wire() -> None:
    """0x1000 = 0x00020192, vendor 0x49434444, product 0x1CDD0402, revision 0x00010000; every
    0x20xx object of the icddr profile answers 0x06020000 (object does not exist)."""
    fw = generic()
    assert sdo_read(fw, 0x1000, 0) == (0, 0x0002_0192)
    assert sdo_read(fw, 0x1018, 1) == (0, 0x4943_4444)
    assert sdo_read(fw, 0x1018, 2) == (0, 0x1CDD_0402)
    assert sdo_read(fw, 0x1018, 3) == (0, 0x0001_0000)
    assert sdo_read(fw, 0x6502, 0) == (0, 0x0000_02A1)
    for index in (0x2000, 0x2001, 0x2004, 0x2010, 0x2011, 0x2020, 0x2030):
        assert sdo_read(fw, index, 0)[0] == 0x0602_0000, hex(index)
        assert sdo_write(fw, index, 0, b"\x00\x00") == 0x0602_0000, hex(index)


def test_default_mapping_is_cia_402s_predefined_one() -> None:
    """RPDO1 0x201 valid = 0x6040; TPDO1 0x181 valid = 0x6041 (every SYNC); PDO 3 invalid with
    0x6041 + 0x6064 (TPDO) and 0x6040 + 0x607A (RPDO)."""
    fw = generic()
    assert sdo_read(fw, 0x1400, 1) == (0, 0x201)
    assert sdo_read(fw, 0x1600, 0) == (0, 1)
    assert sdo_read(fw, 0x1600, 1) == (0, 0x6040_0010)
    assert sdo_read(fw, 0x1800, 1) == (0, 0x181)
    assert sdo_read(fw, 0x1800, 2) == (0, 1)
    assert sdo_read(fw, 0x1A00, 1) == (0, 0x6041_0010)
    assert sdo_read(fw, 0x1802, 1) == (0, 0x8000_0381)
    assert [sdo_read(fw, 0x1A02, k)[1] for k in (0, 1, 2)] == [2, 0x6041_0010, 0x6064_0020]
    assert [sdo_read(fw, 0x1602, k)[1] for k in (0, 1, 2)] == [2, 0x6040_0010, 0x607A_0020]


def remap_tpdo1(fw: AxisFirmware, entries: list[int]) -> list[int]:
    """CiA 301's procedure on TPDO1; returns each step's abort code (0 = accepted)."""
    codes = [sdo_write(fw, 0x1800, 1, u32(0x8000_0181)), sdo_write(fw, 0x1A00, 0, b"\x00")]
    codes += [sdo_write(fw, 0x1A00, k, u32(v)) for k, v in enumerate(entries, start=1)]
    codes += [sdo_write(fw, 0x1A00, 0, bytes([len(entries)])), sdo_write(fw, 0x1800, 1, u32(0x181))]
    return codes


def test_remapped_tpdo_carries_what_was_mapped() -> None:
    """TPDO1 remapped to statusword + position actual (6 bytes) answers each SYNC in OPERATIONAL
    with those bytes; the mapping reads back."""
    fw = generic()
    assert remap_tpdo1(fw, [0x6041_0010, 0x6064_0020]) == [0] * 6
    assert [sdo_read(fw, 0x1A00, k)[1] for k in (0, 1, 2)] == [2, 0x6041_0010, 0x6064_0020]
    nmt(fw, 0x01, 1)
    fw.tx.clear()
    fw.on_frame(0x080, b"")
    fw.step(32)
    tpdo = [d for c, d in fw.tx if c == 0x181]
    assert len(tpdo) == 1 and len(tpdo[0]) == 6
    sw, pos = struct.unpack("<Hi", tpdo[0])
    assert sw & 0x4F == 0x40 and pos == 0  # SWITCH ON DISABLED; the resolver reads 0


@pytest.mark.parametrize("step, value, code", [
    ("mapping while valid", None, 0x0604_0043),
    ("not mappable", 0x6065_0020, 0x0604_0041),  # U32, right length, not PDO-mappable
    ("no such object", 0x2001_0010, 0x0604_0041),
    ("wrong length", 0x6041_0020, 0x0604_0041),
    ("too long", [0x6064_0020, 0x607A_0020, 0x6041_0010], 0x0604_0042),
    ("more than 8", 9, 0x0609_0031),
    ("cob-id change while valid", 0x182, 0x0609_0030),
    ("transmission type 241", 241, 0x0609_0030),
])
def test_mapping_aborts(step: str, value: object, code: int) -> None:
    """Each refusal of CiA 301's mapping procedure has its abort code."""
    fw = generic()
    if step == "mapping while valid":
        assert sdo_write(fw, 0x1A00, 0, b"\x00") == code
    elif step == "cob-id change while valid":
        assert sdo_write(fw, 0x1800, 1, u32(value)) == code  # type: ignore[arg-type]
    elif step == "transmission type 241":
        assert sdo_write(fw, 0x1800, 2, bytes([value])) == code  # type: ignore[list-item]
    else:
        assert sdo_write(fw, 0x1800, 1, u32(0x8000_0181)) == 0
        assert sdo_write(fw, 0x1A00, 0, b"\x00") == 0
        if step == "more than 8":
            assert sdo_write(fw, 0x1A00, 0, bytes([value])) == code  # type: ignore[list-item]
        elif step == "too long":
            for k, v in enumerate(value, start=1):  # type: ignore[arg-type]
                assert sdo_write(fw, 0x1A00, k, u32(v)) == 0
            assert sdo_write(fw, 0x1A00, 0, b"\x03") == code
        else:
            assert sdo_write(fw, 0x1A00, 1, u32(value)) == code  # type: ignore[arg-type]


def test_mapping_is_writable_in_pre_operational_only() -> None:
    """In OPERATIONAL every PDO parameter write answers 0x08000022 (wrong device state)."""
    fw = generic()
    nmt(fw, 0x01, 1)
    assert sdo_write(fw, 0x1800, 1, u32(0x8000_0181)) == 0x0800_0022
    assert sdo_write(fw, 0x1800, 2, b"\x01") == 0x0800_0022
    assert sdo_write(fw, 0x1600, 1, u32(0x6040_0010)) == 0x0800_0022


def test_a_transition_takes_the_latency() -> None:
    """Shutdown (0x06) by RPDO1: the statusword still shows SWITCH ON DISABLED just before the
    latency (10 ms by default) and READY TO SWITCH ON 1 ms after it."""
    board = Board()
    board.rdc = FixedRdc(0)
    fw = GenericAxisFirmware(1, board, boot_ms=0)
    fw.step(32)
    nmt(fw, 0x01, 1)
    master_heartbeat(fw)
    fw.on_frame(0x201, b"\x06\x00")
    fw.step(9 * MS)
    assert sdo_read(fw, 0x6041, 0)[1] & 0x6F == 0x40
    fw.step(2 * MS)
    assert sdo_read(fw, 0x6041, 0)[1] & 0x6F == 0x21


@pytest.mark.parametrize("profile", ["icddr", "generic"])
def test_item_7_node_details(profile: str) -> None:
    """Both profiles: 0x1006 := 0 (CiA 301: not used) is accepted, 999 is not; 0x1003:00 := 1
    gives 0x06090030; a switching-on controlword by SDO in PRE-OPERATIONAL gives 0x08000022
    (shutdown is acted on); the vendor id is not 0."""
    fw = icddr() if profile == "icddr" else generic()
    assert sdo_write(fw, 0x1006, 0, u32(0)) == 0
    assert sdo_read(fw, 0x1006, 0) == (0, 0)
    assert sdo_write(fw, 0x1006, 0, u32(999)) == 0x0609_0032
    assert sdo_write(fw, 0x1003, 0, b"\x01") == 0x0609_0030
    assert sdo_write(fw, 0x1003, 0, b"\x00") == 0
    assert sdo_write(fw, 0x6040, 0, b"\x06\x00") == 0
    assert sdo_write(fw, 0x6040, 0, b"\x07\x00") == 0x0800_0022
    assert sdo_write(fw, 0x6040, 0, b"\x0f\x00") == 0x0800_0022
    assert sdo_read(fw, 0x1018, 1) == (0, 0x4943_4444)


@pytest.mark.parametrize(("args", "option", "accepted"), [
    (["rig", "--profile", "cia402"], "--profile", "icddr"),
    (["rig", "--boot-ms", "5"], "--boot-ms", "--profile generic"),
    (["rig", "--profile", "generic", "--transition-ms", "-1"], "--transition-ms", "[0, 10000]"),
    (["conformance", "--profile", "x"], "--profile", "generic"),
])
def test_bad_profile_options_are_one_line(args: list[str], option: str, accepted: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """`hil rig` / `hil conformance`: a bad --profile or generic-only timing is one line naming
    the option and what it accepts, exit 2, before anything runs."""
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1, err
    assert lines[0].startswith("error: argument " + option) and accepted in lines[0], lines[0]


def test_bad_profile_values_in_python_are_one_line() -> None:
    """Rig / hil.serve: ValueError with one line naming the key and what it accepts."""
    with pytest.raises(ValueError, match=r"^profile: got 'x'; accepted: icddr, generic$"):
        axis_factory("x")
    with pytest.raises(ValueError, match=r"^boot_ms: only the generic profile"):
        axis_factory("icddr", boot_ms=10)
    with pytest.raises(ValueError, match=r"^transition_ms: got -5; accepted: 0..10000"):
        axis_factory("generic", transition_ms=-5)


def test_the_compiled_quiet_path_never_runs_the_generic_profile() -> None:
    """hil.quiet_run compiles axis_fw.tasks' control path only: it refuses a generic firmware (its
    GetData, SendData, GetMode, Application are axis_fw.generic_tasks'), so the rig runs it in
    batched cycles or tick by tick; an icddr firmware is accepted."""
    from axis_fw import quiet_cycle

    assert quiet_cycle.runs_the_task_table(icddr())
    assert not quiet_cycle.runs_the_task_table(generic())
