"""The console script's entry point, kept light: a Ctrl-C while the command's modules load exits 130 too."""

from __future__ import annotations

import sys

#: Exit code of an interrupted command (128 + SIGINT, the Unix convention).
INTERRUPTED = 130


def entry() -> None:
    """``fiton``: :func:`fiton_usd.cli.main.main`, with a Ctrl-C anywhere (its imports included) exiting 130."""
    try:
        from .main import main

        code = main()
    except KeyboardInterrupt:
        print("fiton: interrupted", file=sys.stderr)
        code = INTERRUPTED
    sys.exit(code)
