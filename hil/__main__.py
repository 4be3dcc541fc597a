"""``python -m hil``: the command-line interface."""

from hil.cli import main

raise SystemExit(main())
