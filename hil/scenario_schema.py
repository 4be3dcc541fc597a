"""The scenario file's schema: every key's type and range, checked before a scenario runs.

``hil.scenario.load`` calls :func:`check` on the parsed TOML before it builds the
:class:`~hil.scenario.Scenario`, so a bad value is one line naming the file, the table and the key
and what it accepts (``F: [[fault]] 1: probability must be a number in [0, 1], got 7.5``), never a
Python message (``invalid literal for int()``) or a traceback, and never a run that hangs
(``after_s = 1e9``) or silently does something else (``seed = 1.7``).

The table below is the one place the ranges live; :data:`RULES` maps a key to (kind, lo, hi).
"""

from __future__ import annotations

import math
from typing import Any

from hil.faults import KINDS
from protocol.errors import IcddrError

#: the longest the rig runs on after the master's job [s of robot time]: a minute is far past any
#: reaction SPEC.md states (the heartbeat-loss stop, the demand timeout: well under a second)
MAX_AFTER_S = 60.0
#: fault windows, relative to the movement's start [s]: the longest movement of Table 5.5 is
#: 0.72 s; an hour of robot time bounds a window that "never ends"
MAX_WINDOW_S = 3600.0
#: the largest seed (``hil run --seed``: 32 bits)
SEED_MAX = 2**32 - 1

#: key -> ("int" | "number", lo, hi); probabilities in [0, 1]
RULES: dict[str, tuple[str, float, float]] = {
    "seed": ("int", 0, SEED_MAX),
    "after_s": ("number", 0.0, MAX_AFTER_S),
    "noise_bits": ("int", 0, 8),
    "max_missed_feedback": ("int", 0, 1000),
    "from_s": ("number", 0.0, MAX_WINDOW_S),
    "until_s": ("number", 0.0, MAX_WINDOW_S),
    "probability": ("number", 0.0, 1.0),
    "count": ("int", 0, 1_000_000),
    "delay_us": ("number", 0.0, 1e6),
    "jitter_us": ("number", 0.0, 1e6),
    "length": ("int", 0, 8),
    "rate_hz": ("number", 0.0, 1e5),
    "dlc": ("int", 0, 8),
    "ppm": ("number", -1e5, 1e5),
    "duration_ms": ("number", 0.0, 1e4),
    "amplitude_counts": ("int", 0, 65535),
    "offset_counts": ("int", -65535, 65535),
    "fraction": ("number", 0.0, 1.0),
}


class SchemaError(IcddrError, ValueError):
    """A scenario value outside the schema (names the file, the table and the key)."""


def _fail(where: str, msg: str) -> None:
    raise SchemaError(f"{where}: {msg}")


def value(where: str, key: str, v: Any) -> None:
    """``v`` of ``key`` follows :data:`RULES` (keys not in it are left to the parser)."""
    rule = RULES.get(key)
    if rule is None:
        return
    kind, lo, hi = rule
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            _fail(where, f"{key} must be an integer in [{lo:g}, {hi:g}], got {v!r}")
    elif (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
          or not lo <= v <= hi):
        _fail(where, f"{key} must be a number in [{lo:g}, {hi:g}], got {v!r}")


def check(doc: dict[str, Any], where: str) -> None:
    """Types and ranges of a parsed scenario file ``where``."""
    for key in ("name", "summary"):
        if key in doc and not isinstance(doc[key], str):
            _fail(where, f"{key} must be a string, got {doc[key]!r}")
    if "seed" in doc:
        value(where, "seed", doc["seed"])
    run = doc.get("run", {})
    if not isinstance(run, dict):
        _fail(where, f"[run] must be a table, got {run!r}")
    for key, v in run.items():
        if key in ("job", "movement") and not isinstance(v, str):
            _fail(f"{where}: [run]", f"{key} must be a string, got {v!r}")
        value(f"{where}: [run]", key, v)
    faults = doc.get("fault", [])
    if not isinstance(faults, list):
        _fail(where, f"fault must be an array of tables ([[fault]] ...), got {faults!r}")
    for i, f in enumerate(faults):
        fw = f"{where}: [[fault]] {i + 1}"
        if not isinstance(f, dict):
            _fail(fw, f"must be a table (kind = ..., from_s = ...), got {f!r}")
        if not isinstance(f.get("kind"), str) or f["kind"] not in KINDS:
            _fail(fw, f"kind {f.get('kind')!r}; accepted: {', '.join(KINDS)}")
        for key, v in f.items():
            value(fw, key, v)
        if f.get("until_s", MAX_WINDOW_S) < f.get("from_s", 0.0):
            _fail(fw, f"until_s ({f['until_s']!r}) must not be before from_s "
                  f"({f.get('from_s', 0.0)!r})")
        for key in ("nodes", "ids"):
            if key in f and not isinstance(f[key], list):
                _fail(fw, f"{key} must be a list, got {f[key]!r}")
        for can_id in f.get("ids", []):
            if isinstance(can_id, bool) or not isinstance(can_id, int) or not 0 <= can_id <= 0x7FF:
                _fail(fw, f"ids: each must be an 11-bit CAN id in [0, 0x7FF], got {can_id!r}")
    expect = doc.get("expect", {})
    if not isinstance(expect, dict):
        _fail(where, f"[expect] must be a table (figure = value), got {expect!r}")
