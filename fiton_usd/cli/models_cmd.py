"""``fiton models``: list the available models with their counts and licences."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from ._args import subcommand

log = logging.getLogger(__name__)

HELP = "list models: vertices, faces, joints, shape and expression dimensions, licence"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "models", HELP)
    p.add_argument("specs", nargs="*", metavar="MODEL",
                   help="model names or files to describe (default: the embedded models)")
    p.add_argument("--json", action="store_true", help="print JSON for machines")
    return p


def run(args: argparse.Namespace) -> int:
    from ..models import available_models, load

    specs = args.specs or available_models()
    rows = [load(spec).summary() for spec in specs]
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    cols = ("name", "kind", "vertices", "faces", "joints", "shape", "expression", "licence")
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols[:-1]}
    print("  ".join(c.ljust(widths[c]) for c in cols[:-1]) + "  licence")
    for r in rows:
        print("  ".join(str(r[c]).ljust(widths[c]) for c in cols[:-1]) + "  " + r["licence"])
    return 0
