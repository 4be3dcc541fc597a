"""The one way this project compiles a function with numba: ``njit(fn)``, cached on disk where
that is possible; and ``jitable(fn)``, a plain function that compiled functions may call. It lives
in ``protocol``, which every package may import: the firmware's quiet slices, the plant's kernels
and the master's model of the arm (``master.identify_over_can.simulate``) use it.

numba's on-disk cache needs a writable place: the package's ``__pycache__`` or NUMBA_CACHE_DIR.
On a read-only tree (the CI's VM mounts the host read-only) numba refuses ``cache=True`` outright,
so there the function is compiled without it.

numba keys a cached function by its own file only, but a compiled function here inlines the
functions of other modules (the firmware's tasks, the plant's kernels) and freezes their
constants: a change there would leave a stale cache in use. So the key of each cached function
also holds the sources it may reach (:func:`sources`): the modules its module imports, followed
through every module that holds compiled or jitable code.
"""

from __future__ import annotations

import ast
import hashlib
import os
import sys
from collections.abc import Callable
from functools import cache
from types import ModuleType
from typing import Any, TypeVar, cast

import numba
import numba.extending
from numba.core.registry import CPUDispatcher

F = TypeVar("F", bound=Callable[..., Any])

#: The tree whose modules count as sources (the folder holding ``protocol``).
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_JITABLE: set[int] = set()  # id() of every function given to :func:`jitable`


def can_cache(module_file: str) -> bool:
    """Whether numba can cache the functions of the module at ``module_file``."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    here = os.path.dirname(os.path.abspath(module_file))
    cache = os.path.join(here, "__pycache__")
    return os.access(cache if os.path.isdir(cache) else here, os.W_OK)


@cache
def _imports(path: str) -> tuple[str, ...]:
    """The absolute module names ``path``'s import statements name (``from a.b import c``: a.b
    and a.b.c, whichever is a module), but those for type checking only."""
    with open(path, encoding="utf-8") as f:
        todo: list[ast.AST] = [ast.parse(f.read(), path)]
    names: list[str] = []
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            todo += node.orelse
            continue
        todo += ast.iter_child_nodes(node)
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.append(node.module)
            names += [f"{node.module}.{a.name}" for a in node.names]
    return tuple(names)


def _holds_compiled(mod: ModuleType) -> bool:
    return any((isinstance(v, CPUDispatcher) or id(v) in _JITABLE)
               and getattr(v, "__module__", None) == mod.__name__ for v in vars(mod).values())


def sources(module: str) -> list[str]:
    """The project's source files a compiled function of ``module`` may reach: the module's own,
    those it imports, and, through each that holds compiled or jitable code, theirs in turn."""
    found: set[str] = set()
    todo = [module]
    expanded: set[str] = set()
    while todo:
        name = todo.pop()
        mod = sys.modules.get(name)
        path = getattr(mod, "__file__", None)
        if mod is None or not path or not os.path.abspath(path).startswith(_ROOT + os.sep):
            continue
        found.add(os.path.abspath(path))
        if name not in expanded and (name == module or _holds_compiled(mod)):
            expanded.add(name)
            todo += _imports(path)
    return sorted(found)


def _key_with_sources(dispatcher: Any, fn: Callable[..., Any]) -> None:
    """Fold the digest of :func:`sources` into the cache's stamp of ``fn`` (numba compares the
    whole stamp before it loads a cached function)."""
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is None or not hasattr(cache_file, "_source_stamp"):
        return  # not cached, or a numba whose cache is laid out otherwise: its own stamp only
    digest = hashlib.sha256()
    for path in sources(fn.__module__):
        with open(path, "rb") as f:
            digest.update(path.encode() + b"\0" + hashlib.sha256(f.read()).digest())
    cache_file._source_stamp = (cache_file._source_stamp, digest.hexdigest())


def njit(fn: F) -> F:
    """``fn`` compiled in nopython mode (no Python objects inside; the GIL released)."""
    cache = can_cache(fn.__code__.co_filename)
    d = numba.njit(cache=cache, nogil=True)(fn)
    if cache:
        _key_with_sources(d, fn)
    return cast(F, d)


def njit_inline(fn: F) -> F:
    """:func:`njit`, and inlined into the compiled functions that call it (no call, no reference
    counting of its array arguments: for the small functions of a per-slice loop)."""
    cache = can_cache(fn.__code__.co_filename)
    d = numba.njit(cache=cache, nogil=True, inline="always")(fn)
    if cache:
        _key_with_sources(d, fn)
    return cast(F, d)


def jitable(fn: F) -> F:
    """``fn`` itself, made callable from compiled functions: a compiled caller runs ``fn`` compiled
    (numba's own dispatch of this very function object, which LLVM inlines into the caller), a
    Python caller runs it as Python (python ints, no numpy scalars). For the plain functions of
    numbers that the Python tasks and the compiled quiet slices share (``axis_fw.quiet_cycle``)."""
    _JITABLE.add(id(fn))
    return cast(F, numba.extending.register_jitable(fn))


def jitable_inline(fn: F) -> F:
    """:func:`jitable`, and inlined by numba itself (``inline="always"``: in numba's IR, before
    LLVM) into every compiled caller: for the plant's equations, which the RK4 kernel calls four
    times per interval (``hil.plant.equations``)."""
    _JITABLE.add(id(fn))
    numba.extending.register_jitable(inline="always")(fn)
    return fn
