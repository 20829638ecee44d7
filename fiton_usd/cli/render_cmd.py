"""``fiton render``: a USD stage rendered with Mitsuba (stills, turntables, contact sheets)."""

from __future__ import annotations

import argparse
import logging
import math
import sys

from ..constants import FIELD_OF_VIEW_DEG, IMAGE_SIDE_PX, SAMPLES_PER_PIXEL, TURNTABLE_FRAMES
from ..errors import InputError
from ..render.render import MAX_OUTFITS, OUTFIT_LIMITS
from ._args import add_force, bounded, image_size, range_text, subcommand, variant_selection

log = logging.getLogger(__name__)

HELP = "render a stage with Mitsuba: a still or a turntable, PNG (and EXR), contact sheet"


def time_code(text: str) -> float:
    """``"12"`` → ``12.0``: a finite time code (argparse type; ``nan`` and ``inf`` are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number; give a time code, e.g. 12") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite time code; give a number, e.g. 12")
    return value


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "render", HELP)
    p.add_argument("stage", metavar="STAGE", help="the stage to render")
    p.add_argument("--time", type=time_code, help="time code (default: the stage's start time)")
    p.add_argument("--clip", help="animation clip (the asset's 'clip' variant), e.g. arms_raise")
    p.add_argument("--variant", type=variant_selection, action="append", default=[], metavar="SET=VALUE",
                   help="select a variant on the default prim, e.g. top=tshirt (repeatable)")
    p.add_argument("--mute", action="append", default=[], metavar="STEP",
                   help="mute a build layer (e.g. stitch, materials) to see the stage before that step")
    p.add_argument("--turntable", type=bounded(int, *TURNTABLE_FRAMES, "frames", example=24), default=0, metavar="N",
                   help=f"render an orbit of N frames and a contact sheet, {range_text(*TURNTABLE_FRAMES)} "
                        "(0: one still)")
    p.add_argument("--all-variants", action="store_true",
                   help="a look: one still per outfit of its garment slots and a contact sheet with each "
                        "outfit named on its tile, denoised unless --no-denoise; not with --turntable or a "
                        "slot's --variant")
    p.add_argument("--limit", type=bounded(int, *OUTFIT_LIMITS, "outfits", example=MAX_OUTFITS),
                   default=MAX_OUTFITS, metavar="N",
                   help=f"with --all-variants: at most N outfits, {range_text(*OUTFIT_LIMITS)} (default: "
                        f"{MAX_OUTFITS}; a bigger wardrobe shows each garment in an outfit, the default first)")
    p.add_argument("--size", type=image_size, default=(512, 512), metavar="WxH",
                   help=f"image size, {range_text(*IMAGE_SIDE_PX, 'pixels')} per side")
    p.add_argument("--spp", type=bounded(int, *SAMPLES_PER_PIXEL, "samples per pixel", example=64), default=64,
                   help=f"samples per pixel, {range_text(*SAMPLES_PER_PIXEL)}")
    p.add_argument("--denoise", action=argparse.BooleanOptionalAction, default=None,
                   help="denoise with Intel Open Image Denoise (extra 'render': mitsuba-oidn); default: on "
                        "with --all-variants, off otherwise")
    p.add_argument("--exr", action="store_true", help="also write linear EXR frames")
    p.add_argument("--transparent", action="store_true", help="no floor or backdrop: RGBA PNGs")
    p.add_argument("--focus", choices=("body", "head"), default="body", help="what fills the frame")
    p.add_argument("--fov", type=bounded(float, *FIELD_OF_VIEW_DEG, "degrees", example=28), default=28.0,
                   help=f"horizontal field of view, {range_text(*FIELD_OF_VIEW_DEG, 'degrees')}")
    p.add_argument("--out", default="renders", help="output folder (frames are added; other files stay)")
    add_force(p, "frame files of the same name")
    return p


def _progress(done: int, total: int, seconds: float) -> None:
    width = 30
    filled = int(width * done / total)
    sys.stderr.write(f"\rrendering [{'#' * filled}{'.' * (width - filled)}] {done}/{total}  {seconds:.1f} s/frame")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    from ..render import RenderOptions, render_stage
    from ..render.render import render_outfits

    variants = dict(args.variant)
    if args.all_variants:
        from ..garments._types import SLOTS

        slots = sorted(set(variants) & set(SLOTS))
        if slots:
            raise InputError(f"--all-variants renders every outfit; drop --variant {', '.join(slots)} "
                             "(or render that outfit alone, without --all-variants)")
    if args.limit != MAX_OUTFITS and not args.all_variants:
        raise InputError(f"--limit {args.limit} caps --all-variants; add --all-variants or drop --limit")
    denoised = args.all_variants if args.denoise is None else args.denoise
    if "clip" in variants and args.clip:
        raise InputError("give the clip once: --clip NAME or --variant clip=NAME")
    options = RenderOptions(width=args.size[0], height=args.size[1], spp=args.spp, time=args.time,
                            clip=args.clip, variants=variants, turntable=args.turntable,
                            denoise=denoised, exr=args.exr, transparent=args.transparent,
                            fov_deg=args.fov, focus=args.focus, mute=tuple(args.mute))
    if args.all_variants:
        if args.turntable:
            raise InputError("--all-variants renders stills; drop --turntable (or render one outfit with --variant)")
        results, sheet = render_outfits(args.stage, args.out, options, progress=_progress, limit=args.limit,
                                        force=args.force)
        for label, result in results:
            print(f"wrote {result.frames[0]}  ({label})")
        print(f"wrote {sheet} ({len(results)} outfits{', denoised' if denoised else ''})")
        return 0
    result = render_stage(args.stage, args.out, options, progress=_progress, force=args.force)
    for f in result.frames[:3]:
        print(f"wrote {f}")
    if len(result.frames) > 3:
        print(f"wrote {len(result.frames) - 3} more frames")
    if result.contact_sheet:
        print(f"wrote {result.contact_sheet}")
    mean = sum(result.seconds_per_frame) / len(result.seconds_per_frame)
    print(f"{len(result.frames)} frame(s), {mean:.2f} s per frame")
    return 0
