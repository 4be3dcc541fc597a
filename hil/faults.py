"""Fault injectors for scenarios, on every layer of the embedded rig, all in virtual time.

Each injector is armed by :meth:`Fault.arm` at the start of the scenario's movement (tick ``t0``)
with its window ``[t0 + from_s, t0 + until_s)``; every random choice comes from the scenario's
seeded :class:`random.Random`, so a scenario and seed replay byte for byte.

Layers and kinds (the TOML ``kind``):

* bus, at the sender (the frame changes before it reaches the bus; the log shows the wire):
  ``drop`` (probability, or the first ``count`` matching frames: a burst), ``delay`` (fixed delay
  plus uniform jitter), ``duplicate``, ``reorder`` (a frame is held back and sent after the
  sender's next frame with the same id), ``truncate`` (short frames);
* bus, on the wire (:class:`~hil.canbus.model.CanBusModel`): ``corrupt`` (CRC errors: error
  frames and automatic retransmission), ``error_frames`` (disturbances at random instants),
  ``bus_off`` (every transmission of a node destroyed for the window: its TEC climbs, it goes
  bus-off, recovers after 128 x 11 recessive bits, and again, until the window ends), ``babbler``
  (an extra node sending high-priority frames back to back);
* timing: ``clock_drift`` (an axis's MSRC runs fast by ``ppm``), ``stall`` (the task table stops);
* sensors and plant: ``resolver_stuck``, ``resolver_noise``, ``resolver_offset``, ``supply_sag``;
* nodes: ``master_crash`` (nothing the master sends reaches the bus any more), ``axis_reset`` (a
  power-on reset of an axis).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hil.canbus import ErrorFrame, Transmission
from hil.canbus.records import BusEvent, NodeName
from hil.embedded_bus import MASTER, EmbeddedBus
from hil.rig import Rig
from protocol.timing import TICK_HZ

#: The babbling node's name on the bus, and the identifier it babbles on: it beats SYNC (0x080) and
#: every PDO, only NMT (0x000) beats it; node id 127 is the master's, so the axes ignore it.
BABBLER: str = "babbler"
BABBLER_ID: int = 0x07F


@dataclass
class FaultCounters:
    """What the injectors did (the scenario's measured figures)."""

    dropped: int = 0
    delayed: int = 0
    duplicated: int = 0
    reordered: int = 0
    truncated: int = 0
    corrupted: int = 0
    disturbances: int = 0
    babbled: int = 0
    onset_tick: int | None = None  #: when the first fault took effect [ticks]
    by_kind: dict[str, int] = field(default_factory=dict)


@dataclass
class Fault:
    """One ``[[fault]]`` table: ``kind``, window, targets and the kind's parameters."""

    kind: str
    from_s: float = 0.0  #: window start after the movement starts [s]
    until_s: float = 1e9  #: window end after the movement starts [s]
    nodes: tuple[NodeName, ...] = ()  #: senders / axes concerned (empty: all)
    ids: tuple[int, ...] = ()  #: identifiers concerned (empty: all)
    params: dict[str, Any] = field(default_factory=dict)

    def covers(self, node: NodeName, can_id: int) -> bool:
        return (not self.nodes or node in self.nodes) and (not self.ids or can_id in self.ids)


#: kind -> parameters it accepts (with their defaults).
KINDS: dict[str, dict[str, Any]] = {
    "drop": {"probability": 1.0, "count": 0},
    "delay": {"delay_us": 0.0, "jitter_us": 0.0, "probability": 1.0},
    "duplicate": {"probability": 0.1},
    "reorder": {"probability": 0.05},
    "truncate": {"probability": 0.05, "length": 1},
    "corrupt": {"probability": 0.02},
    "error_frames": {"rate_hz": 50.0},
    "bus_off": {},
    "babbler": {"dlc": 8},
    "clock_drift": {"ppm": 1000.0},
    "stall": {"duration_ms": 5.0},
    "resolver_stuck": {},
    "resolver_noise": {"amplitude_counts": 64},
    "resolver_offset": {"offset_counts": 200},
    "supply_sag": {"fraction": 0.7},
    "master_crash": {},
    "axis_reset": {},
}
SENDER_KINDS = ("drop", "delay", "duplicate", "reorder", "truncate")
#: parameter -> (lowest, highest) value it accepts, inclusive (scenario files and live injection)
PARAM_RANGES: dict[str, tuple[float, float]] = {
    "probability": (0.0, 1.0), "count": (0, 1_000_000), "delay_us": (0.0, 1e6),
    "jitter_us": (0.0, 1e6), "length": (0, 8), "rate_hz": (0.0, 1e5), "dlc": (0, 8),
    "ppm": (-1e5, 1e5), "duration_ms": (0.0, 1e4), "amplitude_counts": (0, 65535),
    "offset_counts": (-65535, 65535), "fraction": (0.0, 1.0),
}
#: kinds that act on the rig itself (the axes' timing, sensors, supply, resets), not on a
#: simulated bus: the ones a live rig on a real or virtual CAN bus takes (``hil.live_faults``)
RIG_KINDS = ("stall", "axis_reset", "resolver_stuck", "resolver_noise", "resolver_offset",
             "supply_sag", "clock_drift")


class Injector:
    """All faults of one scenario, installed on the embedded bus, the rig and the plant."""

    def __init__(self, faults: list[Fault], bus: EmbeddedBus, rig: Rig, rng: random.Random) -> None:
        self.faults = faults
        self.bus = bus
        self.rig = rig
        self.rng = rng
        self.counters = FaultCounters()
        self._t0 = 0
        self._armed = False
        self._held: dict[tuple[NodeName, int], tuple[int, bytes]] = {}
        self._bursts: dict[int, int] = {}  # fault index -> frames left
        self._babbling = False
        self._babble_until = 0
        self._boff: list[tuple[NodeName, int]] = []  # (node, until tick)
        if any(f.kind in SENDER_KINDS for f in faults):
            bus.sender_filter = self._filter
        bus.observers.append(self._on_event)

    def window(self, f: Fault, t0: int | None = None) -> tuple[int, int]:
        """The fault's window [ticks], from ``t0`` (default: the scenario's movement start)."""
        base = self._t0 if t0 is None else t0
        return (base + int(round(f.from_s * TICK_HZ)), base + int(round(min(f.until_s, 1e6) * TICK_HZ)))

    def _onset(self, tick: int, kind: str) -> None:
        c = self.counters
        if c.onset_tick is None:
            c.onset_tick = tick
        c.by_kind[kind] = c.by_kind.get(kind, 0) + 1

    # ---------------------------------------------------------------- arming
    def arm(self, t0: int) -> None:
        """Start the scenario's clock at tick ``t0`` (the start of the movement)."""
        self._t0 = t0
        self._armed = True
        for i, f in enumerate(self.faults):
            start, end = self.window(f)
            if f.kind == "drop" and f.params["count"]:
                self._bursts[i] = int(f.params["count"])
            action = _ACTIONS.get(f.kind)
            if action is not None:
                self.bus.at(start, _Bound(action, self, f, start, end))

    def arm_one(self, f: Fault, t0: int) -> tuple[int, int]:
        """Arm one more fault of :data:`RIG_KINDS`, its window counted from tick ``t0`` (live
        injection: ``t0`` is the tick it arrives at); returns the window [ticks]."""
        if f.kind not in RIG_KINDS:
            raise ValueError(f"kind {f.kind!r} is not one of the rig's own: {', '.join(RIG_KINDS)}")
        self._armed = True
        self.faults.append(f)
        start, end = self.window(f, t0)
        self.bus.at(start, _Bound(_ACTIONS[f.kind], self, f, start, end))
        return start, end

    # ---------------------------------------------------------------- sender side
    def _filter(self, node: NodeName, tick: int, can_id: int, data: bytes) -> list[tuple[int, int, bytes]]:
        out = [(0, can_id, data)]
        if not self._armed:
            return out
        rng = self.rng
        c = self.counters
        for i, f in enumerate(self.faults):
            if f.kind not in SENDER_KINDS or not f.covers(node, can_id):
                continue
            start, end = self.window(f)
            if not start <= tick < end:
                continue
            p = f.params
            if f.kind == "drop":
                left = self._bursts.get(i)
                if left is not None:
                    if left <= 0:
                        continue
                    self._bursts[i] = left - 1
                elif rng.random() >= p["probability"]:
                    continue
                c.dropped += 1
                self._onset(tick, f.kind)
                out = []
            elif f.kind == "delay" and rng.random() < p["probability"]:
                d_us = p["delay_us"] + rng.uniform(0.0, p["jitter_us"])
                d = int(round(d_us * 1e-6 * TICK_HZ))
                if d > 0:
                    c.delayed += 1
                    self._onset(tick, f.kind)
                    out = [(dt + d, cid, dd) for dt, cid, dd in out]
            elif f.kind == "duplicate" and out and rng.random() < p["probability"]:
                c.duplicated += 1
                self._onset(tick, f.kind)
                out = out + out[:1]
            elif f.kind == "truncate" and out and rng.random() < p["probability"]:
                n = int(p["length"])
                if len(data) > n:
                    c.truncated += 1
                    self._onset(tick, f.kind)
                    out = [(dt, cid, dd[:n]) for dt, cid, dd in out]
            elif f.kind == "reorder" and out:
                key = (node, can_id)
                held = self._held.pop(key, None)
                if held is None and rng.random() < p["probability"]:
                    self._held[key] = (out[0][1], out[0][2])
                    c.reordered += 1
                    self._onset(tick, f.kind)
                    out = out[1:]
                elif held is not None:
                    out = out + [(0, held[0], held[1])]  # the held frame goes after this one
        return out

    # ---------------------------------------------------------------- on the wire
    def _on_event(self, ev: BusEvent) -> None:
        if isinstance(ev, ErrorFrame):
            now = self.bus.now
            for node, until in self._boff:
                if ev.sender == node and now < until:
                    self.bus.model.corrupt_next(node, 1)  # the transceiver stays broken
        elif isinstance(ev, Transmission) and ev.sender == BABBLER:
            self.counters.babbled += 1
            if self.bus.now < self._babble_until:
                self.bus.model.submit(BABBLER, self.bus.model.now, BABBLER_ID, bytes(8))

    def start_bus_off(self, f: Fault, start: int, end: int) -> None:
        for node in f.nodes or (1,):
            self._boff.append((node, end))
            self.bus.model.corrupt_next(node, 1)
        self._onset(start, f.kind)

    def start_babbler(self, f: Fault, start: int, end: int) -> None:
        self._babble_until = end
        m = self.bus.model
        for _ in range(2):  # two queued: the next one is always ready when the bus goes idle
            m.submit_at_tick(BABBLER, start, BABBLER_ID, bytes(int(f.params["dlc"])))
        self._onset(start, f.kind)

    def start_corrupt(self, f: Fault, start: int, end: int) -> None:
        """Each transmission (of the nodes concerned) in the window fails with the probability."""
        p = f.params["probability"]
        self._onset(start, f.kind)

        def hit(ev: BusEvent) -> None:
            if isinstance(ev, Transmission | ErrorFrame) and ev.sender is not None and \
                    ev.sender != BABBLER and (not f.nodes or ev.sender in f.nodes) and \
                    start <= self.bus.now < end and self.rng.random() < p:
                self.bus.model.corrupt_next(ev.sender, 1)
                self.counters.corrupted += 1

        self.bus.observers.append(hit)

    def start_error_frames(self, f: Fault, start: int, end: int) -> None:
        """Disturbances at Poisson instants of ``rate_hz`` over the window."""
        tb = self.bus.model.timebase
        rate = f.params["rate_hz"]
        t = start / TICK_HZ
        end_s = end / TICK_HZ
        while True:
            t += self.rng.expovariate(rate)
            if t >= end_s:
                break
            tick = int(t * TICK_HZ)

            def disturb(now: int, tick: int = tick) -> None:
                b = max(self.bus.model.now, tb.tick_to_bits_ceil(now))
                if self.bus.model.error_frame_at(b):
                    self.counters.disturbances += 1

            self.bus.at(tick, disturb)
        self._onset(start, f.kind)


class _Bound:
    def __init__(self, fn: Callable[[Injector, Fault, int, int], None], inj: Injector, f: Fault,
                 start: int, end: int) -> None:
        self.fn, self.inj, self.f, self.start, self.end = fn, inj, f, start, end

    def __call__(self, tick: int) -> None:
        self.fn(self.inj, self.f, self.start, self.end)


def _axes(inj: Injector, f: Fault) -> list[int]:
    ids = inj.rig.node_ids
    return [ids.index(n) for n in (f.nodes or ids) if n in ids]


def _stall(inj: Injector, f: Fault, start: int, end: int) -> None:
    for i in _axes(inj, f):
        inj.rig.firmwares[i].inject_stall(int(round(f.params["duration_ms"] * 1e-3 * TICK_HZ)))
    inj._onset(start, f.kind)


def _reset(inj: Injector, f: Fault, start: int, end: int) -> None:
    for i in _axes(inj, f):
        inj.rig.firmwares[i]._power_up()  # a power-on reset (brown-out): the firmware's own path
    inj._onset(start, f.kind)


def _master_crash(inj: Injector, f: Fault, start: int, end: int) -> None:
    previous = inj.bus.sender_filter

    def silent(node: NodeName, tick: int, can_id: int, data: bytes) -> list[tuple[int, int, bytes]]:
        if node == MASTER:
            inj.counters.dropped += 1
            return []
        return list(previous(node, tick, can_id, data)) if previous else [(0, can_id, data)]

    inj.bus.sender_filter = silent
    inj._onset(start, f.kind)


def _faulty_rdc(inj: Injector, f: Fault, healthy: Callable[[], int], end: int,
                rng: random.Random) -> Callable[[], int]:
    """The RDC port read through the fault until ``end`` [ticks]: frozen, noisy or offset."""
    frozen = healthy()
    a = int(f.params.get("amplitude_counts", 0))
    off = int(f.params.get("offset_counts", 0))
    kind = f.kind

    def read() -> int:
        if inj.bus.now >= end:
            return healthy()
        if kind == "resolver_stuck":
            return frozen
        if kind == "resolver_noise":
            return (healthy() + rng.randint(-a, a)) & 0xFFFF
        return (healthy() + off) & 0xFFFF

    return read


def _resolver(inj: Injector, f: Fault, start: int, end: int) -> None:
    rng = inj.rng
    for i in _axes(inj, f):
        board = inj.rig.firmwares[i].board
        board.rdc = _faulty_rdc(inj, f, board.rdc, end, rng)
    inj._onset(start, f.kind)


def set_supply(rig: Rig, volts: float) -> None:
    """Change the plant's PWM supply [V] now (both motors share it): the reference path's motors
    and the fast kernels' constant (index 24 of ``Plant._k``, see ``hil/plant/model.py``)."""
    plant = rig.plant
    for mo in plant.motors:
        mo.Vs = volts
    k = list(plant._k)
    k[24] = volts
    plant._k = tuple(k)
    plant._k_arr[24] = volts


def _supply(inj: Injector, f: Fault, start: int, end: int) -> None:
    nominal = inj.rig.params.motor.supply_V
    set_supply(inj.rig, nominal * float(f.params["fraction"]))
    inj.bus.at(end, lambda tick: set_supply(inj.rig, nominal))
    inj._onset(start, f.kind)


def _drift(inj: Injector, f: Fault, start: int, end: int) -> None:
    """An axis whose MSRC runs ``ppm`` fast: one extra tick every 1e6 / ppm ticks."""
    every = max(1, int(round(1e6 / float(f.params["ppm"]))))
    for i in _axes(inj, f):
        fw = inj.rig.firmwares[i]
        base = fw.tick
        count = [0]

        def tick(base: Callable[[], None] = base, count: list[int] = count) -> None:
            base()
            count[0] += 1
            if count[0] >= every and inj.bus.now < end:
                count[0] = 0
                base()

        fw.tick = tick  # type: ignore[method-assign]
    inj._onset(start, f.kind)


_ACTIONS: dict[str, Callable[[Injector, Fault, int, int], None]] = {
    "bus_off": Injector.start_bus_off,
    "babbler": Injector.start_babbler,
    "corrupt": Injector.start_corrupt,
    "error_frames": Injector.start_error_frames,
    "stall": _stall,
    "axis_reset": _reset,
    "master_crash": _master_crash,
    "resolver_stuck": _resolver,
    "resolver_noise": _resolver,
    "resolver_offset": _resolver,
    "supply_sag": _supply,
    "clock_drift": _drift,
}
