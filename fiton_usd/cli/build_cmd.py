"""``fiton build``: one photo to an avatar asset, a fit report and an overlay.

Capture (keypoints, mask, face), the SMPLify-style fit refined against the
person mask, with ``--head`` the face fit, the face texture and the stitched
head, the avatar (with a ``photo`` clip posing it as in the photo),
``fit.json`` (parameters, the OpenCV camera that reprojects the ``photo`` clip
onto the photo, residuals, the scale cue used, timings, warnings) and
``overlay.png`` (keypoints, mask, fitted silhouette, face landmarks).

One photo fixes the body only up to scale: without ``--height``,
``--distance`` or an EXIF subject distance the size comes from the shape
prior and the body's proportions, and ``fit.json`` warns so.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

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
    """``--height`` / ``--distance`` in metres within their ranges, and not both (before any work)."""
    if args.height is not None and args.distance is not None:
        raise InputError("--height and --distance both fix the body's scale (the focal length links them); "
                         "give one: --height if you know the person's height, else --distance")
    if args.height is not None:
        args.height = check_metres("--height", args.height, *model.height_range(),
                                   f"what {model.name}'s training bodies span")
    if args.distance is not None:
        args.distance = check_metres("--distance", args.distance, *CAMERA_DISTANCE_M, "camera to person", spec="g")


def _fit_face(model, head, fit, obs):
    """The face fit on the photo's landmarks, around the body fit's head joint (None without landmarks)."""
    import numpy as np

    from ..fit.face import fit_face
    from ..models import rodrigues

    if obs.face is None or head.family != "open-head" or "head" not in model.joint_names:
        if head.family != "open-head":
            obs.warnings.append(f"no face fit for {head.name!r} (only open-head has a landmark correspondence)")
        return None, None
    names = list(model.joint_names)
    rot = rodrigues(fit.pose)
    world = [None] * len(names)
    for j, p in enumerate(model.parents):
        world[j] = rot[j] if p < 0 else world[p] @ rot[j]
    j = names.index("head")
    posed = model.forward(shape=fit.shape, pose=fit.pose, dtype=np.float64).joints[j]
    rest = model.forward(shape=fit.shape, dtype=np.float64).joints[j]
    face = fit_face(head, obs.face, fit.camera, world[j], posed, rest)
    from scipy.spatial.transform import Rotation

    # where the fitted head sits: the head joint's rotation with the face fit's correction, and position
    placement = (world[j] @ Rotation.from_rotvec(face.rotation).as_matrix(), posed + face.shift, rest)
    return face, placement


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
    p.add_argument("--head", metavar="MODEL", help="stitch a separate head (open-head or a FLAME file)")
    add_observation_inputs(p)
    return p


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from .._atomic import atomic_write_text, check_output_folder
    from ..assemble import Clip, assemble_avatar, body_avatar
    from ..capture import observe
    from ..capture.keypoints import BODY_25
    from ..capture.overlay import draw_overlay
    from ..fit import fit_body_keypoints
    from ..imageio import write_image
    from ..models import BodyModel, HeadModel, load
    from ..render.camera import Camera
    from ..render.raster import silhouette
    from ..usd import write_avatar
    from ..usd.outputs import avatar_folder_kind

    out = Path(args.out)
    name = args.name or prim_name_from(out.resolve().name, fallback="avatar")
    inputs = [args.photo, args.keypoints, args.mask]
    check_output_folder(out, "avatar", force=args.force, inputs=inputs, recognise=avatar_folder_kind)  # first
    timings = {}
    t0 = time.perf_counter()
    model = load(args.model)
    if not isinstance(model, BodyModel):
        raise InputError(f"--model {args.model!r} is a {model.kind} model; give a body model")
    _check_scale_cues(args, model)
    head = load(args.head) if args.head else None
    if head is not None and not isinstance(head, HeadModel):
        raise InputError(f"--head {args.head!r} is a {head.kind} model; give a head model")
    obs = observe(args.photo, keypoints=args.keypoints, mask=args.mask, person=args.person)
    timings["capture_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    distance, distance_source = args.distance, "--distance"
    cue_warnings = [] if args.height is not None or args.distance is not None or \
        obs.photo.subject_distance_m is not None else [
            "no scale cue (--height, --distance or EXIF SubjectDistance): the body's size is a guess from "
            "its proportions; one photo fixes it only up to scale"]
    if obs.photo.subject_distance_m is not None and args.height is not None:
        log.info("EXIF SubjectDistance %.2f m not used: --height gives the scale", obs.photo.subject_distance_m)
    elif distance is None and obs.photo.subject_distance_m is not None:
        if obs.photo.focal_px is None:
            # a depth fixes the size only as well as the focal length: with a guessed one it misleads
            cue_warnings.append("EXIF SubjectDistance ignored: the photo has no 35 mm-equivalent focal length"
                                + ("" if args.height is not None else "; no scale cue: the body's size is a guess"))
        else:
            distance, distance_source = obs.photo.subject_distance_m, "EXIF SubjectDistance"
    fit = fit_body_keypoints(model, obs.keypoints, obs.photo.width, obs.photo.height,
                             focal_px=obs.photo.focal_px, height_m=args.height, mask=obs.mask,
                             distance_m=distance)
    timings["fit_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    face_fit = None
    if head is None:
        avatar = body_avatar(model, name=name, shape=fit.shape, source=str(args.photo))
    else:
        face_fit, placement = _fit_face(model, head, fit, obs)
        expression = head_texture = None
        if face_fit is not None:
            from ..assemble.face_texture import photo_head_texture
            from ..render.visibility import visible_from_camera

            expression = {n: float(v) for n, v in zip(head.expression_names, face_fit.expression, strict=True)
                          if v > 0.02}
            head_texture, texture_figures = photo_head_texture(
                head, face_fit.identity, face_fit.expression, *placement, fit.camera, obs.photo.pixels,
                visible=visible_from_camera, person_mask=obs.mask)
            timings["texture"] = texture_figures
        avatar = assemble_avatar(model, head, name=name, shape=fit.shape, head_texture=head_texture,
                                 identity=None if face_fit is None else face_fit.identity, expression=expression)
        avatar.record["source"] = str(args.photo)
    timings["face_fit_s"] = 0.0 if face_fit is None else face_fit.seconds
    pose = np.zeros((len(avatar.joint_names), 3))
    pose[: model.num_joints] = fit.pose
    if face_fit is not None and "head" in model.joint_names:
        from scipy.spatial.transform import Rotation

        j = list(model.joint_names).index("head")
        pose[j] = (Rotation.from_rotvec(pose[j]) * Rotation.from_rotvec(face_fit.rotation)).as_rotvec()
    avatar.clips["photo"] = Clip("photo", np.array([1.0]), pose[None], np.zeros((1, 3)))
    avatar.default_clip = "photo"
    root = out / f"{name}.usda"
    # the overlay: the avatar posed by the photo clip, through the reported camera
    cam = Camera.from_opencv(fit.camera["K"], fit.camera["R"], fit.camera["t"], obs.photo.width, obs.photo.height)
    posed = model.forward(shape=fit.shape, pose=fit.pose, dtype=np.float64).vertices
    fitted = silhouette(posed, model.faces, cam)
    overlay = draw_overlay(obs.photo.pixels, obs.keypoints, obs.mask, obs.face, silhouette=fitted)
    from ..capture.masks import mask_iou

    report = {
        "photo": str(args.photo), "asset": str(root), "model": model.name,
        "parameters": {"shape": fit.shape.tolist(), "pose_axis_angle": fit.pose.tolist(),
                       "clip": "photo", "joint_names": list(model.joint_names)},
        "camera": {"convention": "OpenCV: x right, y down, z forward; x_cam = R x_world + t",
                   **fit.camera},
        "residuals_px": {n: (None if np.isnan(v) else round(float(v), 3)) for n, v in zip(BODY_25, fit.residual_px,
                                                                                         strict=True)},
        "mask_iou_fitted_silhouette": None if obs.mask is None else mask_iou(fitted, obs.mask),
        "scale_cue": ({"height_m": args.height} if args.height is not None else {}) |
                     ({"distance_m": distance, "source": distance_source} if distance is not None else {}),
        "sources": obs.sources, "detection": obs.figures, "timings": timings,
        "warnings": obs.warnings + fit.warnings + cue_warnings,
        "iterations": fit.iterations,
    }
    if face_fit is not None:
        report["face"] = {"identity": face_fit.identity.tolist(),
                          "expression": {n: round(float(v), 4) for n, v in zip(head.expression_names,
                                                                                face_fit.expression, strict=True)},
                          "head_rotation_axis_angle": face_fit.rotation.tolist(),
                          "landmark_residual_px_median": float(np.median(face_fit.residual_px))}

    def extra(folder: Path) -> None:  # inside the asset's atomic folder: all or nothing
        timings["assemble_and_write_s"] = time.perf_counter() - t2
        timings["total_s"] = time.perf_counter() - t0
        write_image(folder / "overlay.png", overlay)
        atomic_write_text(folder / "fit.json", json.dumps(report, indent=2) + "\n")

    write_avatar(avatar, out, extra=extra, force=args.force, inputs=inputs)
    for w in fit.warnings + cue_warnings:  # the capture's warnings were logged as it found them
        log.warning("%s", w)
    print(f"wrote {root}, fit.json, overlay.png: median keypoint error "
          f"{np.nanmedian(fit.residual_px):.1f} px, {timings['total_s']:.1f} s")
    return 0
