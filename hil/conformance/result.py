"""What one conformance check recorded: the quantity measured and the limit it was held to."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Union

#: A measured value: a number in the check's unit, or a short text (a state name, a code).
Measured = Union[int, float, str, None]  # noqa: UP007  (a runtime alias)

#: Who can run a check: any node on the bus, or only our emulated node (through the test port).
ANY_NODE = "bus"
EMULATED = "emulated"


@dataclass(frozen=True)
class CheckResult:
    """One named check."""

    name: str  #: dotted, e.g. ``timing.sync_to_feedback``
    passed: bool  #: True also for a skipped check (it was not failed)
    measured: Measured  #: what the node did, in ``unit``
    limit: str  #: what it was held to, e.g. ``<= 0.583`` or ``== 0x05040000``
    detail: str = ""  #: how it was measured, or why it failed / was skipped
    unit: str = ""  #: of measured and limit
    requires: str = ANY_NODE  #: ``bus`` or ``emulated`` (uses the test port)
    skipped: bool = False  #: not run (an emulated-only check against a real board)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "passed": self.passed, "measured": self.measured,
                "limit": self.limit, "detail": self.detail, "unit": self.unit,
                "requires": self.requires, "skipped": self.skipped}


@dataclass
class Report:
    """Every check of one run against one node."""

    node: int
    checks: list[CheckResult] = field(default_factory=list)
    clock_time_s: float = 0.0  #: the suite's duration on its clock (virtual in lockstep) [s]
    rot_offset: int | None = None  #: the node's RotOffset the run commissioned (or was given)
    lost: str = ""  #: why the run was cut short (the link was lost), or "" if it ran to the end

    @property
    def passed(self) -> bool:
        return not self.lost and all(c.passed for c in self.checks)

    @property
    def failed(self) -> list[CheckResult]:
        return [c for c in self.checks if not c.passed]

    def by_name(self) -> dict[str, CheckResult]:
        return {c.name: c for c in self.checks}

    def to_json(self) -> dict[str, Any]:
        return {"node": self.node, "checks": [c.to_json() for c in self.checks],
                "passed": self.passed, "clock_time_s": round(self.clock_time_s, 6),
                "rot_offset": self.rot_offset, "lost": self.lost}
