"""``fiton dress``: fit catalogue garments to an avatar and write a look (one variant set per slot)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from ..errors import InputError
from ..names import prim_name_from
from ._args import add_force, prim_name, subcommand, variant_selection

log = logging.getLogger(__name__)

HELP = "dress an avatar: fit catalogue garments (any number per slot, inner layers first) and write a look stage"
#: Fitting methods (``fiton_usd.garments.fit.METHODS``), listed here so --help works without importing them.
METHODS = ("surface", "regression", "drape")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "dress", HELP)
    p.add_argument("avatar", metavar="AVATAR.usda", help="the avatar's root layer")
    p.add_argument("--garments", metavar="ID,ID,…",
                   help="catalogue garment ids, any number per slot (each slot is a variant set of them all "
                        "plus none), e.g. tshirt,longsleeve,trousers,shorts,skirt,dress,jacket; "
                        "`fiton garment list` shows the catalogue (default with --like: all of them)")
    p.add_argument("--like", metavar="PHOTO",
                   help="a photo whose outfit the look's default selection matches: per slot the nearest "
                        "garment, tinted with the photo's colours (--default wins); warns when the photo's person "
                        "seems another than the avatar's")
    p.add_argument("--default", action="append", default=[], type=variant_selection, metavar="SLOT=ID",
                   help="the look's default outfit for SLOT (repeatable; ID may be none); other slots wear "
                        "their first garment, and a dress only when no top or bottom is given")
    p.add_argument("--out", help="the look to write (default: looks/AVATAR.usda)")
    p.add_argument("--method", default="surface", help=f"fitting method: {', '.join(METHODS)}")
    p.add_argument("--catalog", help="catalogue folder (default: $FITON_CATALOG or the repository's catalog/)")
    p.add_argument("--name", type=prim_name("--name", "look name"),
                   help="the look's root prim, a USD prim name (default: the --out file's stem made one)")
    add_force(p, "the --out file")
    return p


def _garment_ids(text: str) -> tuple[str, ...]:
    ids = [s.strip() for s in text.split(",") if s.strip()]
    if not ids:
        raise InputError(f"--garments {text!r}: give garment ids separated by commas, e.g. tshirt,trousers")
    return tuple(ids)


def run(args: argparse.Namespace) -> int:
    from ..pipeline import DressRequest, dress

    if args.method not in METHODS:
        raise InputError(f"--method {args.method!r}: choose one of {', '.join(METHODS)}")
    avatar = Path(args.avatar)
    out = Path(args.out) if args.out else Path("looks") / f"{avatar.stem}.usda"
    defaults = dict(args.default)
    if len(defaults) != len(args.default):
        raise InputError("--default: one selection per slot")
    if args.garments is None and args.like is None:
        raise InputError("give --garments ID,ID,… (`fiton garment list` shows the catalogue) or --like PHOTO")
    garments = () if args.garments is None else _garment_ids(args.garments)
    request = DressRequest(avatar=avatar, garments=garments, out=out, default=defaults or None,
                           method=args.method, catalog=Path(args.catalog) if args.catalog else None,
                           name=args.name or prim_name_from(out.stem, fallback="look"),  # 2024_look → _2024_look
                           force=args.force, like=Path(args.like) if args.like else None)
    result = dress(request, progress=lambda _fit, line: print(line))
    outfit = ", ".join(f"{slot}={gid}" for slot, gid in result.default.items())
    print(f"wrote {result.look} ({len(result.fitted)} garments in {result.seconds:.1f} s; default outfit {outfit}; "
          "switch with --variant SLOT=ID or in usdview)")
    return 0
