"""``fiton package``: a usdz of an asset with its textures, checked by USD's usdz validators."""

from __future__ import annotations

import argparse
import logging

from ._args import add_force, subcommand, variant_selection

log = logging.getLogger(__name__)

HELP = "package a stage and its textures as usdz (variant sets kept; --arkit flattens one selection)"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "package", HELP)
    p.add_argument("stage", metavar="STAGE", help="the asset's root layer")
    p.add_argument("--usdz", required=True, metavar="OUT.usdz", help="the package to write")
    p.add_argument("--arkit", action="store_true",
                   help="ARKit's packager: flattens the stage, baking in one selection of each variant set, and "
                        "hair curves into cards (ARKit's viewers draw no curves); checked by ARKit's rules")
    p.add_argument("--variant", type=variant_selection, action="append", default=[], metavar="SET=VALUE",
                   help="with --arkit: the variant to bake in (repeatable)")
    add_force(p, "the --usdz file")
    return p


def run(args: argparse.Namespace) -> int:
    from ..usd.package import package_usdz

    findings = package_usdz(args.stage, args.usdz, arkit=args.arkit, variants=dict(args.variant),
                            force=args.force)
    for f in findings:
        print(f)
    errors = [f for f in findings if f.severity == "error"]
    checks = "usdz validators and ARKit rules" if args.arkit else "usdz validators"
    print(f"wrote {args.usdz}: {checks} {'failed' if errors else 'passed'} ({len(findings)} findings)")
    return 1 if errors else 0
