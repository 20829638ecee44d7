"""``fiton detect``: what the capture stage sees in a photo — keypoints, mask, face — with an overlay."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from ._args import add_force, add_observation_inputs, subcommand

log = logging.getLogger(__name__)

HELP = "detect the person in a photo: BODY_25 keypoints, mask, face landmarks, and an overlay PNG"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "detect", HELP)
    p.add_argument("photo", metavar="PHOTO", help="JPEG, PNG, TIFF or EXR photo")
    add_observation_inputs(p)
    p.add_argument("--out", required=True, help="folder for keypoints.json, mask.png, face.json, overlay.png")
    add_force(p, "the --out folder")
    return p


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from .._atomic import atomic_directory, check_output_folder
    from ..capture import observe
    from ..capture.overlay import draw_overlay
    from ..imageio import write_image

    out = Path(args.out)
    policy = {"kind": "detection", "force": args.force, "inputs": [args.photo, args.keypoints, args.mask]}
    check_output_folder(out, **policy)  # before any work
    obs = observe(args.photo, keypoints=args.keypoints, mask=args.mask, person=args.person)
    with atomic_directory(out, **policy) as tmp:
        people = {"version": 1.3, "people": [{"pose_keypoints_2d": obs.keypoints.ravel().round(3).tolist()}]}
        (tmp / "keypoints.json").write_text(json.dumps(people) + "\n")
        if obs.mask is not None:
            write_image(tmp / "mask.png", obs.mask.astype(np.float32))
        if obs.face is not None:
            (tmp / "face.json").write_text(json.dumps({"landmarks": obs.face.round(3).tolist()}) + "\n")
        write_image(tmp / "overlay.png", draw_overlay(obs.photo.pixels, obs.keypoints, obs.mask, obs.face))
        summary = {"photo": obs.photo.path, "size": [obs.photo.width, obs.photo.height], "person": obs.person,
                   "sources": obs.sources, "warnings": obs.warnings, "figures": obs.figures,
                   "focal_px": obs.photo.focal_px}
        (tmp / "observation.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {out}/: keypoints ({obs.sources.get('keypoints')}), mask ({obs.sources.get('mask', 'none')}), "
          f"face ({obs.sources.get('face', 'none')}), overlay.png")
    return 0
