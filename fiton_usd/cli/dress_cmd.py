"""``fiton dress``: fit catalogue garments to an avatar and write a look (one variant set per slot)."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from ..errors import InputError
from ..names import prim_name_from
from ._args import add_force, prim_name, subcommand

log = logging.getLogger(__name__)

#: Fitting order of the slots within one layer (each fitted over those before it).
_SLOT_ORDER = ("bottom", "full", "top", "outer")

HELP = "dress an avatar: fit catalogue garments (inner layers first) and write a look stage"
#: Fitting methods (``fiton_usd.garments.fit.METHODS``), listed here so --help works without importing them.
METHODS = ("surface", "regression", "drape")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "dress", HELP)
    p.add_argument("avatar", metavar="AVATAR.usda", help="the avatar's root layer")
    p.add_argument("--garments", required=True, metavar="ID,ID,…",
                   help="catalogue garment ids, at most one per slot, e.g. tshirt,trousers,jacket")
    p.add_argument("--out", help="the look to write (default: looks/AVATAR.usda)")
    p.add_argument("--method", default="surface", help=f"fitting method: {', '.join(METHODS)}")
    p.add_argument("--catalog", help="catalogue folder (default: $FITON_CATALOG or the repository's catalog/)")
    p.add_argument("--name", type=prim_name("--name", "look name"),
                   help="the look's root prim, a USD prim name (default: the --out file's stem made one)")
    add_force(p, "the --out file")
    return p


def _garment_ids(text: str) -> list[str]:
    ids = [s.strip() for s in text.split(",") if s.strip()]
    if not ids:
        raise InputError(f"--garments {text!r}: give garment ids separated by commas, e.g. tshirt,trousers")
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise InputError(f"--garments {text!r}: {', '.join(dupes)} given twice")
    return ids


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_file
    from ..usd.garment import get_garment
    from ..usd.look import check_look_path, read_body, write_look
    from ..usd.outputs import layer_kind

    if args.method not in METHODS:
        raise InputError(f"--method {args.method!r}: choose one of {', '.join(METHODS)}")
    avatar = Path(args.avatar)
    ids = _garment_ids(args.garments)
    out = Path(args.out) if args.out else Path("looks") / f"{avatar.stem}.usda"
    args.name = args.name or prim_name_from(out.stem, fallback="look")  # 2024_look.usda → _2024_look
    check_output_file(out, "look", force=args.force, inputs=[avatar], recognise=layer_kind)  # before any work
    check_look_path(out)
    body = read_body(avatar)  # not an avatar: exit 2 before any garment is fitted
    loaded = {gid: get_garment(gid, args.catalog) for gid in ids}
    by_slot: dict[str, str] = {}
    for gid, (garment, _path) in loaded.items():
        slot = garment.info.slot
        if slot in by_slot:
            raise InputError(f"--garments {args.garments!r}: {by_slot[slot]!r} and {gid!r} both fill slot "
                             f"{slot!r}; give one garment per slot (make another look for the other)")
        by_slot[slot] = gid
    if "full" in by_slot and {"top", "bottom"} & set(by_slot):
        worn = ", ".join(repr(by_slot[s]) for s in ("top", "bottom") if s in by_slot)
        log.warning("%r (slot full) hides %s in the look's default selection", by_slot["full"], worn)

    from ..garments.fit import fit_garment

    fitted = []
    # inner layers first: each garment is fitted over those below it
    # inner layers first; within a layer bottoms before tops, so a shirt hangs over the trousers
    for gid in sorted(ids, key=lambda g: (loaded[g][0].info.layer, _SLOT_ORDER.index(loaded[g][0].info.slot),
                                          ids.index(g))):
        garment = loaded[gid][0]
        t0 = time.perf_counter()
        fit = fit_garment(garment, body, method=args.method, under=list(fitted))
        seconds = time.perf_counter() - t0
        fitted.append(fit)
        inside = fit.figures.get("inside_share", float("nan"))
        print(f"{gid:16s} slot {garment.info.slot:6s} layer {garment.info.layer}  {args.method:10s} "
              f"{len(fit.points):6d} points  under {len(fitted) - 1}  {seconds:.2f} s  {100 * inside:.2f} % inside")
    path = write_look(avatar, fitted, out, name=args.name, assets={g: p for g, (_, p) in loaded.items()},
                      force=args.force)
    print(f"wrote {path} ({len(fitted)} garments; switch them with --variant SLOT=ID or in usdview)")
    return 0
