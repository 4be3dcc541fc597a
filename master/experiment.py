"""The chapter-5 job the master runs over CAN: commission, then the Table 5.5 movements with the
axis-local IJ controller and with full dynamic compensation in the master (Table 5.6).

Where the job computes more than a period's control (a movement's cycloid, its result), it does
so in a period's slack: after that period's SYNC and DEMANDs, before ``end_of_period``, so that
in real time the work never falls on the next SYNC's deadline (the feedback window; 0.2-0.5 ms
each here, enough with the rig's chunk to overrun the embedded rig's 0.67 ms one). Virtual time
and the frames are the same either way.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from master.control import FdcPd, FdcVd, velocity_from_positions
from master.ij_design import design_axis_ij
from master.kinematics import tip_error_mm
from master.master import Master
from master.models import THETA_TABLE_3_3, Theta
from master.trajectories import MOVEMENTS, Movement, cycloid
from protocol import messages as m
from protocol.cia402 import Mode
from protocol.dictionary import AxisFlag, Ix
from protocol.errors import ProtocolError

#: RDC counts per radian.
COUNTS_PER_RAD: float = 65536 / (2 * math.pi)


@dataclass
class MovementResult:
    """Errors of one movement under one scheme (Table 5.6 row)."""

    name: str
    scheme: str
    max_tip_error_mm: float
    max_joint_error_deg: tuple[float, float]
    t_s: list[float] = field(default_factory=list)
    joint_error_deg: list[tuple[float, float]] = field(default_factory=list)
    tip_error_mm: list[float] = field(default_factory=list)
    #: the demanded joint angles (Eq 5-3 cycloids from where the arm started) at ``t_s`` [deg]
    reference_deg: list[tuple[float, float]] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        return {"name": self.name, "scheme": self.scheme,
                "max_tip_error_mm": self.max_tip_error_mm,
                "max_joint_error_deg": list(self.max_joint_error_deg)}


@dataclass(frozen=True)
class ExperimentConfig:
    theta: Theta = THETA_TABLE_3_3  #: parameters the master's model uses (design data)
    fdc: str = "pd"  #: "pd" or "vd"
    fdc_pole: float = 0.6  #: chapter 5 places the PD-model poles at z = 0.6
    ij_natural_hz: float = 8.0  #: section 4.3 bandwidth rule
    settle_s: float = 0.3  #: errors are recorded until t_f + settle
    demand_limit: int = 26000  #: chapter 5 (errata 20)
    #: where the SYNC falls in the axes' 16-slice task cycle [s]: 8 slices (1/3000 s) puts it just
    #: before a GetData slot that follows ProcessReadings, so the latched position is fresh and the
    #: DEMAND is applied one cycle earlier than at phase 0 (1.67 ms instead of 2.0 ms after SYNC)
    sync_phase_s: float = 8 / 24000
    movements: tuple[Movement, ...] = MOVEMENTS
    #: Eq 5-4 coefficients (b1, a1, a2, a3) per joint; None: designed from ``theta``
    #: (``master.ij_design``, a triple pole at ``ij_natural_hz``)
    ij_coefficients: tuple[tuple[float, float, float, float], ...] | None = None


def _desired(starts: np.ndarray, deltas: list[float], duration_s: float, dt: float, n: int
             ) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """The cycloid (Eq 5-3) of each joint at samples 0..n-1 of period ``dt`` [s]: positions
    [rad] and velocities [rad/s] per sample, as (joint 1, joint 2), computed at once."""
    t = np.arange(n) * dt
    joints = [cycloid(t, float(starts[j]), deltas[j], duration_s) for j in range(2)]
    positions = list(zip(joints[0][0].tolist(), joints[1][0].tolist()))
    velocities = list(zip(joints[0][1].tolist(), joints[1][1].tolist()))
    return positions, velocities


class Experiment:
    """Runs on a started :class:`Master` whose axes are 1 (shoulder) and 2 (elbow)."""

    def __init__(self, master: Master, config: ExperimentConfig | None = None) -> None:
        self.master = master
        self.cfg = config if config is not None else ExperimentConfig()
        nodes = tuple(master.axes)
        if len(nodes) != 2:
            raise ValueError("the experiment needs exactly two axes (shoulder, elbow)")
        self.nodes: tuple[int, int] = (nodes[0], nodes[1])
        self._modes: dict[int, Mode] = {}
        #: per node in cyclic synchronous position: the set-points still to send, one per SYNC
        #: [counts], the last of them held
        self._set_points: dict[int, list[int]] = {}

    # -------------------------------------------------------------- set-up
    async def configure(self) -> None:
        th = self.cfg.theta
        rate = 1500.0
        coeffs = self.cfg.ij_coefficients or (
            design_axis_ij(th.t1, th.t4, rate, self.cfg.ij_natural_hz),
            design_axis_ij(th.t3, th.t5, rate, self.cfg.ij_natural_hz))
        for nid, c in zip(self.nodes, coeffs):
            drive = self.master.axes[nid].drive
            if drive is not None and not drive.has("tuning"):
                continue  # no 0x2001..0x2004: the drive's own limits (0x6072) and position loop
            await self.master.write(nid, Ix.DEMAND_LIMIT, self.cfg.demand_limit)
            for sub, v in enumerate(c, start=1):
                await self.master.write(nid, Ix.IJ, v, sub)

    async def commission(self, timeout_s: float = 15.0) -> dict[int, int]:
        """RotOffset commissioning (CALIBRATE mode), one axis at a time so that the swings of one
        do not keep the other ringing; returns RotOffset per node. A drive without mode -2 found
        its commutation itself at its first enable; one whose description asks for homing is
        homed (CiA 402 mode 6) instead."""
        mst = self.master
        own = [n for n in self.nodes if mst.axes[n].drive is not None
               and not mst.axes[n].drive.has("mode-2")]  # type: ignore[union-attr]
        for nid in own:
            drive = mst.axes[nid].drive
            if drive is not None and drive.reference == "homing":
                await mst.home(nid)
            self._modes.pop(nid, None)
            self._set_points.pop(nid, None)
        if own:
            return {}
        for nid in self.nodes:
            await self.mode(nid, Mode.NO_MODE)
        for nid in self.nodes:
            await self.mode(nid, Mode.COMMISSIONING)
            await mst.sleep(0.02)
            t_end = mst.clock.now() + timeout_s
            while True:
                if mst.clock.now() > t_end:
                    raise ProtocolError(f"axis {nid}: commissioning did not finish in {timeout_s} s")
                _, fb = await mst.sync()
                await mst.end_of_period()
                if mst.calibrated(nid):
                    break
            await self.mode(nid, Mode.NO_MODE)
        return {nid: int(await mst.read(nid, Ix.ROT_OFFSET)) for nid in self.nodes}

    async def mode(self, nid: int, mode: Mode) -> None:
        """Select a mode of operation (0x6060), unless it is already in force."""
        if self._modes.get(nid) is not mode:
            self._set_points.pop(nid, None)  # a new mode: no set-point streams on into it
            await self.master.set_mode(nid, mode)
            self._modes[nid] = mode

    async def move_home(self, duration_s: float = 1.0) -> None:
        """IJ move of both joints to (0, 0) and settle."""
        await self._ij_move((0.0, 0.0), duration_s)
        await self._cycles(duration_s + 0.5)

    async def _ij_move(self, target_rad: tuple[float, float], duration_s: float) -> int:
        """Start the IJ move of both joints to ``target_rad`` in ``duration_s``: the MOVE or
        profile position (the axis plans the cycloid), or, in cyclic synchronous position, the
        cycloid's set-points (Eq 5-3) for the master to stream from the next SYNC on."""
        mst = self.master
        for nid in self.nodes:
            await self.mode(nid, Mode.PROFILE_POSITION)
        await mst.sleep(0.002)
        start = mst.next_counter
        for nid, a in zip(self.nodes, target_rad):
            if mst.streams_position(nid):
                self._set_points[nid] = self._cycloid_counts(nid, a, duration_s)
                continue
            await mst.move(nid, int(round(a * COUNTS_PER_RAD)), int(round(duration_s * 1000)),
                           start_counter=start)
        await mst.sleep(0.002)
        return start

    def _cycloid_counts(self, nid: int, target_rad: float, duration_s: float) -> list[int]:
        """The cycloid (Eq 5-3) from where the axis is to ``target_rad`` in ``duration_s``,
        sampled one period after each SYNC from the next on (a set-point sent after SYNC k acts
        from SYNC k + 1) [counts]."""
        dt = self.master.period_s
        held = self._set_points.get(nid)  # the set-point in force, else where the axis is
        here = (held[-1] if held else self.master.axes[nid].position or 0) / COUNTS_PER_RAD
        n = int(math.ceil(duration_s / dt - 1e-9))
        pos = cycloid(np.arange(1, n + 1) * dt, here, target_rad - here, duration_s)[0]
        return [int(round(float(p) * COUNTS_PER_RAD)) for p in pos]

    def _stream(self) -> None:
        """After a SYNC: each axis in cyclic synchronous position gets its next set-point, once
        per SYNC; at the end of its cycloid it holds the last one."""
        for nid, points in self._set_points.items():
            if points:
                self.master.set_point(nid, points[0])
                if len(points) > 1:
                    del points[0]

    async def _cycles(self, seconds: float) -> None:
        mst = self.master
        for _ in range(int(round(seconds / mst.period_s))):
            await mst.sync()
            self._stream()
            await mst.end_of_period()

    def _positions_rad(self) -> np.ndarray:
        return np.array([(self.master.axes[n].position or 0) / COUNTS_PER_RAD for n in self.nodes])

    # -------------------------------------------------------------- movements
    async def run_ij(self, mv: Movement) -> MovementResult:
        """The axes follow the cycloid themselves (Eq 5-3, Eq 5-4 at 1.5 kHz); the master watches
        (or, in cyclic synchronous position, streams the cycloid's set-points to their loops)."""
        mst = self.master
        target = tuple(math.radians(d) for d in mv.target_deg)
        await self._ij_move((target[0], target[1]), mv.duration_s)
        n = int(round((mv.duration_s + self.cfg.settle_s) / mst.period_s))
        times, actual = [], []
        for k in range(n + 1):
            await mst.sync()
            times.append(k * mst.period_s)
            actual.append(self._positions_rad())
            self._stream()
            if k < n:
                await mst.end_of_period()
        res = self._result(mv, "ij", np.array(times), np.array(actual))  # in the slack (module)
        await mst.end_of_period()
        await self.move_home()
        return res

    async def run_fdc(self, mv: Movement) -> MovementResult:
        """Full dynamic compensation in the master at the SYNC rate, axes in VOLTAGE mode."""
        mst = self.master
        dt = mst.period_s
        th = self.cfg.theta
        law: FdcPd | FdcVd
        if self.cfg.fdc == "pd":
            law = FdcPd(th, dt, self.cfg.fdc_pole)
        else:
            law = FdcVd(th, dt, self.cfg.fdc_pole)
        deltas = [math.radians(d) for d in mv.target_deg]
        for nid in self.nodes:
            await self.mode(nid, Mode.CYCLIC_VOLTAGE)
        await mst.sleep(0.002)
        counter, _ = await mst.sync()  # settle the counters: one cycle of zero demand
        A0 = self._positions_rad()
        for nid in self.nodes:
            mst.send(m.Demand(nid, 0, counter))
        # the movement planned in this period's slack (module), not at the next SYNC
        if isinstance(law, FdcPd):
            law.reset(A0)
        hist = [A0.copy() for _ in range(4)]
        n = int(round((mv.duration_s + self.cfg.settle_s) / dt))
        times, actual = [], []
        # the cycloid starts where the arm is (home, up to the IJ hold's residual) and ends at target
        starts = A0.copy()
        deltas = [math.radians(d) - a for d, a in zip(mv.target_deg, A0)]

        Ad_all, Wd_all = _desired(starts, deltas, mv.duration_s, dt, n + 2)
        axes = [mst.axes[nid] for nid in self.nodes]
        await mst.end_of_period()
        for k in range(n + 1):
            counter, _ = await mst.sync()
            A = self._positions_rad()
            told = [ax.missed_feedback == 0 for ax in axes]
            if isinstance(law, FdcPd) and not all(told):  # a FEEDBACK lost: the model's prediction
                guess = law.predicted()
                for j in range(2):
                    if not told[j] and guess is not None:
                        A[j] = guess[j]
            times.append(k * dt)
            actual.append(A)
            Ad, Ad1 = Ad_all[k], Ad_all[k + 1]
            if isinstance(law, FdcPd):  # with what the FEEDBACKs tell of demands held (lost)
                held = [[t and ax.flag(bit) for t, ax in zip(told, axes)]
                        for bit in (AxisFlag.DEMAND_HELD, AxisFlag.DEMAND_HELD_BEFORE)]
                U = law.demand(A, Ad, Ad1, held, told)
            else:
                hist = [A] + hist[:3]
                W = velocity_from_positions(hist, dt)  # type: ignore[arg-type]
                U = law.demand(A, W, np.array(Ad), np.array(Wd_all[k]), np.array(Ad1),
                               np.array(Wd_all[k + 1]))
            for nid, u in zip(self.nodes, U):
                mst.send(m.Demand(nid, int(max(-32768, min(32767, round(float(u))))), counter))
            if k < n:
                await mst.end_of_period()
        res = self._result(mv, law.name, np.array(times), np.array(actual), starts)  # in the slack
        await mst.end_of_period()
        await self.move_home()
        return res

    def _result(self, mv: Movement, scheme: str, t: np.ndarray, A: np.ndarray,
                starts: np.ndarray | None = None) -> MovementResult:
        s0 = np.zeros(2) if starts is None else starts
        deltas = [math.radians(d) - s0[j] for j, d in enumerate(mv.target_deg)]
        Ad = np.stack([cycloid(t, float(s0[j]), deltas[j], mv.duration_s)[0] for j in range(2)],
                      axis=1)
        err = Ad - A
        tip = tip_error_mm(Ad[:, 0], Ad[:, 1], A[:, 0], A[:, 1])
        jerr = np.degrees(err)
        imax = [int(np.argmax(np.abs(jerr[:, j]))) for j in range(2)]
        return MovementResult(
            mv.name, scheme, float(np.max(tip)),
            (float(jerr[imax[0], 0]), float(jerr[imax[1], 1])),
            t.tolist(), [(float(r[0]), float(r[1])) for r in jerr], tip.tolist(),
            [(float(r[0]), float(r[1])) for r in np.degrees(Ad)],
        )

    async def run_all(self, progress: Callable[[int, int], None] | None = None
                      ) -> list[MovementResult]:
        """Configure, commission, home, then every movement with IJ and then with FDC.
        ``progress(k, n)`` is called before step k of n (commissioning is step 0, then each
        movement under each scheme)."""
        n = 1 + 2 * len(self.cfg.movements)
        tell = progress if progress is not None else (lambda k, n: None)
        tell(0, n)
        self.master.sync_phase_s = self.cfg.sync_phase_s
        await self.configure()
        await self.commission()
        await self.move_home()
        results: list[MovementResult] = []
        for mv in self.cfg.movements:
            tell(1 + len(results), n)
            results.append(await self.run_ij(mv))
        for mv in self.cfg.movements:
            tell(1 + len(results), n)
            results.append(await self.run_fdc(mv))
        tell(n, n)
        return results
