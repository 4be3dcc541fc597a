"""Independent pieces of work over the machine's free cores: the one policy the report's figures
and the stop runs (``hil.stops``) share.

The work is deterministic and each piece independent (a figure drawn, a lockstep run), so the
results are the same whether one process does them all or two share them; only the wall time
changes. A second process is worth it only where a core is free: on a busy machine (CI's host
beside its VM, a campaign) it would only add its start-up.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

T = TypeVar("T")
A = TypeVar("A")

#: Processes at most (this project's machines have two cores; more would only contend).
MAX_WORKERS = 2


def workers() -> int:
    """Processes to share the work: two where the machine has a second core free (the load
    average, which counts this process's own work, below cores - 0.5), else one."""
    cores = os.cpu_count() or 1
    if cores < 2:
        return 1
    return MAX_WORKERS if os.getloadavg()[0] < cores - 0.5 else 1


def map_spawned(fn: Callable[[A], T], items: Sequence[A], n: int | None = None) -> list[T]:
    """``[fn(x) for x in items]``, over ``n`` (default :func:`workers`) fresh processes when more
    than one: started by ``spawn``, not ``fork``, so that no thread or lock of this process (a
    test run's, a served rig's) is copied half-held into them. ``fn`` is a module-level function,
    ``items`` and the results pickle. The order is that of ``items``."""
    n = workers() if n is None else n
    if n < 2 or len(items) < 2:
        return [fn(x) for x in items]
    with ProcessPoolExecutor(min(n, len(items)), mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(fn, items))
