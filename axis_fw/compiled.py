"""The one way this project compiles a function with numba: ``njit(fn)``, cached on disk where
that is possible.

numba's on-disk cache needs a writable place: the package's ``__pycache__`` or NUMBA_CACHE_DIR.
On a read-only tree (the CI's VM mounts the host read-only) numba refuses ``cache=True`` outright,
so there the function is compiled without it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def can_cache(module_file: str) -> bool:
    """Whether numba can cache the functions of the module at ``module_file``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    here = os.path.dirname(os.path.abspath(module_file))
    cache = os.path.join(here, "__pycache__")
    return os.access(cache if os.path.isdir(cache) else here, os.W_OK)


def njit(fn: F) -> F:
    """``fn`` compiled in nopython mode (no Python objects inside; the GIL released)."""
    return cast(F, numba.njit(cache=can_cache(fn.__code__.co_filename), nogil=True)(fn))


def njit_inline(fn: F) -> F:
    """:func:`njit`, and inlined into the compiled functions that call it (no call, no reference
    counting of its array arguments: for the small functions of a per-slice loop)."""
    return cast(F, numba.njit(cache=can_cache(fn.__code__.co_filename), nogil=True,
                              inline="always")(fn))
