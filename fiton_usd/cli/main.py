"""The ``fiton`` command: ``main(argv) -> int`` with usdchecker's exit codes.

0 success, 1 failed run or failed checks, 2 usage error or unreadable input.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from .. import __version__
from ..errors import FitonError
from . import (
    avatar_cmd,
    build_cmd,
    compare_cmd,
    detect_cmd,
    dress_cmd,
    garment_cmd,
    inspect_cmd,
    mesh_cmd,
    models_cmd,
    package_cmd,
    render_cmd,
    validate_cmd,
)
from ._args import DefaultsFormatter

log = logging.getLogger(__name__)

#: Subcommand modules: each has ``add_parser(subparsers)`` and ``run(args) -> int``.
COMMANDS = {"models": models_cmd, "mesh": mesh_cmd, "avatar": avatar_cmd,
            "validate": validate_cmd, "render": render_cmd,
            "inspect": inspect_cmd, "package": package_cmd,
            "detect": detect_cmd, "build": build_cmd,
            "compare": compare_cmd, "garment": garment_cmd,
            "dress": dress_cmd}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fiton",
        description="One photo of a person to a personalised, animatable, dressable avatar in OpenUSD.",
        formatter_class=DefaultsFormatter,
    )
    parser.add_argument("--version", action="version", version=f"fiton-usd {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log progress (-v) or debug detail (-vv) to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return COMMANDS[args.command].run(args)
    except FitonError as exc:
        print(f"fiton {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        print(f"fiton {args.command}: interrupted; no partial output was kept", file=sys.stderr)
        return 1
    except OSError as exc:
        # the file system said no (permissions, a full disk, a path of the wrong kind): the path and the fix
        from .._atomic import write_error

        error = write_error(exc, exc.filename or "", "read or write")
        print(f"fiton {args.command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except Exception as exc:
        if args.verbose >= 2:
            raise
        print(f"fiton {args.command}: failed: {exc!r} (a bug: run with -vv for the traceback and "
              "report it)", file=sys.stderr)
        return 1


def entry() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == "__main__":
    sys.exit(main())
