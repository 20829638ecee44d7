"""Photo → :class:`Observation`: the person's keypoints, mask and face landmarks (the only detector importer).

:func:`observe` reads the photo (OpenImageIO, EXIF orientation), takes keypoints
and a mask from files when given (OpenPose/COCO JSON, a mask image) and runs
the offline MediaPipe detector for whatever is missing: pose landmarks, a
selfie-segmentation mask refined by GrabCut, and face-mesh landmarks on an
upsampled head crop. Large photos are downscaled for detection only.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingDependencyError, NoPersonError
from .keypoints import BODY_25, choose_person, from_mediapipe, missing_keypoints, person_height_px, read_keypoints
from .masks import mask_iou, read_mask, refine_mask
from .photo import Photo, read_photo

log = logging.getLogger(__name__)

__all__ = ["Observation", "observe", "BODY_25", "MIN_PERSON_PX", "DETECT_MAX_SIDE"]

#: People shorter than this in the photo are refused: too few pixels to fit a body to.
MIN_PERSON_PX = 128
#: Keypoints every fit needs: reported missing whatever the source.
_CORE = {"nose", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
         "right_wrist", "mid_hip", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle"}
#: Photos are downscaled to this long side for detection (texture keeps the full size).
DETECT_MAX_SIDE = 1280


@dataclass
class Observation:
    """What the photo shows of one person (pixels of the upright, full-size photo).

    Attributes:
        photo: the :class:`~fiton_usd.capture.photo.Photo`.
        keypoints: ``(25, 3)`` BODY_25 ``x, y, confidence``.
        mask: ``(H, W) bool`` person mask, or None.
        face: ``(478, 3)`` face-mesh landmarks (x, y in pixels; depth), or None.
        person: index of the person among those found.
        sources: where each part came from (a file path or ``"mediapipe"``).
        warnings: what the fit should know (missing keypoints, no mask, …).
        figures: detection figures (e.g. the agreement of the coarse and refined masks).
    """

    photo: Photo
    keypoints: np.ndarray
    mask: np.ndarray | None
    face: np.ndarray | None
    person: int = 0
    sources: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    figures: dict = field(default_factory=dict)


def _resize(image: np.ndarray, scale: float) -> np.ndarray:
    import cv2

    h, w = image.shape[:2]
    return cv2.resize(image, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)


def observe(photo: str | Path, *, keypoints: str | Path | None = None, mask: str | Path | None = None,
            person: int | None = None) -> Observation:
    """Observe the person in ``photo`` (see the module docstring).

    Raises:
        InputError: an unreadable photo, keypoint or mask file; a person under
            :data:`MIN_PERSON_PX` tall; a bad ``person`` index.
        NoPersonError: no person found.
        MissingDependencyError: the detector is needed (no ``keypoints``) but not installed.
    """
    shot = read_photo(photo)
    h, w = shot.height, shot.width
    sources: dict = {}
    warnings: list[str] = []
    figures: dict = {}
    detection = None
    scale = min(1.0, DETECT_MAX_SIDE / max(h, w))

    def run_detector():
        nonlocal detection
        if detection is None:
            from .detector import detect

            small = _resize(shot.pixels, scale) if scale < 1 else shot.pixels
            detection = detect(small)
        return detection

    if keypoints is not None:
        people = read_keypoints(keypoints)
        if not people:
            raise NoPersonError(f"keypoint file {str(keypoints)!r} lists no person")
        index, kp = choose_person(people, person)
        sources["keypoints"] = str(keypoints)
        # a layout's absent points (COCO has no feet) are not "missing"
        provided = {name for i, name in enumerate(BODY_25) if any(p[i, 2] > 0 for p in people)}
    else:
        if person not in (None, 0):
            raise InputError("--person picks among the people of a --keypoints file; the detector finds one")
        found = run_detector()
        if found.pose is None:
            raise NoPersonError(f"no person found in {shot.path!r}")
        index, kp = 0, from_mediapipe(found.pose, w, h)
        sources["keypoints"] = "mediapipe"
        provided = set(BODY_25) - {"left_small_toe", "right_small_toe"}  # MediaPipe has no small toes
    tall = person_height_px(kp)
    if tall < MIN_PERSON_PX:
        raise InputError(f"the person in {shot.path!r} is {tall:.0f} px tall; fiton needs at least "
                         f"{MIN_PERSON_PX} px (use a closer or larger photo)")
    missing = [n for n in missing_keypoints(kp, w, h) if n in provided | _CORE]
    if missing:
        warnings.append(f"keypoints not seen or outside the frame: {', '.join(missing)}; the fit uses the rest")

    person_mask = None
    if mask is not None:
        person_mask = read_mask(mask, (h, w))
        sources["mask"] = str(mask)
    else:
        try:
            found = run_detector()
            coarse = found.segmentation
            small_kp = kp.copy()
            small_kp[:, :2] *= scale
            small = _resize(shot.pixels, scale) if scale < 1 else shot.pixels
            refined = refine_mask(small, coarse, small_kp)
            figures["coarse_vs_refined_mask_iou"] = mask_iou(coarse > 0.5, refined)
            if scale < 1:
                import cv2

                refined = cv2.resize(refined.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
            person_mask = refined
            sources["mask"] = "mediapipe+grabcut"
        except MissingDependencyError:
            warnings.append("no person mask: give --mask or install fiton-usd[capture] for the detector")
    face = None
    try:
        found = run_detector()
        if found.face is not None:
            face = found.face.copy()
            face[:, :3] /= scale
            sources["face"] = "mediapipe"
        else:
            warnings.append("no face landmarks found (the face may be turned away or too small)")
    except MissingDependencyError:
        warnings.append("no face landmarks: install fiton-usd[capture] for the detector")
    for message in warnings:
        log.warning("%s", message)
    return Observation(shot, kp, person_mask, face, index, sources, warnings, figures)
