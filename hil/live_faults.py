"""Faults injected into a running rig from outside (``hil rig --control``; ``hil inject``,
``hil clear``, ``hil state``), on a local control interface.

**Control interface.** A TCP server on 127.0.0.1 (another address only if told:
``--control-host``), one JSON object per connection: the client sends one line (at most
:data:`MAX_REQUEST_BYTES`, ending in a newline), the server answers one line and closes. Requests::

    {"cmd": "inject", "fault": {"kind": "stall", "nodes": [1], "duration_ms": 5}}
    {"cmd": "clear"}
    {"cmd": "state"}

Answers are ``{"ok": true, ...}`` or ``{"ok": false, "error": "<one line>"}``. Anything that is
not such a request (not JSON, not an object, an unknown ``cmd`` or key, too long, an HTTP request)
gets ``{"ok": false, "error": ...}`` and changes nothing.

**Faults.** The ``fault`` object is a scenario file's ``[[fault]]`` table, checked by the same
function (:func:`hil.scenario.parse_fault`: kinds, parameters and their ranges); its window
(``from_s``, ``until_s``) counts from the tick the injection is applied at. A live rig faces a real
(or python-can virtual) bus, so it takes the kinds that act on the rig itself
(:data:`hil.faults.RIG_KINDS`: stall, axis reset, resolver, supply, clock drift) and refuses the
others (they need the simulated bus of a scenario run) with the reason. The scenario's own
injector (:class:`hil.faults.Injector`) applies them, so an injected fault and the same fault in a
scenario file act through the same code.

**Determinism.** Requests are queued by the server's thread and applied by the rig's own loop
between two calls of :meth:`Rig.advance_to` (:meth:`LiveFaults.service`): always at a tick
boundary, never inside a tick. Every injection and clear is an :class:`Injection` event with its
virtual time, kept in :attr:`LiveFaults.events` and passed to every callback in
:attr:`LiveFaults.listeners` (for the rig's output and ``--json``, and a live view).
"""

from __future__ import annotations

import json
import queue
import random
import socket
import socketserver
import threading
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, cast

from hil.embedded_bus import EmbeddedBus
from hil.faults import RIG_KINDS, Fault, Injector, set_supply
from hil.rig import Rig
from hil.rig_server import DEFAULT_CONTROL_HOST, DEFAULT_CONTROL_PORT
from hil.scenario import ScenarioError, parse_fault
from protocol.errors import IcddrError
from protocol.timing import TICK_HZ

#: The longest request line accepted [bytes].
MAX_REQUEST_BYTES: int = 4096
#: After answering, the server reads and drops at most this much more from the client before it
#: closes (a graceful close: :meth:`_Handler._close_gracefully`) [bytes]
DRAIN_BYTES: int = 1 << 20
#: How long a request waits for the rig's loop to apply it [s of wall time].
APPLY_TIMEOUT_S: float = 10.0
COMMANDS = ("inject", "clear", "state")


class ControlError(IcddrError):
    """A control request refused, or no answer from the control interface."""


@dataclass(frozen=True)
class Injection:
    """One thing done to the live rig, at a virtual time."""

    tick: int  #: when it was applied [ticks]
    time_s: float  #: the same [s of virtual time]
    command: str  #: "inject" or "clear"
    fault: dict[str, Any] = field(default_factory=dict)  #: the fault as requested (inject)
    window_s: tuple[float, float] | None = None  #: its window [s of virtual time] (inject)

    def describe(self) -> str:
        """One line for the rig's output."""
        if self.command == "clear":
            return f"rig: t={self.time_s:.6f} s clear: every injected fault removed"
        args = " ".join(f"{k}={v}" for k, v in self.fault.items() if k != "kind")
        return f"rig: t={self.time_s:.6f} s inject {self.fault.get('kind')} {args}".rstrip()


class _RigClock:
    """What :class:`hil.faults.Injector` needs of a bus, for a rig without a simulated one: the
    virtual time and actions at a tick (run by :meth:`LiveFaults.service`)."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.observers: list[Callable[[Any], None]] = []
        self.sender_filter: Any = None
        self.timers: list[tuple[int, int, Callable[[int], None]]] = []
        self._seq = 0

    @property
    def now(self) -> int:
        return self.rig.now

    def at(self, tick: int, fn: Callable[[int], None]) -> None:
        self._seq += 1
        self.timers.append((tick, self._seq, fn))
        self.timers.sort(key=lambda t: (t[0], t[1]))


class LiveFaults:
    """Faults applied to a running rig, at tick boundaries, from requests of any thread."""

    def __init__(self, rig: Rig, seed: int = 0) -> None:
        self.rig = rig
        self._clock = _RigClock(rig)
        self.injector = Injector([], cast(EmbeddedBus, self._clock), rig, random.Random(seed))
        self.events: list[Injection] = []  #: every injection and clear, in order
        #: called with each new event, in the rig's thread
        self.listeners: list[Callable[[Injection], None]] = []
        self._requests: queue.Queue[tuple[dict[str, Any], queue.Queue[dict[str, Any]]]] = queue.Queue()
        self._active: list[tuple[Fault, int, int]] = []  # (fault, start, end [ticks])

    # ---------------------------------------------------------------- any thread
    def request(self, req: dict[str, Any], timeout_s: float = APPLY_TIMEOUT_S) -> dict[str, Any]:
        """Queue a checked request for the rig's loop and wait for its answer."""
        reply: queue.Queue[dict[str, Any]] = queue.Queue(maxsize=1)
        self._requests.put((req, reply))
        try:
            return reply.get(timeout=timeout_s)
        except queue.Empty:
            return {"ok": False, "error": f"the rig did not apply the request within {timeout_s:g} s"}

    # ---------------------------------------------------------------- the rig's thread
    def service(self) -> None:
        """Apply queued requests and run due fault actions; call between two advances."""
        self._run_due()
        while not self._requests.empty():
            req, reply = self._requests.get_nowait()
            try:
                reply.put(self.apply(req))
            except (IcddrError, ValueError) as exc:
                reply.put({"ok": False, "error": str(exc)})

    def _run_due(self) -> None:
        timers = self._clock.timers
        while timers and timers[0][0] <= self.rig.now:
            _, _, fn = timers.pop(0)
            fn(self.rig.now)

    def next_due(self) -> int | None:
        """The tick of the next fault action waiting (a window's start or end), if any."""
        return self._clock.timers[0][0] if self._clock.timers else None

    def apply(self, req: dict[str, Any]) -> dict[str, Any]:
        """Apply one request now (in the rig's thread); the answer."""
        cmd = req["cmd"]
        if cmd == "state":
            return {"ok": True, **self.state()}
        if cmd == "clear":
            self.clear()
            return {"ok": True, "tick": self.rig.now, "time_s": self.rig.time_s}
        f = parse_fault(req["fault"], "fault")
        if f.kind not in RIG_KINDS:
            raise ControlError(f"fault: kind {f.kind!r} acts on the simulated bus of a scenario run "
                               f"(hil run --scenario); a live rig takes: {', '.join(RIG_KINDS)}")
        if "master" in f.nodes or f.ids:
            raise ControlError("fault: a live rig's faults name axes only: nodes 1, 2 (no ids)")
        now = self.rig.now
        start, end = self.injector.arm_one(f, now)
        self._active.append((f, start, end))
        self._run_due()  # a window starting now acts at this tick boundary
        ev = Injection(now, now / TICK_HZ, "inject", dict(req["fault"]),
                       (start / TICK_HZ, min(end, start + int(1e6 * TICK_HZ)) / TICK_HZ))
        self._record(ev)
        return {"ok": True, "tick": now, "time_s": ev.time_s, "window_s": list(ev.window_s or ())}

    def clear(self) -> None:
        """End every injected fault now: healthy resolvers, nominal supply, clocks on time, no
        stall; actions still waiting are dropped. An axis reset cannot be undone."""
        rig = self.rig
        self._clock.timers.clear()
        for axis, fw in enumerate(rig.firmwares):
            fw.board.rdc = rig._readers[axis]
            fw._stall_ticks = 0
            fw.__dict__.pop("tick", None)  # clock_drift's wrapper of the instance
        set_supply(rig, rig.params.motor.supply_V)
        self._active.clear()
        self._record(Injection(rig.now, rig.time_s, "clear"))

    def state(self) -> dict[str, Any]:
        now = self.rig.now
        active = [{"kind": f.kind, "nodes": list(f.nodes), **f.params,
                   "window_s": [s / TICK_HZ, e / TICK_HZ]}
                  for f, s, e in self._active if now < e and f.kind != "axis_reset"]
        return {"tick": now, "time_s": now / TICK_HZ, "active": active,
                "events": [asdict(e) for e in self.events]}

    def _record(self, ev: Injection) -> None:
        self.events.append(ev)
        for cb in self.listeners:
            cb(ev)


# ----------------------------------------------------------------------------- the wire
def check_request(line: bytes) -> dict[str, Any]:
    """A request line -> the request; :class:`ControlError` (one line) for anything else."""
    try:
        req = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ControlError("not a control request: one JSON object per line expected, e.g. "
                           '{"cmd": "state"}') from None
    if not isinstance(req, dict):
        raise ControlError("not a control request: a JSON object expected")
    cmd = req.get("cmd")
    if cmd not in COMMANDS:
        raise ControlError(f"cmd {cmd!r}; accepted: {', '.join(COMMANDS)}")
    keys = {"cmd", "fault"} if cmd == "inject" else {"cmd"}
    extra = set(req) - keys
    if extra:
        raise ControlError(f"unknown key(s) {sorted(extra)} for {cmd}; accepted: {sorted(keys)}")
    if cmd == "inject":
        try:
            parse_fault(req.get("fault"), "fault")
        except ScenarioError as exc:
            raise ControlError(str(exc)) from None
    return req


class _Handler(socketserver.StreamRequestHandler):
    server: ControlServer

    def handle(self) -> None:
        self.connection.settimeout(5.0)
        try:
            line = self.rfile.readline(MAX_REQUEST_BYTES + 1)
        except OSError:
            return
        try:
            if len(line) > MAX_REQUEST_BYTES or not line.endswith(b"\n"):
                raise ControlError(f"not a control request: one line of at most {MAX_REQUEST_BYTES} "
                                   "bytes, ending in a newline, expected")
            answer = self.server.live.request(check_request(line))
        except ControlError as exc:
            answer = {"ok": False, "error": str(exc)}
        self.server.answered += 1
        try:
            self.wfile.write((json.dumps(answer) + "\n").encode("utf-8"))
            self.wfile.flush()
            self._close_gracefully()
        except OSError:
            pass

    def _close_gracefully(self) -> None:
        """End the answer (FIN), then read what the client still sends until it closes (at most
        :data:`DRAIN_BYTES`, within the connection's timeout): a socket closed with unread bytes
        (the rest of an over-long line) resets the connection, and the client could lose the
        answer it was sent."""
        self.connection.shutdown(socket.SHUT_WR)
        left = DRAIN_BYTES
        while left > 0 and (chunk := self.connection.recv(min(left, 65536))):
            left -= len(chunk)


class ControlServer(socketserver.ThreadingTCPServer):
    """The control interface of one live rig, served in its own thread (:meth:`start`)."""

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, live: LiveFaults, host: str = DEFAULT_CONTROL_HOST,
                 port: int = DEFAULT_CONTROL_PORT) -> None:
        self.live = live
        self.answered = 0  #: requests answered (refusals included)
        super().__init__((host, port), _Handler)
        self._thread = threading.Thread(target=self.serve_forever, name="hil-control", daemon=True)

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.server_address[:2]
        return str(host), int(port)

    def start(self) -> ControlServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self.shutdown()
        self.server_close()
        self._thread.join(timeout=10.0)


def send_request(req: dict[str, Any], host: str = DEFAULT_CONTROL_HOST,
                 port: int = DEFAULT_CONTROL_PORT, timeout_s: float = APPLY_TIMEOUT_S + 5.0
                 ) -> dict[str, Any]:
    """Send one request to a live rig's control interface; its answer (ControlError if none)."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as s:
            s.sendall((json.dumps(req) + "\n").encode("utf-8"))
            data = b""
            while not data.endswith(b"\n"):
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
    except OSError as exc:
        raise ControlError(f"no live rig on {host}:{port} ({exc.strerror or exc}); start one with "
                           "`python -m hil rig --control`") from None
    try:
        answer = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ControlError(f"{host}:{port} answered something that is not a control answer") from None
    if not isinstance(answer, dict):
        raise ControlError(f"{host}:{port} answered something that is not a control answer")
    return answer
