"""``fiton compare``: our avatar beside a PIFu-style reconstruction of the same photo (the paper's comparison).

By default the avatar is dressed: the photo-matched look ``fiton build --dress`` wrote
beside it (``fit.json``'s ``outfit.look``), or a look given with ``--avatar``.
Parses the flags into a :class:`~fiton_usd.pipeline.CompareRequest`, runs
:func:`fiton_usd.pipeline.compare` and writes with :func:`fiton_usd.pipeline.write_compare`.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from ..constants import SAMPLES_PER_PIXEL, TURNTABLE_FRAMES
from ._args import add_force, bounded, image_size, range_text, subcommand

log = logging.getLogger(__name__)

HELP = ("render an avatar or look beside a PIFu-style mesh of the same photo, with silhouette IoU, "
        "per-region colour ΔE2000 and mesh figures")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "compare", HELP)
    p.add_argument("--avatar", required=True, metavar="STAGE", help="an avatar written by `fiton build` "
                   "(its fit.json gives the photo's camera; the photo-matched look it names is compared), or a "
                   "look of it (rendered in its default outfit)")
    p.add_argument("--undressed", action="store_true", help="compare the avatar itself, not the photo-matched "
                   "look its fit.json names")
    p.add_argument("--fit", metavar="FIT.json", help="the avatar's fit report (default: fit.json beside STAGE; "
                   "give it for a usdz packaged elsewhere)")
    p.add_argument("--other", required=True, metavar="MESH", help="the other reconstruction (OBJ/PLY, PIFu frame)")
    p.add_argument("--photo", required=True, metavar="PHOTO", help="the photo both were made from")
    p.add_argument("--mask", metavar="FILE", help="the person mask (default: the detector's)")
    p.add_argument("--turntable", type=bounded(int, max(1, TURNTABLE_FRAMES[0]), TURNTABLE_FRAMES[1], "frames",
                                               example=4), default=4, metavar="N",
                   help=f"orbit frames of each, {range_text(max(1, TURNTABLE_FRAMES[0]), TURNTABLE_FRAMES[1])}")
    p.add_argument("--size", type=image_size, default=(384, 512), metavar="WxH", help="size of each image")
    p.add_argument("--spp", type=bounded(int, *SAMPLES_PER_PIXEL, "samples per pixel", example=16), default=16,
                   help=f"samples per pixel (denoised), {range_text(*SAMPLES_PER_PIXEL)}")
    p.add_argument("--out", required=True, help="output folder")
    add_force(p, "the --out folder")
    return p


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_folder
    from ..pipeline import CompareRequest, compare, compare_inputs, write_compare

    out = Path(args.out)
    request = CompareRequest(avatar=Path(args.avatar), other=Path(args.other), photo=Path(args.photo),
                             mask=args.mask and Path(args.mask), fit=args.fit and Path(args.fit),
                             turntable=args.turntable, size=args.size, spp=args.spp, dressed=not args.undressed)
    given = [p for p in (request.avatar, request.other, request.photo, request.mask, request.fit) if p]
    check_output_folder(out, "comparison", force=args.force, inputs=given)  # before any work
    inputs = compare_inputs(request)
    check_output_folder(out, "comparison", force=args.force, inputs=inputs)  # the avatar's own files too
    result = compare(request)
    write_compare(result, out, force=args.force, inputs=inputs)
    for note in result.notes:
        print(f"note: {note}")
    print(f"ours: {result.stage} ({result.figures['compared']})")
    for label in ("fiton", "other"):
        fig = result.figures[label]
        iou = "n/a" if fig["silhouette_iou"] is None else f"{fig['silhouette_iou']:.3f}"
        colour = ", ".join(f"{region} {'n/a' if value is None else f'{value:.1f}'}"
                           for region, value in (fig["delta_e2000"] or {}).items()) or "n/a"
        print(f"{label:6s} silhouette IoU {iou}, ΔE2000 {colour}; components {fig['components']}, "
              f"holes {fig['holes']}, non-manifold edges {fig['non_manifold_edges']}")
    print(f"wrote {out}/compare_sheet.png, compare_photo.png and figures.json")
    return 0
