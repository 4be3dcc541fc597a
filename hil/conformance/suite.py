"""The registry of checks and the runner.

A check is an ``async def`` taking a :class:`~hil.conformance.context.Ctx`, registered with
:func:`check` under the names of the results it records. Before each check the node is reset (NMT
RESET_NODE: every object to its default, faults and calibration cleared), so one defect fails the
checks that concern it and not the ones after. A check that raises records its missing results as
failed, with the exception as the detail; one that needs the test port is skipped without it.
A lost link (the bus failed, or the rig of a cross-process lockstep session stopped answering)
ends the run: every check not yet done is recorded as not run, with the reason, and the report
says the run was cut short.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Awaitable, Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

from hil.conformance.context import Ctx, EmulatedPort, Tolerance
from hil.conformance.link import NodeLink
from hil.conformance.profile import NodeProfile
from hil.conformance.result import ANY_NODE, EMULATED, CheckResult, Report
from protocol.cia402 import CW_DISABLE_VOLTAGE
from protocol.errors import BusError, LinkLostError
from protocol.states import NmtCommand

CheckFn = Callable[[Ctx], Awaitable[None]]


@dataclass(frozen=True)
class CheckDef:
    names: tuple[str, ...]  #: the results the check records, in order
    requires: str
    fn: CheckFn
    #: the object indices the node's EDS must list for the check to run (``profile.NodeProfile``)
    needs: frozenset[int] = frozenset()


#: Every check, in the order they run.
REGISTRY: list[CheckDef] = []


def check(*names: str, requires: str = ANY_NODE, needs: Sequence[int] = ()
          ) -> Callable[[CheckFn], CheckFn]:
    """Register a check that records the results ``names``; it runs only against a node whose EDS
    lists every object of ``needs``."""
    if requires not in (ANY_NODE, EMULATED):
        raise ValueError(f"requires must be {ANY_NODE!r} or {EMULATED!r}, got {requires!r}")

    def register(fn: CheckFn) -> CheckFn:
        taken = {n for c in REGISTRY for n in c.names}
        if taken & set(names):
            raise ValueError(f"check names registered twice: {sorted(taken & set(names))}")
        REGISTRY.append(CheckDef(tuple(names), requires, fn, frozenset(needs)))
        return fn
    return register


def all_names() -> list[str]:
    _load()
    return [n for c in REGISTRY for n in c.names]


def _load() -> None:
    """Import the check modules (they register themselves)."""
    from hil.conformance import (  # noqa: F401
        checks_301,
        checks_402,
        checks_faults,
        checks_pdo,
        checks_stops,
    )


def selected(only: Sequence[str] | None) -> list[CheckDef]:
    """The checks with a result name matching one of the ``only`` patterns (fnmatch; all if None)."""
    _load()
    if not only:
        return list(REGISTRY)
    return [c for c in REGISTRY if any(fnmatch.fnmatchcase(n, p) for n in c.names for p in only)]


#: called before each check group with (index, count, the group's first check name): the CLI's
#: status line (``progress_to``)
PROGRESS: list[Callable[[int, int, str], None]] = []


@contextmanager
def progress_to(fn: Callable[[int, int, str], None]) -> Iterator[None]:
    """Report the suite's progress to ``fn`` while the block runs."""
    PROGRESS.append(fn)
    try:
        yield
    finally:
        PROGRESS.remove(fn)


async def run_checks(link: NodeLink, port: EmulatedPort | None = None, tol: Tolerance | None = None,
                     only: Sequence[str] | None = None, rot_offset: int | None = None,
                     profile: NodeProfile | None = None) -> Report:
    """Run the checks against the node behind ``link``; the node is left disabled and
    PRE-OPERATIONAL. ``rot_offset``: the node's RotOffset if known (else it is commissioned once,
    when a check first needs it)."""
    checks = selected(only)
    if only and not checks:
        raise ValueError(f"--check: no check matches {', '.join(only)}; see --list")
    ctx = Ctx(link, port, tol if tol is not None else Tolerance.for_wall_clock(), profile)
    ctx.rot_offset = rot_offset
    t0 = link.now()
    lost = ""
    for k, cd in enumerate(checks):
        for hook in PROGRESS:
            hook(k, len(checks), cd.names[0])
        if lost:
            ctx.results.extend(CheckResult(n, False, None, "-", f"not run: {lost}", "", cd.requires)
                               for n in cd.names)
            continue
        ctx.requires = cd.requires
        missing = ctx.profile.missing(cd.needs)
        if missing:
            lacks = ", ".join(f"0x{i:04X}" for i in missing)
            for n in cd.names:
                ctx.results.append(CheckResult(n, True, None, "-", f"skipped: the EDS "
                                               f"({ctx.profile.eds.name}) has no {lacks}", "",
                                               cd.requires, skipped=True))
            continue
        if cd.requires == EMULATED and port is None:
            for n in cd.names:
                ctx.results.append(CheckResult(n, True, None, "-", "skipped: needs the emulated "
                                               "node's test port", "", cd.requires, skipped=True))
            continue
        before = len(ctx.results)
        error = ""
        try:
            await ctx.reset()
            await cd.fn(ctx)
        except (LinkLostError, BusError) as exc:  # nothing more can be measured
            lost = error = f"{type(exc).__name__}: {exc}"
        except Exception as exc:  # the node's misbehaviour (no answer, an abort): a failure
            error = f"{type(exc).__name__}: {exc}"
        done = {r.name for r in ctx.results[before:]}
        unknown = done - set(cd.names)
        if unknown:
            raise AssertionError(f"check {cd.fn.__name__} recorded undeclared {sorted(unknown)}")
        for n in cd.names:
            if n not in done:
                ctx.results.append(CheckResult(n, False, None, "-", f"not measured: "
                                               f"{error or 'the check ended early'}", "", cd.requires))
    if not lost:
        link.control(CW_DISABLE_VOLTAGE)
        await link.sleep(0.005)
        link.nmt(NmtCommand.ENTER_PREOP)
        await link.sleep(0.005)
    order = {n: k for k, n in enumerate(n for c in checks for n in c.names)}
    results = sorted(ctx.results, key=lambda r: order[r.name])
    return Report(link.node, results, link.now() - t0, ctx.rot_offset, lost=lost)
