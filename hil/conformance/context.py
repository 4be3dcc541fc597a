"""What a check is given: the link to the node, the optional test port, the tolerances, and the
CiA 402 helpers every check shares (reset, controlword, state through python-canopen's masks)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from canopen.profiles.p402 import State402

from hil.conformance.link import NodeLink
from hil.conformance.result import ANY_NODE, CheckResult, Measured
from protocol.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    DriveState,
    Mode,
    Status,
)
from protocol.dictionary import DICTIONARY, Ix
from protocol.ids import FunctionCode
from protocol.states import NmtCommand
from protocol.timing import CYCLE_HZ, DISCOVERY_TIMEOUT_S, FEEDBACK_WINDOW_US, TICK_S

#: One task-table cycle [s] (0.67 ms): the node reads NMT, CONTROL and SDO once per cycle.
CYCLE_S: float = 1.0 / CYCLE_HZ
#: Receive latency (SPEC.md, Timing contract): a frame reaches the mailbox 3 ticks (125 us) after
#: it was sent.
RX_LATENCY_S: float = 3 * TICK_S
#: SYNC in the mailbox to the TPDOs on the bus: at most 10 slices (0.42 ms) (SPEC.md, Timing).
SYNC_TO_TPDO_S: float = 10 * TICK_S
#: How long a controlword is given to act [s]: receive latency + one cycle, three times over.
SETTLE_S: float = 0.002
#: Longest a RotOffset commissioning may take [s]: three field angles, each dwelling 0.7 s at least
#: and ringing down in 2 to 3 s (axis_fw.calibration); 20 s is a generous bound for any board.
COMMISSIONING_TIMEOUT_S: float = 20.0


class EmulatedPort(Protocol):
    """The optional test port: what only an emulated node can be asked to do (none of it is on the
    bus). Checks that use it are marked ``requires="emulated"`` and skipped without it."""

    def stall(self, ticks: int) -> None:
        """The node's task table stops for ``ticks`` MSRC ticks (a hung task)."""

    def watchdog_tripped(self) -> bool:
        """The board's watchdog has tripped (forcing 0 V)."""

    def watchdog_timeout_s(self) -> float:
        """The board's configured watchdog timeout [s]."""

    def set_external_shutdown(self, asserted: bool) -> None:
        """Drive the board's external shutdown input."""


@dataclass(frozen=True)
class Tolerance:
    """Slack added to the limits of SPEC.md, by kind of clock."""

    #: one timestamp's uncertainty [s]: the poll step on a real bus; in lockstep the stamps are
    #: the rig's own (exact)
    stamp_s: float
    #: extra for host scheduling and bus load on a real bus [s]
    host_s: float
    #: heartbeat interval jitter allowed [s]
    jitter_s: float
    lockstep: bool

    @classmethod
    def for_lockstep(cls) -> Tolerance:
        # stamps exact (the rig's virtual time): 1 us only absorbs float rounding; the heartbeat
        # producer runs in the SendData slots (every 8 ticks): one cycle of jitter
        return cls(stamp_s=1e-6, host_s=0.0, jitter_s=CYCLE_S, lockstep=True)

    @classmethod
    def for_granted_lockstep(cls, step_s: float) -> Tolerance:
        """Lockstep with a rig in another process: virtual time is exact, but a frame is stamped at
        the end of the grant it arrived in (``step_s`` long), not at its own tick."""
        return cls(stamp_s=step_s + 1e-6, host_s=0.0, jitter_s=CYCLE_S, lockstep=True)

    @classmethod
    def for_wall_clock(cls) -> Tolerance:
        return cls(stamp_s=0.0005, host_s=0.005, jitter_s=0.005, lockstep=False)

    @property
    def slack_s(self) -> float:
        return self.stamp_s + self.host_s

    @property
    def window_s(self) -> float:
        """How long to wait for the TPDOs after a SYNC [s]: the master's feedback window
        (SPEC.md), widened by the host's slack."""
        return FEEDBACK_WINDOW_US * 1e-6 + self.host_s

    @property
    def sync_step_s(self) -> float:
        """Spacing of the SYNCs the checks send [s]: room for the answers and a DEMAND."""
        return 0.004 + 2 * self.host_s


#: The CiA 402 state names of python-canopen (``State402.SW_MASK`` keys), per state.
P402_NAME: dict[DriveState, str] = {s: s.name.replace("_", " ") for s in DriveState}


def p402_state(statusword: int) -> str:
    """The state python-canopen's CiA 402 masks read from a statusword (the independent reference)."""
    for name, (mask, bits) in State402.SW_MASK.items():
        if statusword & mask == bits:
            return name
    return f"UNKNOWN (0x{statusword:04X})"


class Ctx:
    """One run's state: where the results go and the shared steps of the checks."""

    def __init__(self, link: NodeLink, port: EmulatedPort | None, tol: Tolerance) -> None:
        self.link = link
        self.port = port
        self.tol = tol
        self.results: list[CheckResult] = []
        self.requires = ANY_NODE  #: of the check running
        #: RotOffset found by the first commissioning (written by :meth:`calibrate`) [counts]
        self.rot_offset: int | None = None
        self.commissioning: Commissioning | None = None  #: how that commissioning went

    @property
    def node(self) -> int:
        return self.link.node

    def record(self, name: str, passed: bool, measured: Measured, limit: str, detail: str = "",
               unit: str = "", skipped: bool = False) -> None:
        self.results.append(CheckResult(name, bool(passed), measured, limit, detail, unit,
                                        self.requires, skipped))

    # -------------------------------------------------------------- NMT
    async def reset(self, command: NmtCommand = NmtCommand.RESET_NODE) -> float | None:
        """Reset the node, wait for its boot-up (or DISCOVERY_TIMEOUT_S), and let it settle.
        Returns the boot-up message's delay after the command [s], or None if none came."""
        link = self.link
        link.restart_heartbeat()
        mark = link.mark()
        t0 = link.nmt(command)
        boot = b"\x00"
        rx = await link.wait_code(mark, FunctionCode.HEARTBEAT, 0.01, lambda d: d[:1] == boot)
        if rx is None:  # a slow node: look less often (a stamp is late by at most 5 ms)
            rx = await link.wait_code(mark, FunctionCode.HEARTBEAT, t0 + DISCOVERY_TIMEOUT_S - link.now(),
                                      lambda d: d[:1] == boot, step_s=0.005)
        await link.sleep(SETTLE_S)
        return None if rx is None else rx.t - t0

    async def start(self) -> None:
        self.link.nmt(NmtCommand.START)
        await self.link.sleep(SETTLE_S)

    # -------------------------------------------------------------- CiA 402
    async def statusword(self) -> int:
        return await self.link.read_int(Ix.STATUSWORD)

    async def state(self) -> str:
        return p402_state(await self.statusword())

    async def control(self, *controlwords: int, via_sdo: bool = False) -> str:
        """Send controlwords (CONTROL RPDO, or SDO writes of 0x6040), each given SETTLE_S; returns
        the state reached."""
        for cw in controlwords:
            if via_sdo:
                await self.link.write(Ix.CONTROLWORD, 0, cw)
            else:
                self.link.control(cw)
                await self.link.sleep(SETTLE_S)
        return await self.state()

    async def enable(self, mode: int = 0, calibrate: bool = True) -> str:
        """NMT START, RotOffset written (the axis counts as commissioned), the mode, then shutdown,
        switch on, enable operation; returns the state reached."""
        await self.start()
        if calibrate:
            await self.calibrate()
        await self.link.write(Ix.MODES, 0, mode)
        return await self.control(CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION)

    async def provoke_fault(self) -> str:
        """Latch a fault from outside the node: soft limits (0x607D) far below the position raise
        the Dangerflag (SPEC.md fault 2); the limits are then put back, so that a fault reset can
        clear it. Returns the state reached."""
        link = self.link
        pos = await link.read_int(Ix.POSITION)
        margin = await link.read_int(Ix.DANGER_MARGIN)
        await link.write(Ix.SOFT_LIMITS, 1, pos - 4 * margin - 20000)
        await link.write(Ix.SOFT_LIMITS, 2, pos - 4 * margin)
        await link.sleep(SETTLE_S)
        for k in (1, 2):
            await link.write(Ix.SOFT_LIMITS, k,
                             int(DICTIONARY.entry(Ix.SOFT_LIMITS, k).default_for(self.node)))
        return await self.state()

    # -------------------------------------------------------------- RotOffset
    async def calibrate(self) -> None:
        """Write the node's RotOffset (0x2000), found by commissioning it once (the first call).

        A wrong RotOffset would make every hold of a controlled stop push the arm away instead of
        holding it, and the arm would end up on a soft limit."""
        if self.rot_offset is None:
            self.commissioning = await self.commission()
            self.rot_offset = self.commissioning.rot_offset if self.commissioning.done else 0
            await self.reset()
            await self.start()
        await self.link.write(Ix.ROT_OFFSET, 0, self.rot_offset)

    async def commission(self, timeout_s: float = COMMISSIONING_TIMEOUT_S) -> Commissioning:
        """Mode -2 (appendix B) until statusword bit 12 (done) or 13 (failed), a fault or the
        timeout; the drive is disabled afterwards."""
        link = self.link
        await self.start()
        await link.write(Ix.MODES, 0, int(Mode.COMMISSIONING))
        state = await self.control(CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION)
        t0 = link.now()
        sw = await self.statusword()
        while link.now() - t0 < timeout_s and state == "OPERATION ENABLED":
            if sw & (Status.MODE_BIT12 | Status.MODE_BIT13):
                break
            await link.sleep(0.05)
            sw = await self.statusword()
            state = p402_state(sw)
        took = link.now() - t0
        offset = await link.read_int(Ix.ROT_OFFSET)
        await self.control(CW_DISABLE_VOLTAGE)
        done = bool(sw & Status.MODE_BIT12) and not sw & Status.MODE_BIT13
        return Commissioning(done, took, offset, sw)


@dataclass(frozen=True)
class Commissioning:
    """The outcome of one RotOffset commissioning (mode -2)."""

    done: bool  #: statusword bit 12 set, bit 13 clear
    duration_s: float  #: from enabling to done (or to giving up) [s]
    rot_offset: int  #: 0x2000 afterwards [counts]
    statusword: int  #: the last one read
