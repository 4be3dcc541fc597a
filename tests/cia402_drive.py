"""A CiA 402 drive written from python-canopen's LocalNode and the CiA 301/402 text alone (nothing
from ``axis_fw`` or ``protocol``), and a virtual clock that runs it in lockstep with the master.

The drive is what an integrator meets: its own object dictionary (exported as an EDS for the
master), NMT with boot-up and heartbeat (LocalNode's NmtSlave, its periodic task run on the
virtual clock), SDO (LocalNode's SdoServer), PDOs with the mapping CiA 402 drives commonly ship
(RPDO1 = controlword, RPDO2 = controlword + modes of operation, TPDO1 = statusword, TPDO2 =
statusword + modes of operation display), dynamic mapping writable in PRE-OPERATIONAL, the CiA 402
state machine with a transition latency, and the modes cyclic synchronous torque (10), cyclic
synchronous position (8), profile position (1) and homing (6) on a one-inertia motor.

It also watches the master: :attr:`Cia402Drive.unread_rpdos` counts every RPDO frame that arrived
on a PDO whose communication and mapping parameters the master had not read back (over SDO)
since they last changed, which is how a frame reaches the controlword "other than through a
mapping the master read back".
"""

from __future__ import annotations

import asyncio
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
from canopen import objectdictionary as cod
from canopen.sdo import SdoAbortedError

DEVICE_TYPE = 0x0002_0192  #: CiA 402 servo drive
VENDOR, PRODUCT, REVISION = 0x0000_0ABC, 0x0000_4020, 0x0001_0003
NOT_VALID = 0x8000_0000
#: CiA 402 statusword bits 0..6 per state (Table "state coding").
SW = {"switch on disabled": 0x40, "ready to switch on": 0x21, "switched on": 0x23,
      "operation enabled": 0x27, "quick stop active": 0x07, "fault": 0x08}
#: motor: acceleration per per mille of torque [counts/s^2], viscous friction [1/s]
ACC_PER_PERMILLE, FRICTION = 400.0, 2.0
#: csp: the position loop reaches the target taken at a SYNC in this part of a SYNC period
CSP_SETTLE = 0.8


def _var(index: int, sub: int, name: str, dtype: int, access: str, default: int = 0) -> cod.ODVariable:
    v = cod.ODVariable(name, index, sub)
    v.data_type, v.access_type, v.default = dtype, access, default
    v.pdo_mappable = True
    return v


def _record(index: int, name: str, subs: list[cod.ODVariable], array: bool = False) -> Any:
    r = cod.ODArray(name, index) if array else cod.ODRecord(name, index)
    for v in subs:
        r.add_member(v)
    return r


def object_dictionary(node_id: int, fixed: tuple[tuple[int, ...], ...] | None = None,
                      device_type: int = DEVICE_TYPE, product: int = PRODUCT,
                      revision: int = REVISION, modes: int = 0x2A1) -> cod.ObjectDictionary:
    """The drive's dictionary. ``fixed``: per PDO (RPDO1, RPDO2, TPDO1, TPDO2) the objects its
    read-only mapping holds; None: the commonly shipped mapping, writable. ``modes``: 0x6502
    (CiA 402: bit 0 pp, 5 homing, 7 csp, 9 cst)."""
    U8, U16, U32, I8, I16, I32 = (cod.UNSIGNED8, cod.UNSIGNED16, cod.UNSIGNED32, cod.INTEGER8,
                                  cod.INTEGER16, cod.INTEGER32)
    od = cod.ObjectDictionary()
    od.add_object(_var(0x1000, 0, "Device type", U32, "ro", device_type))
    od.add_object(_var(0x1001, 0, "Error register", U8, "ro", 0))
    od.add_object(_var(0x1006, 0, "Communication cycle period", U32, "rw", 0))
    od.add_object(_var(0x1017, 0, "Producer heartbeat time", U16, "rw", 100))
    od.add_object(_record(0x1018, "Identity object", [
        _var(0x1018, 0, "Number of entries", U8, "ro", 4),
        _var(0x1018, 1, "Vendor-ID", U32, "ro", VENDOR),
        _var(0x1018, 2, "Product code", U32, "ro", product),
        _var(0x1018, 3, "Revision number", U32, "ro", revision),
        _var(0x1018, 4, "Serial number", U32, "ro", 1)]))
    shipped = ((0x6040,), (0x6040, 0x6060), (0x6041,), (0x6041, 0x6061))
    maps = fixed if fixed is not None else shipped
    access = "ro" if fixed is not None else "rw"
    sizes = {0x6040: 16, 0x6041: 16, 0x6060: 8, 0x6061: 8, 0x6064: 32, 0x6071: 16, 0x6077: 16,
             0x607A: 32}
    for k, (comm, base) in enumerate(((0x1400, 0x200), (0x1401, 0x300), (0x1800, 0x180),
                                      (0x1801, 0x280))):
        tx = comm >= 0x1800
        od.add_object(_record(comm, f"{'T' if tx else 'R'}PDO{k % 2 + 1} communication", [
            _var(comm, 0, "Highest sub-index", U8, "ro", 2),
            _var(comm, 1, "COB-ID", U32, access, base + node_id),
            _var(comm, 2, "Transmission type", U8, access, 1 if tx else 255)]))
        entries = [(i << 16) | sizes[i] for i in maps[k]]
        od.add_object(_record(comm + 0x200, f"PDO mapping {comm + 0x200:04X}", [
            _var(comm + 0x200, 0, "Number of entries", U8, access, len(entries)),
            *(_var(comm + 0x200, s, f"Mapped object {s}", U32, access,
                   entries[s - 1] if s <= len(entries) else 0) for s in range(1, 9))]))
    for index, name, dtype, acc in (
            (0x6040, "Controlword", U16, "rw"), (0x6041, "Statusword", U16, "ro"),
            (0x6060, "Modes of operation", I8, "rw"), (0x6061, "Modes of operation display", I8, "ro"),
            (0x6064, "Position actual value", I32, "ro"), (0x606C, "Velocity actual value", I32, "ro"),
            (0x6071, "Target torque", I16, "rw"), (0x6072, "Max torque", U16, "rw"),
            (0x6077, "Torque actual value", I16, "ro"), (0x607A, "Target position", I32, "rw"),
            (0x607C, "Home offset", I32, "rw"), (0x6081, "Profile velocity", U32, "rw"),
            (0x6083, "Profile acceleration", U32, "rw"), (0x6084, "Profile deceleration", U32, "rw"),
            (0x6098, "Homing method", I8, "rw"), (0x609A, "Homing acceleration", U32, "rw"),
            (0x6502, "Supported drive modes", U32, "ro")):
        od.add_object(_var(index, 0, name, dtype, acc, modes if index == 0x6502 else 0))
    od.add_object(_record(0x6099, "Homing speeds", [
        _var(0x6099, 0, "Number of entries", U8, "ro", 2),
        _var(0x6099, 1, "Speed during search for switch", U32, "rw", 1000),
        _var(0x6099, 2, "Speed during search for zero", U32, "rw", 100)], array=True))
    return od


def write_eds(path: str, od: cod.ObjectDictionary) -> str:
    cod.export_od(od, path, doc_type="eds")
    return path


class _Task:
    """LocalNode's periodic transmission (heartbeat), on the virtual clock."""

    def __init__(self, net: VirtualNetwork, can_id: int, data: bytes, period: float) -> None:
        self.net, self.can_id, self.data, self.period = net, can_id, bytes(data), period
        self.due = net.now + period
        self.stopped = False

    def stop(self) -> None:
        self.stopped = True

    def update(self, data: bytes) -> None:
        self.data = bytes(data)


class VirtualNetwork(canopen.Network):
    """python-canopen's network on the virtual clock: sends go to a list, periodic tasks are
    stepped by :meth:`advance` (canopen's docs: "may be overridden ... with a custom backend")."""

    def __init__(self) -> None:
        super().__init__()
        self.now = 0.0
        self.out: list[tuple[int, bytes]] = []
        self.tasks: list[_Task] = []

    def send_message(self, can_id: int, data: Any, remote: bool = False) -> None:
        self.out.append((can_id, bytes(data)))

    def send_periodic(self, can_id: int, data: Any, period: float, remote: bool = False) -> Any:
        task = _Task(self, can_id, data, period)
        self.tasks.append(task)
        return task

    def advance(self, t: float) -> None:
        self.now = t
        for task in self.tasks:
            while not task.stopped and task.due <= t + 1e-12:
                self.out.append((task.can_id, task.data))
                task.due += task.period
        self.tasks = [k for k in self.tasks if not k.stopped]

    def next_due(self) -> float:
        return min((k.due for k in self.tasks if not k.stopped), default=float("inf"))


@dataclass
class Behaviour:
    """How this drive departs from a well-behaved one (for the refusal tests)."""

    ignores_torque: bool = False  #: accepts 0x6071 but the motor never moves
    #: drops to SWITCH ON DISABLED at this SYNC after enable (None: never)
    disables_at_sync: int | None = None
    bootup_s: float = 0.3
    transition_s: float = 0.01


@dataclass
class Cia402Drive:
    node_id: int
    od: cod.ObjectDictionary
    behaviour: Behaviour = field(default_factory=Behaviour)

    def __post_init__(self) -> None:
        self.net = VirtualNetwork()
        self.node = canopen.LocalNode(self.node_id, self.od)
        self.net.add_node(self.node)
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self.net.subscribe(0, self._on_nmt)
        self.net.subscribe(0x80, self._on_sync)
        for base in (0x200, 0x300, 0x400, 0x500):
            self.net.subscribe(base + self.node_id, self._on_rpdo)
        self.state = "switch on disabled"
        self._pending: tuple[float, str] | None = None  #: (due, state) of a transition under way
        self.cw = 0
        self.pos, self.vel, self.torque = 0.0, 0.0, 0
        self.profile: tuple[float, float] | None = None  #: (target, velocity) of a pp move
        #: csp: (position, target, time) at the SYNC that took the target in force
        self.csp: tuple[float, float, float] | None = None
        self.boot_at: float | None = 0.0  #: power-on: boot-up after bootup_s
        self.read_back: set[int] = set()  #: PDO comm indices read back since their last change
        self._reads: dict[int, set[int]] = {}
        self.unread_rpdos = 0  #: RPDO frames on a PDO the master had not read back
        self.rpdo_frames = 0  #: RPDO frames received
        self.syncs_enabled = 0
        self.enabled_ever = False
        self.sync_period_s = 0.01
        self.boot_at = self.behaviour.bootup_s
        self.node.nmt._state = 0  # INITIALISING until the boot-up

    # ---------------------------------------------------------------- object access
    def raw(self, index: int, sub: int = 0) -> int:
        """An object's value as the drive holds it (not through the SDO server's callbacks)."""
        obj = self.od[index]
        var = obj if isinstance(obj, cod.ODVariable) else obj[sub]
        data = self.node.data_store.get(index, {}).get(sub)
        return int(var.decode_raw(data) if data is not None else var.default)

    def put(self, index: int, value: int, sub: int = 0) -> None:
        obj = self.od[index]
        var = obj if isinstance(obj, cod.ODVariable) else obj[sub]
        self.node.data_store.setdefault(index, {})[sub] = var.encode_raw(int(value))

    def _mapping(self, comm: int) -> list[tuple[int, int, int]]:
        mapi = comm + 0x200
        return [((w := self.raw(mapi, s)) >> 16, (w >> 8) & 0xFF, w & 0xFF)
                for s in range(1, self.raw(mapi, 0) + 1)]

    def _on_read(self, index: int, subindex: int, od: Any) -> Any:
        if 0x1400 <= index <= 0x1BFF:
            comm = index if index < 0x1600 or 0x1800 <= index < 0x1A00 else index - 0x200
            self._reads.setdefault(comm, set()).add((index, subindex))
            need = {(comm, 1), (comm + 0x200, 0)} | {(comm + 0x200, s)
                                                   for s in range(1, self.raw(comm + 0x200, 0) + 1)}
            if need <= self._reads[comm]:
                self.read_back.add(comm)
        if index == 0x6041:
            return self.statusword()
        if index == 0x6064:
            return int(round(self.pos))
        return None

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        if 0x1400 <= index <= 0x1BFF:
            if self.node.nmt.state != "PRE-OPERATIONAL":
                raise SdoAbortedError(0x08000022)  # CiA 301: not in the present device state
            comm = index if index < 0x1600 or 0x1800 <= index < 0x1A00 else index - 0x200
            if index >= 0x1600 and index not in range(0x1800, 0x1A00) and \
                    not self.raw(comm, 1) & NOT_VALID:
                raise SdoAbortedError(0x06040043)  # mapping changed while the PDO is valid
            self.read_back.discard(comm)
            self._reads.pop(comm, None)
        if index == 0x6040:
            self._controlword(struct.unpack("<H", data)[0])

    # ---------------------------------------------------------------- NMT
    def _on_nmt(self, can_id: int, data: bytes, ts: float) -> None:
        cmd, node = data[0], data[1]
        if node not in (0, self.node_id):
            return
        if cmd in (129, 130):  # reset node / communication: boot again
            self.node.nmt.stop_heartbeat()
            for index in list(self.node.data_store):
                if 0x1000 <= index < 0x2000:
                    del self.node.data_store[index]
            self.read_back.clear()
            self._reads.clear()
            self.boot_at = self.net.now + self.behaviour.bootup_s
        if cmd in (2, 128, 129, 130) and self.state == "operation enabled":
            self.state = "switch on disabled"  # leaving OPERATIONAL: the drive function stops

    def _boot(self) -> None:
        self.boot_at = None
        self.node.nmt.state = "INITIALISING"  # sends the boot-up message
        self.node.nmt.state = "PRE-OPERATIONAL"  # starts the heartbeat (0x1017)

    # ---------------------------------------------------------------- CiA 402
    def statusword(self) -> int:
        sw = SW[self.state] | 0x0200 | (0x10 if self.state != "switch on disabled" else 0)
        mode = self.raw(0x6060)
        if mode == 1 and self.profile is None:
            sw |= 0x0400  # target reached
        if mode == 1 and self.cw & 0x10 and self._acked:
            sw |= 0x1000  # set-point acknowledge
        if mode == 6 and self._homed:
            sw |= 0x1400
        if mode == 8 and self.state == "operation enabled":
            sw |= 0x1000  # csp: the drive follows the command value
        return sw

    _acked = False
    _homed = False

    def _controlword(self, cw: int) -> None:
        prev, self.cw = self.cw, cw
        s = self.state
        nxt = None
        if cw & 0x02 == 0:
            nxt = "switch on disabled"
        elif cw & 0x04 == 0:
            nxt = "switch on disabled" if s != "operation enabled" else "quick stop active"
        elif cw & 0x0F == 0x06 and s in ("switch on disabled", "switched on", "operation enabled"):
            nxt = "ready to switch on"
        elif cw & 0x0F == 0x07 and s in ("ready to switch on", "operation enabled"):
            nxt = "switched on"
        elif cw & 0x0F == 0x0F and s in ("switched on", "ready to switch on"):
            if self.node.nmt.state == "OPERATIONAL":
                nxt = "operation enabled"
        if nxt is not None and nxt != s:
            self._pending = (self.net.now + self.behaviour.transition_s, nxt)
        mode = self.raw(0x6060)
        if self.state == "operation enabled" and cw & 0x10 and not prev & 0x10:
            if mode == 1:
                target = self.raw(0x607A)
                if cw & 0x40:
                    target += int(round(self.pos))
                self.profile = (float(target), float(max(1, self.raw(0x6081))))
                self._acked = True
            elif mode == 6:
                self.pos, self.vel, self._homed = float(self.raw(0x607C)), 0.0, True
        if not cw & 0x10:
            self._acked = False

    # ---------------------------------------------------------------- PDOs
    def _on_rpdo(self, can_id: int, data: bytes, ts: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        for comm in (0x1400, 0x1401):
            cob = self.raw(comm, 1)
            if cob & NOT_VALID or cob & 0x7FF != can_id:
                continue
            self.rpdo_frames += 1
            if comm not in self.read_back:
                self.unread_rpdos += 1
            mapping = self._mapping(comm)
            if len(data) < sum(b for _, _, b in mapping) // 8:
                return  # shorter than its mapping: not used (CiA 301)
            off, cw = 0, None
            for index, sub, bits in mapping:  # the whole PDO is taken, then the controlword acts
                chunk = bytes(data[off:off + bits // 8])
                off += bits // 8
                if index == 0x6040:
                    cw = struct.unpack("<H", chunk)[0]
                self.node.data_store.setdefault(index, {})[sub] = chunk
            if cw is not None:
                self._controlword(cw)

    def _on_sync(self, can_id: int, data: bytes, ts: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        if self.state == "operation enabled":
            self.syncs_enabled += 1
            d = self.behaviour.disables_at_sync
            if d is not None and self.syncs_enabled >= d:
                self.state = "switch on disabled"
        values = {0x6041: self.statusword(), 0x6064: int(round(self.pos)),
                  0x6061: self.raw(0x6060), 0x6077: self.torque}
        for comm in (0x1800, 0x1801):
            cob = self.raw(comm, 1)
            if cob & NOT_VALID or self.raw(comm, 2) > 240:
                continue
            out = b""
            for index, sub, bits in self._mapping(comm):
                v = values.get(index, self.raw(index, sub))
                out += int(v).to_bytes(bits // 8, "little", signed=v < 0)
            self.net.send_message(cob & 0x7FF, out)
        if self.state == "operation enabled" and self.raw(0x6060) == 8:
            # CiA 402 csp: the target position 0x607A is taken at the SYNC
            self.csp = (self.pos, float(self.raw(0x607A)), self.net.now)
        else:
            self.csp = None

    # ---------------------------------------------------------------- time
    def step(self, dt: float) -> None:
        """The motor over ``dt`` [s]: cyclic torque drives an inertia; profile position moves
        at the profile velocity, cyclic synchronous position reaches the target taken at a SYNC
        at an even pace within ``CSP_SETTLE`` of a SYNC period (the drive's own position loop,
        idealised)."""
        enabled = self.state == "operation enabled"
        self.enabled_ever |= enabled
        mode = self.raw(0x6060)
        if enabled and mode == 10:
            self.torque = 0 if self.behaviour.ignores_torque else self.raw(0x6071)
            acc = ACC_PER_PERMILLE * self.torque - FRICTION * self.vel
            self.vel += acc * dt
            self.pos += self.vel * dt
        elif enabled and mode == 8:
            if self.csp is not None:
                start, target, t0 = self.csp
                x = min(1.0, (self.net.now - t0) / (CSP_SETTLE * self.sync_period_s))
                self.pos = start + (target - start) * x
            self.torque, self.vel = 0, 0.0
        elif enabled and mode == 1 and self.profile is not None:
            target, v = self.profile
            step = v * dt
            if abs(target - self.pos) <= step:
                self.pos, self.profile = target, None
            else:
                self.pos += step if target > self.pos else -step
            self.vel = 0.0
        else:
            self.torque, self.vel = 0, 0.0

    def advance(self, t: float) -> None:
        if self.boot_at is not None and t >= self.boot_at - 1e-12:
            self.net.now = self.boot_at
            self._boot()
        if self._pending is not None and t >= self._pending[0] - 1e-12:
            self.state = self._pending[1]
            self._pending = None
        self.net.advance(t)

    def next_event(self) -> float:
        times = [self.net.next_due()]
        if self.boot_at is not None:
            times.append(self.boot_at)
        if self._pending is not None:
            times.append(self._pending[0])
        return min(times)


class MasterBus(can.BusABC):
    """The master's side of the virtual bus: sends are queued for the clock to deliver."""

    def __init__(self) -> None:
        self.sent: list[tuple[float, int, bytes]] = []
        self.rx: list[can.Message] = []
        self.now: Callable[[], float] = lambda: 0.0
        super().__init__(channel="cia402-virtual")
        self.channel_info = "cia402 virtual"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append((self.now(), msg.arbitration_id, bytes(msg.data)))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return (self.rx.pop(0) if self.rx else None), False


class VirtualClock:
    """The master's clock: each sleep delivers the master's frames to the drives 0.2 ms after
    they were sent (the bus), steps the motors every 0.1 ms and fires the drives' timers, in
    virtual time; nothing waits on the wall clock."""

    LATENCY_S = 0.0002
    STEP_S = 0.0001

    def __init__(self, bus: MasterBus, drives: list[Cia402Drive]) -> None:
        self.bus, self.drives = bus, drives
        self.t = 0.0
        self._delivered = 0
        self._next_step = 0.0
        bus.now = self.now

    def now(self) -> float:
        return self.t

    async def sleep_until(self, t_s: float) -> None:
        while True:
            cands = [t_s, self._next_step]
            if self._delivered < len(self.bus.sent):
                cands.append(self.bus.sent[self._delivered][0] + self.LATENCY_S)
            cands += [d.next_event() for d in self.drives]
            t = max(self.t, min(cands))
            self.t = t
            for d in self.drives:
                d.advance(t)
            while self._delivered < len(self.bus.sent) and \
                    self.bus.sent[self._delivered][0] + self.LATENCY_S <= t + 1e-12:
                _, can_id, data = self.bus.sent[self._delivered]
                self._delivered += 1
                for d in self.drives:
                    d.net.notify(can_id, bytearray(data), t)
            if t >= self._next_step - 1e-12:
                for d in self.drives:
                    d.step(self.STEP_S)
                self._next_step = t + self.STEP_S
            for d in self.drives:
                for can_id, data in d.net.out:
                    self.bus.rx.append(can.Message(arbitration_id=can_id, data=data,
                                                   is_extended_id=False, timestamp=t))
                d.net.out.clear()
            if t >= t_s - 1e-12:
                break
        await asyncio.sleep(0)
