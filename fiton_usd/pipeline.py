"""The flows the commands run, as library calls with typed requests and results.

:func:`build` is one photo to an avatar — the paper's full pipeline by default:
capture (keypoints, mask, face), the SMPLify-style body fit refined against the
person mask, the face fit, the face texture and the personalised head stitched
onto the neck, and the avatar with a ``photo`` clip that poses it as in the
photo. :func:`write_build` writes it as an asset folder with ``fit.json`` (the
parameters, the OpenCV camera that reprojects the ``photo`` clip onto the
photo, residuals, the scale cue used, timings, warnings) and ``overlay.png``.
``fiton build``, the batch runner and Python users call the same two functions.

One photo fixes the body only up to scale: without a height, a camera distance
or an EXIF subject distance the size comes from the shape prior and the body's
proportions, and the report warns so.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .constants import CAMERA_DISTANCE_M
from .errors import InputError

log = logging.getLogger(__name__)

__all__ = ["BuildRequest", "BuildResult", "build", "write_build", "DEFAULT_HEAD"]

#: The head :func:`build` stitches unless told otherwise: the paper's personalised head.
DEFAULT_HEAD = "open-head"


@dataclass(frozen=True)
class BuildRequest:
    """What :func:`build` is asked: a photo, and what is known of the person and the camera.

    Attributes:
        photo: the photo of one standing person, facing the camera.
        name: the asset name (a USD prim name).
        model: body model name or official model file.
        head: head model stitched onto the neck (``open-head`` or a FLAME file); None keeps
            the body's own head.
        height_m: the person's known height, metres (fixes the scale; not with ``distance_m``).
        distance_m: camera to the person's pelvis, metres (fixes the scale like ``height_m``).
        keypoints: OpenPose or COCO keypoint JSON instead of the detector.
        mask: a person mask image instead of the detector's.
        person: which person of a ``keypoints`` file (default: the largest).
    """

    photo: Path
    name: str
    model: str = "open-body"
    head: str | None = DEFAULT_HEAD
    height_m: float | None = None
    distance_m: float | None = None
    keypoints: Path | None = None
    mask: Path | None = None
    person: int | None = None

    @property
    def inputs(self) -> list[Path]:
        """The files the build reads: no output may replace them."""
        return [Path(p) for p in (self.photo, self.keypoints, self.mask) if p is not None]


@dataclass
class BuildResult:
    """What :func:`build` made.

    Attributes:
        avatar: the avatar (stitched head, skin and face textures, the ``photo`` clip).
        fit: the body fit (shape, pose, camera, residuals).
        face: the face fit, or None (no head, or no face landmarks).
        report: ``fit.json``'s content (timings of the write added by :func:`write_build`).
        overlay: ``(H, W, 3) float32`` sRGB: the photo with keypoints, mask, fitted silhouette
            and face landmarks.
        warnings: what the user should know (no scale cue, an ignored EXIF distance, ...).
    """

    avatar: object
    fit: object
    face: object | None
    report: dict
    overlay: np.ndarray
    warnings: list[str] = field(default_factory=list)


def check_scale_cues(request: BuildRequest, model) -> None:
    """``height_m`` and ``distance_m`` within their ranges, and not both.

    (``fiton build`` checks the flags as typed first, with a hint at the unit.)

    Raises:
        InputError: both given, or one outside its range (the message names the range).
    """
    if request.height_m is not None and request.distance_m is not None:
        raise InputError("--height and --distance both fix the body's scale (the focal length links them); "
                         "give one: --height if you know the person's height, else --distance")
    short, tall = model.height_range()
    if request.height_m is not None and not short <= request.height_m <= tall:
        raise InputError(f"height {request.height_m:g} m is outside {short:.2f}–{tall:.2f} m, what {model.name}'s "
                         "training bodies span; give the person's height in metres")
    near, far = CAMERA_DISTANCE_M
    if request.distance_m is not None and not near <= request.distance_m <= far:
        raise InputError(f"distance {request.distance_m:g} m is outside {near:g}–{far:g} m (camera to person); "
                         "give it in metres")


def _fit_face(model, head, fit, obs):
    """The face fit on the photo's landmarks, around the body fit's head joint (None without landmarks)."""
    from scipy.spatial.transform import Rotation

    from .fit.face import fit_face
    from .models import rodrigues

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
    # where the fitted head sits: the head joint's rotation with the face fit's correction, and position
    placement = (world[j] @ Rotation.from_rotvec(face.rotation).as_matrix(), posed + face.shift, rest)
    return face, placement


def _scale_cue(request: BuildRequest, photo) -> tuple[float | None, str, list[str]]:
    """The camera distance the fit uses, where it comes from, and warnings about the scale."""
    distance, source = request.distance_m, "--distance"
    warnings = [] if request.height_m is not None or request.distance_m is not None or \
        photo.subject_distance_m is not None else [
            "no scale cue (--height, --distance or EXIF SubjectDistance): the body's size is a guess from "
            "its proportions; one photo fixes it only up to scale"]
    if photo.subject_distance_m is not None and request.height_m is not None:
        log.info("EXIF SubjectDistance %.2f m not used: --height gives the scale", photo.subject_distance_m)
    elif distance is None and photo.subject_distance_m is not None:
        if photo.focal_px is None:
            # a depth fixes the size only as well as the focal length: with a guessed one it misleads
            warnings.append("EXIF SubjectDistance ignored: the photo has no 35 mm-equivalent focal length"
                            "; no scale cue: the body's size is a guess")
        else:
            distance, source = photo.subject_distance_m, "EXIF SubjectDistance"
    return distance, source, warnings


def build(request: BuildRequest) -> BuildResult:
    """One photo to an avatar: capture, body fit, face fit and texture, head stitch (see the module docstring).

    Raises:
        InputError: an unreadable photo or input file, a model of the wrong kind, a scale cue
            out of range or given twice.
        NoPersonError: no person found in the photo (exit 1).
    """
    from scipy.spatial.transform import Rotation

    from .assemble import Clip, assemble_avatar, body_avatar
    from .capture import observe
    from .capture.keypoints import BODY_25
    from .capture.masks import mask_iou
    from .capture.overlay import draw_overlay
    from .fit import fit_body_keypoints
    from .models import BodyModel, HeadModel, load
    from .render.camera import Camera
    from .render.raster import silhouette

    timings: dict = {}
    t0 = time.perf_counter()
    model = load(request.model)
    if not isinstance(model, BodyModel):
        raise InputError(f"--model {request.model!r} is a {model.kind} model; give a body model")
    check_scale_cues(request, model)
    head = load(request.head) if request.head else None
    if head is not None and not isinstance(head, HeadModel):
        raise InputError(f"--head {request.head!r} is a {head.kind} model; give a head model")
    obs = observe(request.photo, keypoints=request.keypoints, mask=request.mask, person=request.person)
    timings["capture_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    distance, distance_source, cue_warnings = _scale_cue(request, obs.photo)
    fit = fit_body_keypoints(model, obs.keypoints, obs.photo.width, obs.photo.height,
                             focal_px=obs.photo.focal_px, height_m=request.height_m, mask=obs.mask,
                             distance_m=distance)
    timings["fit_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    face_fit = None
    if head is None:
        avatar = body_avatar(model, name=request.name, shape=fit.shape, source=str(request.photo))
    else:
        face_fit, placement = _fit_face(model, head, fit, obs)
        expression = head_texture = None
        if face_fit is not None:
            from .assemble.face_texture import photo_head_texture
            from .render.visibility import visible_from_camera

            expression = {n: float(v) for n, v in zip(head.expression_names, face_fit.expression, strict=True)
                          if v > 0.02}
            head_texture, texture_figures = photo_head_texture(
                head, face_fit.identity, face_fit.expression, *placement, fit.camera, obs.photo.pixels,
                visible=visible_from_camera, person_mask=obs.mask)
            timings["texture"] = texture_figures
        avatar = assemble_avatar(model, head, name=request.name, shape=fit.shape, head_texture=head_texture,
                                 identity=None if face_fit is None else face_fit.identity, expression=expression)
        avatar.record["source"] = str(request.photo)
    timings["face_fit_s"] = 0.0 if face_fit is None else face_fit.seconds
    # the photo clip: the fitted pose, with the face fit's head correction
    pose = np.zeros((len(avatar.joint_names), 3))
    pose[: model.num_joints] = fit.pose
    if face_fit is not None and "head" in model.joint_names:
        j = list(model.joint_names).index("head")
        pose[j] = (Rotation.from_rotvec(pose[j]) * Rotation.from_rotvec(face_fit.rotation)).as_rotvec()
    avatar.clips["photo"] = Clip("photo", np.array([1.0]), pose[None], np.zeros((1, 3)))
    avatar.default_clip = "photo"
    # the overlay: the body posed by the photo clip, through the reported camera
    cam = Camera.from_opencv(fit.camera["K"], fit.camera["R"], fit.camera["t"], obs.photo.width, obs.photo.height)
    posed = model.forward(shape=fit.shape, pose=fit.pose, dtype=np.float64).vertices
    fitted = silhouette(posed, model.faces, cam)
    overlay = draw_overlay(obs.photo.pixels, obs.keypoints, obs.mask, obs.face, silhouette=fitted)
    timings["assemble_s"] = time.perf_counter() - t2
    timings["total_s"] = time.perf_counter() - t0
    report = {
        "photo": str(request.photo), "asset": f"{request.name}.usda", "model": model.name,
        "head": None if head is None else head.name,
        "parameters": {"shape": fit.shape.tolist(), "pose_axis_angle": fit.pose.tolist(),
                       "clip": "photo", "joint_names": list(model.joint_names)},
        "camera": {"convention": "OpenCV: x right, y down, z forward; x_cam = R x_world + t",
                   **fit.camera},
        "residuals_px": {n: (None if np.isnan(v) else round(float(v), 3))
                         for n, v in zip(BODY_25, fit.residual_px, strict=True)},
        "mask_iou_fitted_silhouette": None if obs.mask is None else mask_iou(fitted, obs.mask),
        "scale_cue": ({"height_m": request.height_m} if request.height_m is not None else {}) |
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
    for w in fit.warnings + cue_warnings:  # the capture's warnings were logged as it found them
        log.warning("%s", w)
    return BuildResult(avatar=avatar, fit=fit, face=face_fit, report=report, overlay=overlay,
                       warnings=fit.warnings + cue_warnings)


def write_build(result: BuildResult, out_dir: str | Path, *, force: bool = False, inputs=()) -> Path:
    """Write ``result`` as an avatar asset folder with ``fit.json`` and ``overlay.png``; return the root layer.

    The folder follows the output policy (:mod:`fiton_usd._atomic`): it replaces an
    avatar fiton wrote, anything else only with ``force``, never one holding ``inputs``.

    Raises:
        OutputConflictError: ``out_dir`` holds something the policy does not let it replace.
    """
    from ._atomic import atomic_write_text
    from .imageio import write_image
    from .usd import write_avatar

    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    report = json.loads(json.dumps(result.report))  # a copy: the result stays as built

    def extra(folder: Path) -> None:  # inside the asset's atomic folder: all or nothing
        report["timings"]["write_s"] = time.perf_counter() - t0
        report["asset"] = str(out_dir / f"{result.avatar.name}.usda")
        write_image(folder / "overlay.png", result.overlay)
        atomic_write_text(folder / "fit.json", json.dumps(report, indent=2) + "\n")

    return write_avatar(result.avatar, out_dir, extra=extra, force=force, inputs=inputs)
