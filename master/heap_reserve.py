"""Memory a real-time run will need, faulted in before its paced part starts.

A page of memory the process touches for the first time is a page fault: about 4 us here, and now
and then 0.2-4 ms of the thread's CPU time (the VM's host backing the page; measured by touching
fresh pages one by one on this project's 2-core development machine). A real-time movements run
grew by some 1200 pages in its paced part (``getrusage`` minor faults), most of them CPython's
small-object allocator taking fresh arenas, the rest glibc's heap; a fault on a deadline's
millisecond counts as the emulation's own CPU time.

:class:`HeapReserve`, while entered, does what real-time C programs do with ``mlockall`` and a
pre-faulted heap, for both allocators:

* CPython's small-object allocator (pymalloc: objects up to 512 bytes, in 1 MiB arenas of 16 KiB
  pools) gets :data:`ARENA_BYTES` of objects, which are then freed but for one per 256 KiB. An
  arena goes back to the system only once all its objects are freed, and new pools are taken from
  the fullest arenas first, a new arena only when none has a free pool: so the run's new small
  objects land in those pools, faulted in already.
* glibc's ``malloc`` (larger objects, list and dict tables, numpy's data) keeps what is freed
  (``M_TRIM_THRESHOLD``), takes blocks up to 32 MiB from its heap rather than from fresh ``mmap``
  s (``M_MMAP_THRESHOLD``), and :data:`MALLOC_BYTES` of its heap are touched once and freed.
  Without glibc's ``mallopt`` (another C library) this part is left out.

On leaving, the objects kept are released and glibc's settings are its defaults again. It changes
where memory comes from, never what the run computes.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from types import TracebackType
from typing import Any

#: small objects made and freed on entering, one kept per :data:`KEEP_EVERY_BYTES` [bytes]
ARENA_BYTES: int = 16 << 20
#: glibc heap touched once on entering [bytes]
MALLOC_BYTES: int = 16 << 20
#: one object kept per this much address space (an arena is 1 MiB: it keeps one or more) [bytes]
KEEP_EVERY_BYTES: int = 256 << 10
#: the size of the objects that fill the arenas (a pymalloc size class: at most 512) [bytes]
_BLOCK_BYTES: int = 400

# glibc's mallopt parameters (malloc.h) and its documented defaults [bytes]
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
_DEFAULTS = ((_M_TRIM_THRESHOLD, 128 << 10), (_M_TOP_PAD, 128 << 10),
             (_M_MMAP_THRESHOLD, 128 << 10))
#: while entered: freed heap kept, blocks up to this size from the heap [bytes]
_RESERVED = ((_M_TRIM_THRESHOLD, 1 << 30), (_M_TOP_PAD, 1 << 20), (_M_MMAP_THRESHOLD, 32 << 20))


def _glibc() -> Any | None:
    """glibc's ``mallopt``/``malloc``/``free``, or None (not glibc)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
        libc.mallopt.restype = ctypes.c_int
        libc.malloc.argtypes = [ctypes.c_size_t]
        libc.malloc.restype = ctypes.c_void_p
        libc.free.argtypes = [ctypes.c_void_p]
        libc.free.restype = None
    except (OSError, AttributeError):
        return None
    return libc


class HeapReserve:
    """Both allocators' memory faulted in while entered (see the module)."""

    def __init__(self, arena_bytes: int = ARENA_BYTES, malloc_bytes: int = MALLOC_BYTES) -> None:
        self.arena_bytes = arena_bytes
        self.malloc_bytes = malloc_bytes
        self.active = False
        self.kept: list[bytes] = []  #: the small objects that keep the arenas
        self.malloc_reserved = False  #: glibc's part done

    def __enter__(self) -> HeapReserve:
        if self.active:
            return self
        self.active = True
        blocks = [bytes(_BLOCK_BYTES) for _ in range(self.arena_bytes // _BLOCK_BYTES)]
        seen = set()
        for b in blocks:
            region = id(b) // KEEP_EVERY_BYTES
            if region not in seen:
                seen.add(region)
                self.kept.append(b)
        del blocks
        libc = _glibc()
        if libc is not None:
            for param, value in _RESERVED:
                libc.mallopt(param, value)
            p = libc.malloc(self.malloc_bytes)
            if p:
                ctypes.memset(p, 0, self.malloc_bytes)
                libc.free(p)
            self.malloc_reserved = True
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self.active:
            return
        self.active = False
        self.kept.clear()
        if self.malloc_reserved:
            libc = _glibc()
            if libc is not None:
                for param, value in _DEFAULTS:
                    libc.mallopt(param, value)
            self.malloc_reserved = False
