"""``fiton build``: one photo to an avatar asset, a fit report and an overlay.

Parses the flags into a :class:`~fiton_usd.pipeline.BuildRequest`, runs
:func:`fiton_usd.pipeline.build` (the paper's full pipeline: the personalised
open head by default, ``--head none`` for the body's own) and writes the result
with :func:`fiton_usd.pipeline.write_build`.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

import numpy as np

from ..constants import CAMERA_DISTANCE_M
from ..errors import InputError
from ..names import prim_name_from
from ._args import (
    add_force,
    add_observation_inputs,
    check_metres,
    lazy_help,
    metres,
    prim_name,
    range_text,
    subcommand,
)

log = logging.getLogger(__name__)

HELP = "build an avatar asset from one photo: detect, fit, write the stage, fit.json and an overlay"


def _height_help() -> str:
    from ..models import load

    short, tall = load("open-body").height_range()
    return (f"the person's known height, 1.72m or 172cm, within the range the model's training bodies span "
            f"(open-body: {range_text(short, tall, 'm', '.2f')}); wins over EXIF SubjectDistance; not with "
            "--distance")


def _check_scale_cues(args: argparse.Namespace, model) -> None:
    """``--height`` / ``--distance`` as typed, in metres within their ranges (both at once: see the pipeline)."""
    if args.height is not None:
        args.height = check_metres("--height", args.height, *model.height_range(),
                                   f"what {model.name}'s training bodies span")
    if args.distance is not None:
        args.distance = check_metres("--distance", args.distance, *CAMERA_DISTANCE_M, "camera to person", spec="g")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "build", HELP)
    p.add_argument("photo", metavar="PHOTO", help="a photo of one standing person, facing the camera")
    p.add_argument("--out", required=True, help="asset folder (NAME/ → NAME.usda)")
    add_force(p, "the --out folder")
    p.add_argument("--name", type=prim_name("--name", "asset name"),
                   help="asset name, a USD prim name (default: the folder's name made one: 2024_scan → _2024_scan)")
    lazy_help(p.add_argument("--height", type=metres("height", "1.72m"), metavar="1.72m"), _height_help)
    p.add_argument("--distance", type=metres("distance", "3.2m"), metavar="3.2m",
                   help="camera to person (pelvis depth), e.g. a capture rig's, "
                        f"{range_text(*CAMERA_DISTANCE_M, 'm')}; default: EXIF SubjectDistance where the photo has "
                        "one (unless --height). Fixes the body's scale, like --height: give one of the two")
    p.add_argument("--model", default="open-body", help="body model name or official model file")
    p.add_argument("--head", metavar="MODEL", default="open-head",
                   help="the head stitched onto the neck: open-head (the personalised head fitted to the face) "
                        "or a FLAME file; none keeps the body's own head")
    add_observation_inputs(p)
    return p


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_folder
    from ..models import BodyModel, load
    from ..pipeline import BuildRequest, build, write_build
    from ..usd.outputs import avatar_folder_kind

    out = Path(args.out)
    name = args.name or prim_name_from(out.resolve().name, fallback="avatar")
    request = BuildRequest(photo=Path(args.photo), name=name, model=args.model,
                           head=None if args.head.lower() == "none" else args.head,
                           keypoints=args.keypoints and Path(args.keypoints), mask=args.mask and Path(args.mask),
                           person=args.person)
    check_output_folder(out, "avatar", force=args.force, inputs=request.inputs,
                        recognise=avatar_folder_kind)  # before any work
    model = load(args.model)
    if not isinstance(model, BodyModel):
        raise InputError(f"--model {args.model!r} is a {model.kind} model; give a body model")
    _check_scale_cues(args, model)  # the flags as typed, with a hint at the unit
    request = dataclasses.replace(request, height_m=args.height, distance_m=args.distance)
    result = build(request)
    root = write_build(result, out, force=args.force, inputs=request.inputs)
    print(f"wrote {root}, fit.json, overlay.png: median keypoint error "
          f"{np.nanmedian(result.fit.residual_px):.1f} px, {result.report['timings']['total_s']:.1f} s")
    return 0
