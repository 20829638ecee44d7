"""``fiton validate``: USD's validators and fiton's rules over a stage (usdchecker's contract)."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from ._args import subcommand

log = logging.getLogger(__name__)

HELP = "validate a stage with USD's validators and fiton's rules (exit 0 clean, 1 failed, 2 unreadable)"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "validate", HELP)
    p.add_argument("stage", nargs="?", metavar="STAGE", help="the stage to check (.usda/.usdc/.usdz)")
    p.add_argument("--strict", action="store_true", help="warnings fail the check too")
    p.add_argument("--dump-rules", action="store_true", help="list the rules that run, and exit")
    p.add_argument("--json", action="store_true", help="print findings as JSON")
    p.add_argument("--variants", action="store_true",
                   help="the Omniverse Asset Validator checks every combination of the variant sets (a look's "
                        "outfits and clips: seconds to a minute); without it, the authored selection")
    p.add_argument("--no-asset-validator", dest="asset_validator", action="store_false",
                   help="only USD's validators and fiton's rules (the Omniverse Asset Validator, when installed "
                        "with the 'validate' extra, runs by default)")
    return p


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..usd.validate import open_stage, rule_docs, validate_stage

    if args.dump_rules:
        for name, doc in rule_docs():
            print(f"{name}: {doc}")
        return 0
    if not args.stage:
        raise InputError("give the STAGE to validate (or --dump-rules)")
    stage = open_stage(args.stage)
    findings = validate_stage(stage, asset_validator=args.asset_validator, variants=args.variants)
    failing = [f for f in findings if f.severity == "error" or (args.strict and f.severity == "warning")]
    if args.json:
        json.dump({"stage": args.stage, "passed": not failing,
                   "findings": [f.__dict__ for f in findings]}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for f in findings:
            print(f)
        print(f"{args.stage}: {'failed' if failing else 'passed'} "
              f"({len(failing)} failing, {len(findings)} findings)")
    return 1 if failing else 0
