"""The movements job does its planning and result work in a period's slack (``master.experiment``):
after a SYNC, before ``end_of_period``, never between the end of a period and the next SYNC,
where in real time it would delay that SYNC past its deadline. The master here is a stand-in that
records the order of what the job asks of it; the work itself is the job's own."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace
from typing import Any

import pytest

import master.experiment as experiment
from master.experiment import Experiment
from master.trajectories import MOVEMENTS


class OrderMaster:
    """What :class:`Experiment` needs of a master, each call kept in :attr:`events` in order."""

    period_s = 0.01
    next_counter = 1

    def __init__(self) -> None:
        self.events: list[str] = []
        self.axes = {n: SimpleNamespace(position=0, missed_feedback=0, drive=None,
                                        flag=lambda bit: False) for n in (1, 2)}

    async def sync(self) -> tuple[int, dict[int, Any]]:
        self.events.append("sync")
        return self.next_counter, {}

    async def end_of_period(self) -> None:
        self.events.append("end")

    async def sleep(self, dt_s: float) -> None:
        self.events.append("sleep")

    async def set_mode(self, nid: int, mode: Any) -> None:
        self.events.append("sdo")

    async def move(self, nid: int, target: int, duration_ms: int, start_counter: int) -> None:
        self.events.append("sdo")

    def send(self, frame: Any) -> None:
        pass

    def set_point(self, nid: int, counts: int) -> None:
        pass

    def streams_position(self, nid: int) -> bool:
        return False


@pytest.mark.parametrize("scheme", ["ij", "fdc"])
def test_a_movements_plan_and_result_are_worked_out_in_a_periods_slack(
        scheme: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every piece of the job's extra work (the FDC cycloid's samples, each movement's result)
    comes after a SYNC and before that period ends: the last call to the master before it is
    ``sync``, not ``end_of_period`` (after which the next SYNC is due at once)."""
    mst = OrderMaster()
    exp = Experiment(mst)  # type: ignore[arg-type]
    result, desired = exp._result, experiment._desired

    def marked(work: Any) -> Any:
        def call(*args: Any, **kw: Any) -> Any:
            mst.events.append("work")
            return work(*args, **kw)
        return call

    monkeypatch.setattr(exp, "_result", marked(result))
    monkeypatch.setattr(experiment, "_desired", marked(desired))
    run = exp.run_ij if scheme == "ij" else exp.run_fdc
    asyncio.run(run(MOVEMENTS[0]))
    ev = mst.events
    at = [i for i, e in enumerate(ev) if e == "work"]
    assert len(at) == (1 if scheme == "ij" else 2)
    for i in at:
        before = [e for e in ev[:i] if e in ("sync", "end")]
        assert before[-1] == "sync", f"work after {ev[max(0, i - 3):i]}"
        assert "end" in ev[i:]  # and the period it is in does end
