"""What the view shows, computed from the CAN frames alone (a live run and a replayed log are the
same stream): each node's NMT state (heartbeats) and CiA 402 state (the FEEDBACK's statusword),
the joint angles (FEEDBACK positions), the demands (STATUS: applied; DEMAND: sent), the reference
of a profile-position move (the MOVE frame's cycloid, Eq 5-3, from where the axis was when the
move started), EMCYs, bus load per sender and in all, the timing figures (SDO round trip,
heartbeat jitter, SYNC-to-FEEDBACK delay) and a trace decoded against the DBC
(``protocol.messages``) and the EDS (:mod:`hil.view.sdo_trace`). One thing is not on the bus: the
faults injected into a live rig (``hil rig --control --view``), given by :meth:`ViewState.injected`.

Not thread-safe: one sampler thread feeds it and takes its snapshots (:mod:`hil.view.server`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import canopen

from hil.canbus.bits import frame_bits_with_ifs
from hil.view.sdo_trace import SdoTracker
from master.experiment import COUNTS_PER_RAD
from master.kinematics import LINK_M, elbow_position, tip_position
from master.master import default_eds
from master.trajectories import cycloid
from protocol import messages as m
from protocol.cia402 import Mode, state_of
from protocol.errors import DecodeError
from protocol.faults import FaultCode
from protocol.states import NmtState
from protocol.timing import BITRATE

#: The master's node id (its heartbeat, 0x77F).
MASTER_NODE = 127
#: Plot samples: at most one per axis per this much bus time [s], over the last window [s].
SERIES_STEP_S = 0.04
SERIES_WINDOW_S = 6.0
#: Bus load is measured over this much bus time [s] before the newest frame.
LOAD_WINDOW_S = 0.5
#: Rows kept: the trace (every frame), the events (all but the cyclic frames), EMCYs, SDO lines.
TRACE_ROWS = 40
EVENT_ROWS = 40
EMCY_ROWS = 20
SDO_ROWS = 20
INJECTION_ROWS = 20
#: Recent samples each timing figure is taken over.
TIMING_SAMPLES = 100
#: Frames of the cycle (SYNC, the PDOs sent at each SYNC, heartbeats): left out of the events list.
_CYCLIC = (m.Sync, m.Feedback, m.Status, m.Demand, m.Heartbeat)


@dataclass
class _Move:
    """A profile-position move as the axis runs it: its cycloid from the start position."""

    t0_s: float
    start_rad: float
    delta_rad: float
    duration_s: float

    def at(self, t_s: float) -> float:
        pos, _, _ = cycloid(t_s - self.t0_s, self.start_rad, self.delta_rad, self.duration_s)
        return float(pos)


@dataclass
class _Node:
    nmt: str = "-"
    drive: str = "-"
    statusword: int | None = None
    mode: str = "-"
    angle_rad: float | None = None
    demand_applied: int | None = None  #: 0x2012 [counts]
    voltage_demand: int | None = None  #: the last DEMAND sent [counts]
    move: _Move | None = None
    pending_move: tuple[int, float, float] | None = None  #: (start counter, target rad, duration s)
    last_heartbeat_s: float | None = None
    last_series_s: float = -math.inf


def _stats_ms(values: deque[float]) -> dict[str, float | None]:
    if not values:
        return {"last": None, "mean": None, "max": None}
    return {"last": values[-1] * 1e3, "mean": sum(values) / len(values) * 1e3,
            "max": max(values) * 1e3}


class ViewState:
    """Feed frames with :meth:`feed` in time order; :meth:`snapshot` is what the page draws."""

    def __init__(self, source: str, eds_path: str | None = None) -> None:
        self.source = source
        self.sdo = SdoTracker(canopen.objectdictionary.import_od(eds_path or default_eds()))
        self.nodes: dict[int, _Node] = {}
        self.master_nmt = "-"
        self.t_s = 0.0
        self.frames = 0
        self.malformed = 0
        self.dropped = 0  #: frames the sampler let go to keep up
        self.done = False
        self._series: dict[int, deque[tuple[float, float, float | None, int | None]]] = {}
        self._trace: deque[tuple[float, int, bytes]] = deque(maxlen=TRACE_ROWS)
        self._events: deque[str] = deque(maxlen=EVENT_ROWS)
        self._emcy: deque[dict[str, Any]] = deque(maxlen=EMCY_ROWS)
        self._sdo_lines: deque[str] = deque(maxlen=SDO_ROWS)
        self._injections: deque[dict[str, Any]] = deque(maxlen=INJECTION_ROWS)
        self._load: deque[tuple[float, str, int, bytes]] = deque()
        self._bits: dict[tuple[int, bytes], int] = {}  #: frame bits [bit times], a bounded cache
        self._drive_names: dict[int, str] = {}
        self._last_sync: tuple[float, int | None] | None = None
        self._sync_delay: dict[int, deque[float]] = {}
        self._hb_interval: dict[int, deque[float]] = {}
        self._sdo_rtt: deque[float] = deque(maxlen=TIMING_SAMPLES)

    def _node(self, nid: int) -> _Node:
        node = self.nodes.get(nid)
        if node is None:
            node = self.nodes[nid] = _Node()
            self._series[nid] = deque()
            self._sync_delay[nid] = deque(maxlen=TIMING_SAMPLES)
            self._hb_interval[nid] = deque(maxlen=TIMING_SAMPLES)
        return node

    # ------------------------------------------------------------------ frames in
    def feed(self, t_s: float, can_id: int, data: bytes) -> None:
        self.frames += 1
        self.t_s = t_s
        self._trace.append((t_s, can_id, data))
        try:
            fr = m.decode(can_id, data)
        except DecodeError as exc:
            self.malformed += 1
            self._events.append(f"{t_s:10.4f} {can_id:03X} malformed: {exc}")
            self._account(t_s, "other", can_id, data)
            return
        sender = "master"
        if isinstance(fr, m.Feedback):
            sender = str(fr.node)
            self._feedback(t_s, fr)
        elif isinstance(fr, m.Sync):
            self._last_sync = (t_s, fr.counter)
            self._start_moves(t_s, fr.counter)
        elif isinstance(fr, m.Status):
            sender = str(fr.node)
            node = self._node(fr.node)
            node.demand_applied = fr.demand
            node.mode = _name(Mode, fr.mode)
            if fr.mode != Mode.PROFILE_POSITION:
                node.move = None  # the reference is the axis's own cycloid, in profile position only
        elif isinstance(fr, m.Demand):
            self._node(fr.node).voltage_demand = fr.voltage
        elif isinstance(fr, m.Heartbeat):
            self._heartbeat(t_s, fr)
            sender = "master" if fr.node == MASTER_NODE else str(fr.node)
        elif isinstance(fr, m.SdoFrame):
            sender = "master" if fr.to_node else str(fr.node)
            n_rtt = len(self.sdo.round_trips_s)
            tr = self.sdo.feed(t_s, fr.node, fr.to_node, fr.data)
            if len(self.sdo.round_trips_s) > n_rtt:
                self._sdo_rtt.append(self.sdo.round_trips_s[-1])
                del self.sdo.round_trips_s[:-1]
            if tr is not None:
                line = f"{tr.t_start_s:10.4f} {self.sdo.describe(tr)}"
                self._sdo_lines.append(line)
                self._events.append(line)
        elif isinstance(fr, m.Emcy):
            sender = str(fr.node)
            self._emcy.append({"t_s": t_s, "node": fr.node, "error_code": f"0x{fr.error_code:04X}",
                               "error_register": f"0x{fr.error_register:02X}",
                               "fault": _name(FaultCode, fr.fault), "info": fr.info})
        elif isinstance(fr, m.Move):
            self._node(fr.node).pending_move = (fr.start_counter, fr.target / COUNTS_PER_RAD,
                                                fr.duration_ms / 1000.0)
            if fr.start_counter == 0:
                self._start_moves(t_s, 0)
        if not isinstance(fr, _CYCLIC) and not isinstance(fr, m.SdoFrame):
            self._events.append(self._line(t_s, can_id, data))
        self._account(t_s, sender, can_id, data)

    def injected(self, entry: dict[str, Any]) -> None:
        """One injection or clear of a live rig (:meth:`hil.view.live.View.injected` makes the
        entry: ``n``, its number from 1; ``t_s`` [s of virtual time]; ``tick``; ``command``;
        ``kind``; ``params``; ``window_s`` [s of virtual time] or None; ``open_ended``: no
        ``until_s`` given); the newest :data:`INJECTION_ROWS` are listed."""
        self._injections.append(entry)

    def _account(self, t_s: float, sender: str, can_id: int, data: bytes) -> None:
        load = self._load
        load.append((t_s, sender, can_id, data))
        while load[0][0] < t_s - LOAD_WINDOW_S:
            load.popleft()

    def _frame_bits(self, can_id: int, data: bytes) -> int:
        """Bus time of one frame with its intermission [bit times] (``hil.canbus.bits``)."""
        key = (can_id, data)
        bits = self._bits.get(key)
        if bits is None:
            if len(self._bits) > 4096:
                self._bits.clear()
            try:
                bits = frame_bits_with_ifs(can_id, data)
            except ValueError:
                bits = 0
            self._bits[key] = bits
        return bits

    def _feedback(self, t_s: float, fr: m.Feedback) -> None:
        node = self._node(fr.node)
        node.statusword = fr.statusword
        drive = self._drive_names.get(fr.statusword)
        if drive is None:
            st = state_of(fr.statusword)
            drive = self._drive_names[fr.statusword] = (
                st.name if st is not None else f"? 0x{fr.statusword:04X}")
        node.drive = drive
        node.angle_rad = fr.position / COUNTS_PER_RAD
        if self._last_sync is not None and self._last_sync[1] == fr.counter:
            self._sync_delay[fr.node].append(t_s - self._last_sync[0])
        if t_s - node.last_series_s >= SERIES_STEP_S:
            node.last_series_s = t_s
            ref = node.move.at(t_s) if node.move is not None else None
            series = self._series[fr.node]
            # rounded for the page (0.1 ms, 0.001 deg): shorter JSON, nothing visible lost
            series.append((round(t_s, 4), round(math.degrees(node.angle_rad), 3),
                           None if ref is None else round(math.degrees(ref), 3),
                           node.demand_applied))
            while series and series[0][0] < t_s - SERIES_WINDOW_S:
                series.popleft()

    def waits_for_sync(self) -> bool:
        """A MOVE waits for the SYNC of its start counter (every SYNC must be fed)."""
        return any(n.pending_move is not None for n in self.nodes.values())

    def _start_moves(self, t_s: float, counter: int | None) -> None:
        for node in self.nodes.values():
            pm = node.pending_move
            if pm is not None and (pm[0] == 0 or pm[0] == counter):
                start = node.angle_rad or 0.0
                node.move = _Move(t_s, start, pm[1] - start, pm[2])
                node.pending_move = None

    def _heartbeat(self, t_s: float, fr: m.Heartbeat) -> None:
        state = _name(NmtState, fr.state)
        if fr.node == MASTER_NODE:
            self.master_nmt = state
            return
        node = self._node(fr.node)
        if node.nmt != state:
            self._events.append(self._line(t_s, m.can_id_of(fr), bytes([fr.state])))
        node.nmt = state
        if node.last_heartbeat_s is not None and fr.state != NmtState.INITIALISING:
            self._hb_interval[fr.node].append(t_s - node.last_heartbeat_s)
        node.last_heartbeat_s = t_s

    # ------------------------------------------------------------------ what the page draws
    @staticmethod
    def _line(t_s: float, can_id: int, data: bytes) -> str:
        raw = f"{t_s:10.4f} {can_id:03X} [{len(data)}] {data.hex(' '):<23}"
        try:
            name, _, signals = m.describe(can_id, data)
        except DecodeError as exc:
            return f"{raw}  malformed: {exc}"
        return f"{raw}  {name} " + " ".join(f"{k}={v}" for k, v in signals)

    def _bus_load(self) -> dict[str, Any]:
        load = self._load
        if not load:
            return {"total": 0.0, "by_sender": {}}
        span_bits = LOAD_WINDOW_S * BITRATE
        by: dict[str, int] = {}
        for _, sender, can_id, data in load:
            by[sender] = by.get(sender, 0) + self._frame_bits(can_id, data)
        return {"total": sum(by.values()) / span_bits,
                "by_sender": {k: v / span_bits for k, v in sorted(by.items())}}

    def _arm(self) -> dict[str, Any] | None:
        ids = sorted(self.nodes)[:2]
        if len(ids) < 2:
            return None
        a1, a2 = self.nodes[ids[0]].angle_rad, self.nodes[ids[1]].angle_rad
        if a1 is None or a2 is None:
            return None
        xe, ye = elbow_position(a1)
        xt, yt = tip_position(a1, a2)
        return {"link_m": LINK_M, "elbow": [float(xe), float(ye)], "tip": [float(xt), float(yt)]}

    def snapshot(self) -> dict[str, Any]:
        nodes = []
        for nid in sorted(self.nodes):
            n = self.nodes[nid]
            nodes.append({
                "node": nid, "nmt": n.nmt, "drive": n.drive, "mode": n.mode,
                "statusword": None if n.statusword is None else f"0x{n.statusword:04X}",
                "angle_deg": None if n.angle_rad is None else math.degrees(n.angle_rad),
                "demand_applied": n.demand_applied, "voltage_demand": n.voltage_demand,
                "sync_to_feedback_ms": _stats_ms(self._sync_delay[nid]),
                "heartbeat_jitter_ms": (
                    (max(self._hb_interval[nid]) - min(self._hb_interval[nid])) * 1e3
                    if self._hb_interval[nid] else None),
                "series": [list(p) for p in self._series[nid]],
            })
        return {
            "source": self.source, "t_s": self.t_s, "frames": self.frames, "malformed": self.malformed,
            "dropped": self.dropped, "done": self.done, "master_nmt": self.master_nmt,
            "nodes": nodes, "arm": self._arm(), "emcy": list(self._emcy),
            "load": self._bus_load(), "sdo_round_trip_ms": _stats_ms(self._sdo_rtt),
            "sdo": list(self._sdo_lines), "events": list(self._events),
            "injections": list(self._injections),
            "trace": [self._line(*f) for f in self._trace],
            "window_s": SERIES_WINDOW_S, "gap_s": 3 * SERIES_STEP_S,
        }


def _name(enum_cls: Any, value: int) -> str:
    try:
        return str(enum_cls(value).name)
    except ValueError:
        return str(value)
