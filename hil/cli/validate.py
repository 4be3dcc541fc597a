"""argparse types and a parser class for checked command-line input.

Each type factory returns a callable for ``add_argument(type=...)`` that raises
:class:`argparse.ArgumentTypeError`; argparse then names the option, so a bad value ends as
``error: argument --rate: must be a number in (0, 1000] Hz, got 'inf'`` with exit code 2.
NaN and infinities are rejected by every bounded number.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool, unit: str) -> str:
    u = f" {unit}" if unit else ""
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"


def bounded_float(lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
                  hi_open: bool = False) -> Callable[[str], float]:
    """A finite number in [lo, hi] (``lo_open``/``hi_open`` exclude the ends)."""
    where = _interval(lo, hi, lo_open, hi_open, unit)

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        ok = (math.isfinite(v) and (v > lo if lo_open else v >= lo)
              and (v < hi if hi_open else v <= hi))
        if not ok:
            raise argparse.ArgumentTypeError(f"must be a number in {where}, got {text!r}")
        return v
    parse.__name__ = "number"
    return parse


def bounded_int(lo: int, hi: int, unit: str = "") -> Callable[[str], int]:
    """An integer in [lo, hi]."""
    where = _interval(lo, hi, False, False, unit)

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer in {where}, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer in {where}, got {text!r}")
        return v
    parse.__name__ = "integer"
    return parse


def float_pair(lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
               hi_open: bool = False) -> Callable[[str], tuple[float, float]]:
    """One number for both joints or two separated by a comma, each in the interval."""
    one = bounded_float(lo, hi, unit, lo_open=lo_open, hi_open=hi_open)
    where = _interval(lo, hi, lo_open, hi_open, unit)

    def parse(text: str) -> tuple[float, float]:
        parts = text.split(",")
        if len(parts) not in (1, 2):
            raise argparse.ArgumentTypeError(
                f"must be one or two numbers in {where} separated by a comma, got {text!r}")
        try:
            v = [one(p) for p in parts]
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"must be one or two numbers in {where} separated by a comma, got {text!r}") from None
        return (v[0], v[-1])
    parse.__name__ = "pair"
    return parse


def output_dir(text: str) -> Path:
    """A directory that exists or can be created, and in which we can write (not the current
    directory, not '')."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a folder name, got ''")
    p = Path(text)
    probe = p
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not a directory ({str(probe)!r} is a file)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write in {str(probe)!r}")
    return p


def output_file(text: str) -> str:
    """A file path whose folder exists and is writable (checked before a long run)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a file name, got ''")
    p = Path(text)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory")
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write {text!r}: no writable folder {str(folder)!r}")
    return text


def given(args: argparse.Namespace, parser: argparse.ArgumentParser, option: str) -> bool:
    """Whether ``option`` (e.g. ``"--rate"``) was given a value other than its default."""
    for act in parser._actions:
        if option in act.option_strings:
            return bool(getattr(args, act.dest, act.default) != act.default)
    raise KeyError(option)


def refuse_given(args: argparse.Namespace, parser: argparse.ArgumentParser,
                 options: Sequence[str], why: str) -> None:
    """A usage error for the first of ``options`` given that the command would ignore:
    ``error: argument --movements: only with --job movements ...`` (exit code 2). Options the
    parser does not define are skipped, so one list serves commands that differ a little."""
    for opt in options:
        try:
            if given(args, parser, opt):
                parser.error(f"argument {opt}: {why}")
        except KeyError:
            continue


class OneLineErrorParser(argparse.ArgumentParser):
    """Ends a usage error with one line, ``error: <message> (see <prog> --help)``, exit code 2.

    Use it as ``add_subparsers(parser_class=OneLineErrorParser)``; checks made after parsing
    can call :meth:`error` (``args.parser.error(...)`` with ``set_defaults(parser=p)``).
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {message} (see '{self.prog} --help')\n")


