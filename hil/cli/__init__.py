"""CLI: one module per subcommand, each registering itself (as cantools' subparsers do).

A bad option is a one-line usage error naming it and its accepted values (exit code 2); outside
``--debug`` (before or after the subcommand) any other error ends as ``error: <message>`` with exit
code 1, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from hil.cli.commands import COMMANDS
from hil.cli.common import resolve_bus_args
from hil.cli.validate import OneLineErrorParser
from protocol.errors import IcddrError


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with ``only``, that command's options alone are defined (its
    module imported), the others listed by name and help (all of them for ``only=""``)."""
    parser = OneLineErrorParser(
        prog="python -m hil",
        description="IC DDR hardware-in-the-loop emulator over CAN (Kim, Imperial College, 1991).")
    parser.add_argument("--debug", action="store_true", help="show tracebacks (default off)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=OneLineErrorParser)
    for name, (module, help_text) in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(f"hil.cli.{module}").register(sub)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def version() -> str:
    """The installed package's version (pyproject.toml), else ``unknown``."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("icddr-hil")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _command_in(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names, if any (the first word that is not an option)."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command_in(argv) or "").parse_args(argv)
    if not args.debug:  # python-can's interfaces log warnings of their own (a missing vendor
        logging.getLogger("can").setLevel(logging.ERROR)  # library): the error line says it
    resolve_bus_args(args)  # --interface/--channel/--bitrate with python-can's configuration
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        print(f"error: {str(exc) or 'interrupted'}", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of our output went away (`hil conformance --list | head`): end quietly, as
        # Unix tools do, with stdout pointed at /dev/null so that the exit's flush cannot fail
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE
    except (IcddrError, ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
