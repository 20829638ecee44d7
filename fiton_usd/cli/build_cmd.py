"""``fiton build``: one photo to an avatar asset, a fit report and an overlay.

Parses the flags into a :class:`~fiton_usd.pipeline.BuildRequest`, runs
:func:`fiton_usd.pipeline.build` (the paper's full pipeline: the personalised
open head by default, ``--head none`` for the body's own) and writes the result
with :func:`fiton_usd.pipeline.write_build`.

What is known of the person (``--sex``, ``--height``, ``--weight``, ``--age``) is
checked here as typed, against :data:`~fiton_usd.constants.PERSON_HEIGHT_M`,
``PERSON_WEIGHT_KG`` and ``PERSON_AGE_YEARS``, before any output is touched; a
value the photo contradicts is the pipeline's to warn about. An age needs no
unit (``35`` is 35 years, as is ``35y``); a height or weight without one is
answered with the unit it probably lacks.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from ..constants import CAMERA_DISTANCE_M, PERSON_AGE_YEARS, PERSON_HEIGHT_M, PERSON_WEIGHT_KG
from ..names import prim_name_from
from ._args import (
    add_force,
    add_observation_inputs,
    check_kilograms,
    check_metres,
    check_years,
    kilograms,
    lazy_help,
    metres,
    prim_name,
    range_text,
    subcommand,
    years,
)

log = logging.getLogger(__name__)

HELP = "build an avatar asset from one photo: detect, fit, write the stage, fit.json and an overlay"


#: ``--sex`` choices: :data:`fiton_usd.fit.person.SEXES` (not imported: ``fiton --help`` stays quick).
SEXES = ("female", "male")


def _height_help() -> str:
    from ..models import load

    short, tall = load("open-body").height_range()
    return (f"the person's known height, 1.72m or 172cm, {range_text(*PERSON_HEIGHT_M, 'm', '.2f')}; outside "
            f"the model's training bodies (open-body: {range_text(short, tall, 'm', '.2f')}) the body is fitted "
            "as near as the model reaches, with a warning. Wins over EXIF SubjectDistance; not with --distance")


def _check_person_flags(args: argparse.Namespace) -> None:
    """``--height``, ``--weight``, ``--age`` and ``--distance`` as typed, within their ranges, in the units typed."""
    if args.height is not None:
        args.height = check_metres("--height", args.height, *PERSON_HEIGHT_M, "a person's height", example="1.72m")
    if args.weight is not None:
        args.weight = check_kilograms("--weight", args.weight, *PERSON_WEIGHT_KG, "a person's weight",
                                      example="72kg")
    if args.age is not None:
        args.age = check_years("--age", args.age, *PERSON_AGE_YEARS,
                               "an adult's: the body model's shape space is learned from adults", example="35y")
    if args.distance is not None:
        args.distance = check_metres("--distance", args.distance, *CAMERA_DISTANCE_M, "camera to person", spec="g",
                                     example="3.2m")


def _summary(report: dict) -> str:
    """One line of what was fitted: the sex (given or estimated), height, weight and age; the stance."""
    person, stance = report["person"], report["stance"]
    if person["sex"] is None:
        sex = "sex of the model file"
    elif person["sex_source"] == "estimated":
        sex = f"{person['sex']} (estimated, confidence {person['sex_confidence']:.2f})"
    else:
        sex = f"{person['sex']} ({person['sex_source']})"
    fitted = []
    for key, unit, spec in (("height_m", "m", ".2f"), ("weight_kg", "kg", ".1f"), ("age_years", "y", ".0f")):
        value, source = person[key]["value"], person[key]["source"]
        if value is not None:  # a model without a phenotype has no age of its own
            fitted.append(f"{value:{spec}} {unit}" + ("" if source == "estimated" else f" ({source})"))
    return (f"person: {sex}; fitted {', '.join(fitted)}; "
            f"lean {stance['lean_deg']:.1f}°, camera pitch {stance['camera_pitch_deg']:.1f}°")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "build", HELP)
    p.add_argument("photo", metavar="PHOTO", help="a photo of one standing person, facing the camera")
    p.add_argument("--out", required=True, help="asset folder (NAME/ → NAME.usda)")
    add_force(p, "the --out folder")
    p.add_argument("--name", type=prim_name("--name", "asset name"),
                   help="asset name, a USD prim name (default: the folder's name made one: 2024_scan → _2024_scan)")
    p.add_argument("--sex", type=str.lower, choices=SEXES,
                   help="the person's sex: the body's chest and pelvis follow it (default: both are fitted and the "
                        "photo chooses; fit.json says which, and how confidently)")
    lazy_help(p.add_argument("--height", type=metres("height", "1.72m"), metavar="1.72m"), _height_help)
    p.add_argument("--weight", type=kilograms("weight", "72kg"), metavar="72kg",
                   help=f"the person's known weight, 72kg or 158lb, {range_text(*PERSON_WEIGHT_KG, 'kg')}: the "
                        "body's volume follows it (default: the silhouette and the shape prior decide)")
    p.add_argument("--age", type=years("age", "35y"), metavar="35y",
                   help=f"the person's age in years, 35y or 35, {range_text(*PERSON_AGE_YEARS, 'years')}: sets "
                        "the body's phenotype (default: fitted within the adult range)")
    p.add_argument("--distance", type=metres("distance", "3.2m"), metavar="3.2m",
                   help="camera to person (pelvis depth), e.g. a capture rig's, "
                        f"{range_text(*CAMERA_DISTANCE_M, 'm')}; default: EXIF SubjectDistance where the photo has "
                        "one (unless --height). Fixes the body's scale, like --height: give one of the two")
    p.add_argument("--model", default="open-body", help="body model name or official model file")
    p.add_argument("--head", metavar="MODEL", default="open-head",
                   help="the head stitched onto the neck: open-head (the personalised head fitted to the face) "
                        "or a FLAME file; none keeps the body's own head")
    p.add_argument("--hair", metavar="auto|none|ID", default="auto",
                   help="the hair: auto (default) reads the style and colour from the photo, none keeps the head "
                        "bald, a catalogue id (`fiton hair list`) takes that style in the photo's colour; written "
                        "as the hair build step (mute it for the bald avatar)")
    p.add_argument("--dress", action="store_true",
                   help="also dress the avatar as in the photo: every catalogue garment fitted, the outfit read "
                        "from the photo (sleeves, legs, outer layer, colours) as the default selection, written "
                        "beside it as NAME.look.usda; fit.json's outfit says what was read and why")
    add_observation_inputs(p)
    return p


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_folder
    from ..pipeline import BuildRequest, build, dress_build, write_build
    from ..usd.outputs import avatar_folder_kind

    _check_person_flags(args)  # the flags as typed, with a hint at the unit, before anything is touched
    out = Path(args.out)
    name = args.name or prim_name_from(out.resolve().name, fallback="avatar")
    request = BuildRequest(photo=Path(args.photo), name=name, model=args.model,
                           head=None if args.head.lower() == "none" else args.head,
                           keypoints=args.keypoints and Path(args.keypoints), mask=args.mask and Path(args.mask),
                           person=args.person, height_m=args.height, distance_m=args.distance, sex=args.sex,
                           weight_kg=args.weight, age_years=args.age, hair=args.hair, dress=args.dress)
    check_output_folder(out, "avatar", force=args.force, inputs=request.inputs,
                        recognise=avatar_folder_kind)  # before any work
    result = build(request)  # its warnings are logged as it finds them
    root = write_build(result, out, force=args.force, inputs=request.inputs)
    print(f"wrote {root}, fit.json, overlay.png: median keypoint error "
          f"{np.nanmedian(result.fit.residual_px):.1f} px, {result.report['timings']['total_s']:.1f} s")
    print(_summary(result.report))
    if args.dress and result.report.get("outfit"):
        dressed = dress_build(result, root, force=args.force)
        outfit = ", ".join(f"{slot}={gid}" for slot, gid in dressed.default.items())
        print(f"wrote {dressed.look}: {len(dressed.fitted)} garments, the photo's outfit {outfit} selected")
    return 0
