"""``fiton garment``: build a catalogue garment from a pattern, import a mesh as one, list the catalogue."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from ..constants import GARMENT_EDGE_CM
from ..errors import InputError
from ._args import add_force, bounded, prim_name, range_text, subcommand

log = logging.getLogger(__name__)

HELP = "catalogue garments: build from a pattern (drape), import a mesh, list"
_UNITS = ("m", "cm", "mm", "in")
_UP_AXES = ("y", "z")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "garment", HELP)
    actions = p.add_subparsers(dest="garment_command", metavar="ACTION", required=True)

    build = subcommand(actions, "build", "drape a pattern on the template body and write the garment asset")
    build.add_argument("pattern", metavar="PATTERN", help="pattern file (JSON, cm)")
    build.add_argument("--out", help="asset folder (default: CATALOG/ID/)")
    build.add_argument("--resolution", type=bounded(float, *GARMENT_EDGE_CM, "cm", example=1.5), metavar="CM",
                       help=f"target triangle edge length, {range_text(*GARMENT_EDGE_CM, 'cm')} "
                            "(default: the pattern's)")
    build.add_argument("--catalog", help="catalogue folder (default: $FITON_CATALOG or the repository's catalog/)")
    add_force(build, "an existing garment of the id, and what it learned from drapes")

    imp = subcommand(actions, "import", "import a garment mesh (OBJ, PLY, glTF, …) as a catalogue asset")
    imp.add_argument("mesh", metavar="MESH", help="the mesh file")
    imp.add_argument("--id", required=True, type=prim_name("--id", "garment id"),
                     help="garment id: asset and prim name (letters, digits, _), e.g. tshirt")
    imp.add_argument("--category", required=True, help="DeepFashion2 category, e.g. short_sleeve_top")
    imp.add_argument("--slot", required=True, help="look slot: top, bottom, full or outer")
    imp.add_argument("--units", choices=_UNITS, help="length unit of the mesh file (default: its metadata, "
                     "else detected from the garment's size)")
    imp.add_argument("--up", choices=_UP_AXES, help="up axis of the mesh file (default: its metadata, else detected)")
    imp.add_argument("--layer", type=int, default=0, help="stacking order, 0 next to the skin")
    imp.add_argument("--out", help="asset folder (default: CATALOG/ID/)")
    imp.add_argument("--catalog", help="catalogue folder (default: $FITON_CATALOG or the repository's catalog/)")
    add_force(imp, "an existing garment of the id, and what it learned from drapes")

    lst = subcommand(actions, "list", "list the garments of the catalogue")
    lst.add_argument("--catalog", help="catalogue folder (default: $FITON_CATALOG or the repository's catalog/)")
    lst.add_argument("--json", action="store_true", help="print JSON for machines")
    return p


def _out_dir(args, garment_id: str) -> Path:
    from ..usd.garment import catalog_dir

    return Path(args.out) if args.out else catalog_dir(args.catalog) / garment_id


def _report(path: Path, garment, seconds: float) -> None:
    info = garment.info
    print(f"wrote {path} ({info.id}: {info.category}, slot {info.slot}, layer {info.layer}; "
          f"{len(garment.mesh.points)} points, {len(garment.mesh.triangles)} triangles) in {seconds:.1f} s")


def _build(args) -> int:
    from ..garments.build import build_garment
    from ..garments.pattern import load_pattern
    from ..usd.garment import check_garment_output, write_garment

    pattern = Path(args.pattern)
    if not pattern.is_file():
        raise InputError(f"pattern {str(pattern)!r} does not exist")
    garment_id = load_pattern(pattern).info.id
    check_garment_output(_out_dir(args, garment_id), garment_id, force=args.force,  # before the drape
                         another="change info.id in the pattern")
    t0 = time.perf_counter()
    garment = build_garment(pattern, resolution_cm=args.resolution)
    path = write_garment(garment, _out_dir(args, garment.info.id), force=args.force)
    _report(path, garment, time.perf_counter() - t0)
    return 0


def _import(args) -> int:
    from ..garments.importer import import_garment
    from ..usd.garment import check_garment_output, write_garment

    mesh = Path(args.mesh)
    if not mesh.is_file():
        raise InputError(f"mesh {str(mesh)!r} does not exist")
    if args.layer < 0:
        raise InputError(f"--layer {args.layer}: give 0 (next to the skin) or more")
    check_garment_output(_out_dir(args, args.id), args.id, force=args.force)  # before the import
    t0 = time.perf_counter()
    garment, report = import_garment(mesh, garment_id=args.id, category=args.category, slot=args.slot,
                                     layer=args.layer, units=args.units, up=args.up)
    path = write_garment(garment, _out_dir(args, garment.info.id), force=args.force)
    _report(path, garment, time.perf_counter() - t0)
    for key, value in (report or {}).items():
        print(f"  {key}: {json.dumps(value, default=str) if isinstance(value, dict | list) else value}")
    return 0


def _list(args) -> int:
    from ..usd.garment import catalog_dir, list_garments

    infos = list_garments(args.catalog)
    if args.json:
        json.dump({"catalog": str(catalog_dir(args.catalog)),
                   "garments": [{"id": g.id, "name": g.name, "category": g.category, "slot": g.slot,
                                 "layer": g.layer, "size": g.size} for g in infos]}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    if not infos:
        print(f"no garments in {catalog_dir(args.catalog)} (add one with `fiton garment build PATTERN`)")
        return 0
    for g in infos:
        print(f"{g.id:16s} {g.slot:7s} layer {g.layer}  {g.category:20s} {g.size:4s} {g.name}")
    return 0


def run(args: argparse.Namespace) -> int:
    return {"build": _build, "import": _import, "list": _list}[args.garment_command](args)
