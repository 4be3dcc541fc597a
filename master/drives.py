"""The drive description: which CiA 402 drives are on one bus and how the master is to use them.

One TOML file per bus (``protocol/buses/*.toml``; ``hil run --drives FILE``), read by :func:`load`
into frozen dataclasses. Its keys are listed in ``protocol/SPEC.md`` ("Driving other drives");
the format follows ros2_canopen's bus description (``bus.yml``: per node its node id, its EDS/DCF,
start-up SDO writes and optional explicit PDO mappings), in TOML. A ``[defaults]`` table gives
every drive's keys at once; each ``[[drive]]`` overrides them. A bad file is refused with one line
naming the file, the key and what it accepts (:class:`DescriptionError`).

Timing defaults fit real drives (boot-up of seconds, CiA 402 transitions of tens of ms); the IC DDR
description (``icddr.toml``) states its own tighter values.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

#: The IC DDR extensions a description may say a drive has (``extensions = [...]``).
EXTENSIONS: dict[str, str] = {
    "sync-echo": "0x2010 in the FEEDBACK: the counter of the SYNC it answers",
    "axis-flags": "0x2011 axis flags (calibrated, demand held, ...)",
    "mode-1": "manufacturer mode -1, cyclic voltage demand (DEMAND frame)",
    "mode-2": "manufacturer mode -2, RotOffset commissioning (appendix B)",
    "move": "the MOVE frame (a cycloid to a target from a given SYNC)",
    "tuning": "0x2001..0x2004: demand limit, danger margin, commissioning demand, IJ coefficients",
}
#: CiA 402 modes the master can drive, by name and number.
FDC_MODES: dict[int, str] = {10: "cyclic synchronous torque", -1: "cyclic voltage (mode -1)"}
IJ_MODES: dict[int, str] = {1: "profile position", 8: "cyclic synchronous position"}
REFERENCES: tuple[str, ...] = ("absolute", "homing")
#: Defaults fitting real drives [s].
DEFAULT_BOOTUP_S = 5.0
DEFAULT_TRANSITION_S = 0.05
DEFAULT_FEEDBACK_WINDOW_MS = 1.0
DEFAULT_SDO_TIMEOUT_S = 0.5
#: CiA 402 servo drive: device profile 0x0192 in 0x1000 bits 0..15.
CIA402_PROFILE = 0x0192


class DescriptionError(ValueError):
    """A drive description that cannot be used (one line: file, key, what it accepts)."""


@dataclass(frozen=True)
class Homing:
    """Homing (CiA 402 mode 6) parameters."""

    method: int  #: 0x6098
    speed_switch: int  #: 0x6099:01 [counts/s]
    speed_zero: int  #: 0x6099:02 [counts/s]
    acceleration: int  #: 0x609A [counts/s^2]
    offset: int = 0  #: 0x607C [counts]
    timeout_s: float = 30.0  #: homing must end (statusword bit 12) within this long [s]


@dataclass(frozen=True)
class PdoSpec:
    """An explicit PDO mapping to set up (``[drive.rpdo.N]`` / ``[drive.tpdo.N]``)."""

    number: int  #: 1-based PDO number
    tx: bool  #: True: TPDO (drive -> master)
    mapping: tuple[tuple[int, int], ...]  #: (index, subindex) in frame order
    transmission: int  #: CiA 301 transmission type (0..240, 254, 255)


@dataclass(frozen=True)
class SdoWrite:
    """A start-up SDO write, done in PRE-OPERATIONAL before the PDOs are set up."""

    index: int
    subindex: int
    value: int | float


@dataclass(frozen=True)
class Timing:
    bootup_s: float = DEFAULT_BOOTUP_S  #: NMT reset to boot-up message [s]
    transition_s: float = DEFAULT_TRANSITION_S  #: a CiA 402 transition is shown this soon [s]
    enable_s: float = DEFAULT_TRANSITION_S  #: the transition to OPERATION ENABLED (may commutate) [s]
    feedback_window_ms: float = DEFAULT_FEEDBACK_WINDOW_MS  #: SYNC to the last TPDO [ms]
    sdo_timeout_s: float = DEFAULT_SDO_TIMEOUT_S  #: one SDO exchange [s]


@dataclass(frozen=True)
class Drive:
    node_id: int
    joint: int  #: 1 shoulder, 2 elbow
    eds: str  #: absolute path of the drive's EDS
    device_type: int = 0x0002_0192  #: 0x1000 expected (bits 0..15 must be 0x0192)
    vendor_id: int | None = None  #: 0x1018:01 expected (None: not checked)
    product_code: int | None = None  #: 0x1018:02 expected (None: not checked)
    revision_major: int | None = None  #: 0x1018:03 bits 16..31 expected (None: not checked)
    counts_per_rev: int = 65536  #: 0x6064 counts per motor revolution
    #: controller demand counts (the IC DDR's voltage counts) per drive demand unit (0x6071: one
    #: per mille of 0x6076); 1 for mode -1
    demand_scale: float = 1.0
    fdc_mode: int = 10
    ij_mode: int = 1
    reference: str = "homing"
    homing: Homing | None = None
    max_torque: int | None = None  #: 0x6072 written at start-up [per mille] (None: left)
    extensions: frozenset[str] = frozenset()
    timing: Timing = Timing()
    sdo: tuple[SdoWrite, ...] = ()
    pdos: tuple[PdoSpec, ...] = ()

    def has(self, extension: str) -> bool:
        return extension in self.extensions

    @property
    def icddr(self) -> bool:
        """Every IC DDR extension: the master speaks the DBC's fixed frames to it."""
        return self.extensions >= frozenset(EXTENSIONS)


@dataclass(frozen=True)
class Bus:
    path: str
    drives: tuple[Drive, ...] = field(default_factory=tuple)

    @property
    def node_ids(self) -> tuple[int, ...]:
        """Node ids in joint order (shoulder first)."""
        return tuple(d.node_id for d in sorted(self.drives, key=lambda d: d.joint))

    def drive(self, node_id: int) -> Drive:
        return next(d for d in self.drives if d.node_id == node_id)

    @property
    def feedback_window_s(self) -> float:
        return max(d.timing.feedback_window_ms for d in self.drives) * 1e-3

    @property
    def bootup_s(self) -> float:
        return max(d.timing.bootup_s for d in self.drives)


def builtin(profile: str) -> str:
    """Path of the shipped description of an emulated profile (``protocol/buses/NAME.toml``)."""
    return str(resources.files("protocol").joinpath("buses", f"{profile}.toml"))


class _Keys:
    """Typed access to one drive's table, naming the key in every error."""

    def __init__(self, path: str, where: str, table: dict[str, Any]) -> None:
        self.path, self.where, self.t = path, where, dict(table)

    def fail(self, key: str, accepts: str, got: Any = None) -> DescriptionError:
        tail = f", got {got!r}" if got is not None else ""
        return DescriptionError(f"{self.path}: {self.where}{key}: must be {accepts}{tail}")

    def int_(self, key: str, lo: int, hi: int, default: int | None = None,
             choices: tuple[int, ...] | None = None) -> int:
        v = self.t.pop(key, default)
        what = (f"one of {', '.join(map(str, choices))}" if choices
                else f"an integer in [{lo}, {hi}]")
        if v is None:
            raise self.fail(key, what + " (required)")
        if type(v) is not int or not lo <= v <= hi or (choices and v not in choices):
            raise self.fail(key, what, v)
        return v

    def opt_int(self, key: str, lo: int, hi: int) -> int | None:
        return self.int_(key, lo, hi) if key in self.t else None

    def float_(self, key: str, lo: float, hi: float, default: float) -> float:
        v = self.t.pop(key, default)
        if type(v) not in (int, float) or not lo <= v <= hi:
            raise self.fail(key, f"a number in [{lo:g}, {hi:g}]", v)
        return float(v)

    def str_(self, key: str, choices: tuple[str, ...], default: str | None) -> str:
        v = self.t.pop(key, default)
        if v not in choices:
            raise self.fail(key, f"one of {', '.join(choices)}", v)
        return str(v)


def _entry(keys: _Keys, key: str, v: Any) -> tuple[int, int]:
    if (not isinstance(v, list) or len(v) != 2 or any(type(x) is not int for x in v)
            or not 0x1000 <= v[0] <= 0xFFFF or not 0 <= v[1] <= 0xFF):
        raise keys.fail(key, "a list of [index, subindex] pairs (index 0x1000..0xFFFF, "
                        "subindex 0..255)", v)
    return int(v[0]), int(v[1])


def _pdos(keys: _Keys, kind: str) -> list[PdoSpec]:
    table = keys.t.pop(kind, {})
    if not isinstance(table, dict):
        raise keys.fail(kind, "a table of PDO numbers 1..512", table)
    out = []
    for num, spec in table.items():
        if not num.isdigit() or not 1 <= int(num) <= 512 or not isinstance(spec, dict):
            raise keys.fail(f"{kind}.{num}", "a table named by a PDO number 1..512", spec)
        sub = _Keys(keys.path, f"{keys.where}{kind}.{num}.", spec)
        raw = sub.t.pop("mapping", None)
        if not isinstance(raw, list) or not 1 <= len(raw) <= 8:
            raise sub.fail("mapping", "a list of 1..8 [index, subindex] pairs", raw)
        mapping = tuple(_entry(sub, "mapping", e) for e in raw)
        trans = sub.int_("transmission", 0, 255, 1 if kind == "tpdo" else 255,
                         choices=(*range(0, 241), 254, 255))
        _no_more(sub)
        out.append(PdoSpec(int(num), kind == "tpdo", mapping, trans))
    return out


def _sdo(keys: _Keys) -> tuple[SdoWrite, ...]:
    raw = keys.t.pop("sdo", [])
    if not isinstance(raw, list):
        raise keys.fail("sdo", "an array of tables {index, subindex, value}", raw)
    out = []
    for k, w in enumerate(raw):
        if not isinstance(w, dict):
            raise keys.fail(f"sdo[{k}]", "a table {index, subindex, value}", w)
        sub = _Keys(keys.path, f"{keys.where}sdo[{k}].", w)
        idx = sub.int_("index", 0x1000, 0xFFFF)
        si = sub.int_("subindex", 0, 255, 0)
        val = sub.t.pop("value", None)
        if type(val) not in (int, float):
            raise sub.fail("value", "a number", val)
        _no_more(sub)
        out.append(SdoWrite(idx, si, val))
    return tuple(out)


def _no_more(keys: _Keys) -> None:
    if keys.t:
        key = sorted(keys.t)[0]
        raise keys.fail(key, "absent: not a key of the drive description (SPEC.md, \"Driving "
                        "other drives\")")


def _drive(path: Path, k: int, table: dict[str, Any]) -> Drive:
    keys = _Keys(str(path), f"drive[{k}].", table)
    node = keys.int_("node_id", 1, 127)
    joint = keys.int_("joint", 1, 2)
    eds_rel = keys.t.pop("eds", None)
    if not isinstance(eds_rel, str):
        raise keys.fail("eds", "the path of the drive's EDS, relative to the description",
                        eds_rel)
    eds = (path.parent / eds_rel).resolve()
    if not eds.is_file():
        raise keys.fail("eds", "an existing EDS file (relative to the description)", eds_rel)
    dtype = keys.int_("device_type", 0, 0xFFFF_FFFF, 0x0002_0192)
    if dtype & 0xFFFF != CIA402_PROFILE:
        raise keys.fail("device_type", "a CiA 402 device type (bits 0..15 = 0x0192)", hex(dtype))
    exts = keys.t.pop("extensions", [])
    if not isinstance(exts, list) or any(e not in EXTENSIONS for e in exts):
        raise keys.fail("extensions", f"a list of {', '.join(EXTENSIONS)}", exts)
    fdc = keys.int_("fdc_mode", -128, 127, 10, choices=tuple(FDC_MODES))
    if fdc == -1 and "mode-1" not in exts:
        raise keys.fail("fdc_mode", "10 unless extensions has mode-1", fdc)
    reference = keys.str_("reference", REFERENCES, "homing")
    homing_t = keys.t.pop("homing", None)
    homing = None
    if homing_t is not None:
        if not isinstance(homing_t, dict):
            raise keys.fail("homing", "a table {method, speed_switch, speed_zero, acceleration}",
                            homing_t)
        hk = _Keys(str(path), f"{keys.where}homing.", homing_t)
        homing = Homing(hk.int_("method", -128, 127), hk.int_("speed_switch", 1, 2**31 - 1),
                        hk.int_("speed_zero", 1, 2**31 - 1), hk.int_("acceleration", 1, 2**31 - 1),
                        hk.int_("offset", -2**31, 2**31 - 1, 0),
                        hk.float_("timeout_s", 0.1, 600.0, 30.0))
        _no_more(hk)
    if reference == "homing" and homing is None:
        raise keys.fail("homing", "a table {method, speed_switch, speed_zero, acceleration} "
                        "when reference = \"homing\"")
    timing = Timing(keys.float_("bootup_s", 0.01, 600.0, DEFAULT_BOOTUP_S),
                    keys.float_("transition_s", 0.0005, 10.0, DEFAULT_TRANSITION_S),
                    keys.float_("enable_s", 0.0005, 60.0, DEFAULT_TRANSITION_S),
                    keys.float_("feedback_window_ms", 0.6, 50.0, DEFAULT_FEEDBACK_WINDOW_MS),
                    keys.float_("sdo_timeout_s", 0.01, 10.0, DEFAULT_SDO_TIMEOUT_S))
    drive = Drive(
        node_id=node, joint=joint, eds=str(eds), device_type=dtype,
        vendor_id=keys.opt_int("vendor_id", 0, 0xFFFF_FFFF),
        product_code=keys.opt_int("product_code", 0, 0xFFFF_FFFF),
        revision_major=keys.opt_int("revision_major", 0, 0xFFFF),
        counts_per_rev=keys.int_("counts_per_rev", 1, 2**31 - 1, 65536),
        demand_scale=keys.float_("demand_scale", 1e-6, 1e6, 1.0),
        fdc_mode=fdc, ij_mode=keys.int_("ij_mode", -128, 127, 1, choices=tuple(IJ_MODES)),
        reference=reference, homing=homing,
        max_torque=keys.opt_int("max_torque", 0, 0xFFFF),
        extensions=frozenset(exts), timing=timing, sdo=_sdo(keys),
        pdos=tuple(_pdos(keys, "rpdo") + _pdos(keys, "tpdo")))
    _no_more(keys)
    return drive


def load(path: str | Path) -> Bus:
    """Read and check a bus description; :class:`DescriptionError` (one line) if it is bad."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DescriptionError(f"{p}: cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise DescriptionError(f"{p}: not TOML ({exc})") from None
    defaults = doc.pop("defaults", {})
    drives = doc.pop("drive", None)
    if doc:
        raise DescriptionError(f"{p}: {sorted(doc)[0]}: must be absent: a description holds "
                               "[defaults] and [[drive]] only")
    if not isinstance(defaults, dict):
        raise DescriptionError(f"{p}: defaults: must be a table")
    if not isinstance(drives, list) or not drives or not all(isinstance(d, dict) for d in drives):
        raise DescriptionError(f"{p}: drive: must be an array of tables ([[drive]]), at least one")
    out = tuple(_drive(p, k, _merged(defaults, d)) for k, d in enumerate(drives))
    ids = [d.node_id for d in out]
    if len(set(ids)) != len(ids):
        raise DescriptionError(f"{p}: drive[].node_id: must be distinct, got {ids}")
    joints = sorted(d.joint for d in out)
    if joints != list(range(1, len(out) + 1)):
        raise DescriptionError(f"{p}: drive[].joint: must name each joint once, got {joints}")
    return Bus(str(p), out)


def _merged(defaults: dict[str, Any], drive: dict[str, Any]) -> dict[str, Any]:
    out = dict(defaults)
    for key, v in drive.items():
        if isinstance(v, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **v}
        else:
            out[key] = v
    return out
