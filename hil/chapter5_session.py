"""Run the chapter-5 job on a session (``hil.session``), with the rig's truth gathered beside the
master's results; the report (``hil.report``) reads the :class:`RunOutcome`.

The master (``master.chapter5``) never sees the rig: the job returns what it found, and this module
adds what only the emulated world knows (its lumped Θ, ``hil.physical.true_theta``, and its count of
hard-stop contacts, ``Rig.hard_stop_contacts``) after the master is done.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from hil.physical import true_theta
from hil.report.status import StatusLine
from hil.rig import Rig
from hil.session import SessionConfig, run_session
from master.chapter5 import Chapter5Config, Chapter5Result, run_chapter5
from master.master import Master


@dataclass(frozen=True)
class RunOutcome:
    result: Chapter5Result
    #: the rig's lumped Θ (None when the axes are elsewhere: --external-rig)
    true_theta: tuple[float, ...] | None
    hard_stop_contacts: int | None  #: counted by the rig (None with --external-rig)
    frames: int | None  #: frames on the bus (sent by the master and by the axes)
    virtual_s: float  #: robot time [s]
    wall_s: float  #: wall time of the session [s]


def _frames(rig: Rig | None) -> int | None:
    return None if rig is None else rig.frames_in + rig.frames_out


def run_chapter5_session(cfg: SessionConfig, ch5: Chapter5Config | None = None,
                         status: StatusLine | None = None) -> RunOutcome:
    """Run ``master.chapter5.run_chapter5`` on the session ``cfg``."""
    wall0 = time.perf_counter()

    async def job(mst: Master, rig: Rig | None) -> tuple[Chapter5Result, int | None, int | None, float]:
        def progress(phase: str, fraction: float, info: dict[str, object]) -> None:
            if status is None:
                return
            est = info.get("estimate")
            status.update(phase, fraction, mst.clock.now(), _frames(rig),
                          est if isinstance(est, Sequence) else None)

        res = await run_chapter5(mst, ch5, progress)
        return (res, None if rig is None else rig.hard_stop_contacts, _frames(rig),
                mst.clock.now())

    try:
        res, contacts, frames, virtual_s = run_session(cfg, job)
    finally:
        if status is not None:
            status.finish()
    truth = None if cfg.external_rig else tuple(float(v) for v in true_theta(cfg.params))
    return RunOutcome(res, truth, contacts, frames, virtual_s, time.perf_counter() - wall0)
