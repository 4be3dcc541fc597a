"""What a check is given: the link to the node, the optional test port, the tolerances, and the
CiA 402 helpers every check shares (reset, controlword, state through python-canopen's masks)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from canopen.profiles.p402 import State402

from hil.conformance.link import NodeLink
from hil.conformance.profile import SETTLE_S, NodeProfile, for_profile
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
from protocol.dictionary import Ix
from protocol.ids import FunctionCode
from protocol.sdo import ABORT_DEVICE_STATE
from protocol.states import NmtCommand
from protocol.timing import CYCLE_HZ, FEEDBACK_WINDOW_US, TICK_S

#: One task-table cycle [s] (0.67 ms): the node reads NMT, CONTROL and SDO once per cycle.
CYCLE_S: float = 1.0 / CYCLE_HZ
#: Receive latency (SPEC.md, Timing contract): a frame reaches the mailbox 3 ticks (125 us) after
#: it was sent.
RX_LATENCY_S: float = 3 * TICK_S
#: SYNC in the mailbox to the TPDOs on the bus: at most 10 slices (0.42 ms) (SPEC.md, Timing).
SYNC_TO_TPDO_S: float = 10 * TICK_S
#: Longest a RotOffset commissioning may take [s]: three field angles, each dwelling 0.7 s at least
#: and ringing down in 2 to 3 s (axis_fw.calibration); 20 s is a generous bound for any board.
COMMISSIONING_TIMEOUT_S: float = 20.0
#: A node whose EDS has no danger margin (0x2002): the soft limits are put this far [counts] / 4
#: below the position to raise its Dangerflag (beyond any margin up to this).
UNKNOWN_MARGIN: int = 10000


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

    def __init__(self, link: NodeLink, port: EmulatedPort | None, tol: Tolerance,
                 profile: NodeProfile | None = None) -> None:
        self.profile = profile if profile is not None else for_profile("icddr")
        link.control_cob = self.profile.control_cob
        self.settle_s = self.profile.settle_s  #: a controlword has acted after this [s]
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

    def skip(self, name: str, needs: int) -> None:
        """Record ``name`` as skipped: the EDS has no object ``needs``."""
        self.results.append(CheckResult(name, True, None, "-", f"skipped: the EDS "
                                        f"({self.profile.eds.name}) has no 0x{needs:04X}", "",
                                        self.requires, skipped=True))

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
            rx = await link.wait_code(mark, FunctionCode.HEARTBEAT,
                                      t0 + self.profile.boot_timeout_s - link.now(),
                                      lambda d: d[:1] == boot, step_s=0.005)
        await link.sleep(self.settle_s)
        return None if rx is None else rx.t - t0

    async def start(self) -> None:
        self.link.nmt(NmtCommand.START)
        await self.link.sleep(self.settle_s)

    # -------------------------------------------------------------- CiA 402
    async def statusword(self) -> int:
        return await self.link.read_int(Ix.STATUSWORD)

    async def state(self) -> str:
        return p402_state(await self.statusword())

    async def control(self, *controlwords: int, via_sdo: bool = False) -> str:
        """Send controlwords (CONTROL RPDO, or SDO writes of 0x6040), each given SETTLE_S; returns
        the state reached."""
        for cw in controlwords:
            if via_sdo:  # a refusal (0x08000022: switching on outside OPERATIONAL) is no error here
                code = await self.link.write_code(Ix.CONTROLWORD, 0, cw)
                if code not in (0, ABORT_DEVICE_STATE):
                    await self.link.write(Ix.CONTROLWORD, 0, cw)  # raises, naming the abort
                if self.settle_s > SETTLE_S:  # a node with a transition latency of its own
                    await self.link.sleep(self.settle_s)
            else:
                self.link.control(cw)
                await self.link.sleep(self.settle_s)
            if cw == CW_ENABLE_OPERATION and self.profile.enable_timeout_s > self.settle_s:
                # a drive that finds its commutation offset at its first enable: wait for it
                t0 = self.link.now()
                state = await self.state()
                while state == "SWITCHED ON" and self.link.now() - t0 < self.profile.enable_timeout_s:
                    await self.link.sleep(0.05)
                    state = await self.state()
        return await self.state()

    async def enable(self, mode: int = 0, calibrate: bool = True) -> str:
        """NMT START, RotOffset written (the axis counts as commissioned), the mode, then shutdown,
        switch on, enable operation; returns the state reached."""
        await self.start()
        if calibrate and Ix.ROT_OFFSET in self.profile.objects:
            await self.calibrate()
        await self.link.write(Ix.MODES, 0, mode)
        return await self.control(CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION)

    async def provoke_fault(self) -> str:
        """Latch a fault from outside the node: soft limits (0x607D) far below the position raise
        the Dangerflag (SPEC.md fault 2); the limits are then put back, so that a fault reset can
        clear it. Returns the state reached."""
        link = self.link
        pos = await link.read_int(Ix.POSITION)
        margin = (await link.read_int(Ix.DANGER_MARGIN) if Ix.DANGER_MARGIN in self.profile.objects
                  else UNKNOWN_MARGIN)
        await link.write(Ix.SOFT_LIMITS, 1, pos - 4 * margin - 20000)
        await link.write(Ix.SOFT_LIMITS, 2, pos - 4 * margin)
        await link.sleep(self.settle_s)
        for k in (1, 2):
            await link.write(Ix.SOFT_LIMITS, k,
                             int(self.profile.dictionary.entry(Ix.SOFT_LIMITS, k).default_for(self.node)))
        return await self.state()

    # -------------------------------------------------------------- RotOffset
    async def calibrate(self) -> None:
        """Write the node's RotOffset (0x2000), found by commissioning it once (the first call).

        A wrong RotOffset would make every hold of a controlled stop push the arm away instead of
        holding it, and the arm would end up on a soft limit."""
        if Ix.ROT_OFFSET not in self.profile.objects:
            return  # the drive finds its commutation offset itself, at its first enable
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
