"""Person masks: reading them, refining a coarse one with GrabCut, and scoring them."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingDependencyError

log = logging.getLogger(__name__)

__all__ = ["read_mask", "refine_mask", "mask_iou"]


def read_mask(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """A mask image (white = person) as ``(H, W) bool`` of the photo's ``shape``.

    Raises:
        InputError: unreadable, or of another size than the photo.
    """
    from ..imageio import read_image

    pixels = read_image(path)
    if pixels.shape[:2] != tuple(shape):
        raise InputError(f"mask {str(path)!r} is {pixels.shape[1]}x{pixels.shape[0]} px but the photo is "
                         f"{shape[1]}x{shape[0]}; give a mask of the photo's size")
    channel = pixels[..., 3] if pixels.shape[2] == 4 and pixels[..., 3].min() < 1 else pixels[..., :3].mean(-1)
    return channel > 0.5


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def refine_mask(pixels: np.ndarray, coarse: np.ndarray, keypoints: np.ndarray | None = None,
                *, iterations: int = 4) -> np.ndarray:
    """GrabCut seeded by a coarse person probability and the keypoints.

    Args:
        pixels: ``(H, W, 3)`` sRGB photo in [0, 1].
        coarse: ``(H, W)`` person probability in [0, 1] (selfie segmentation).
        keypoints: ``(25, 3)`` BODY_25 keypoints (pixels): the limbs between
            confident keypoints are certain foreground.

    Returns:
        ``(H, W) bool``.
    """
    try:
        import cv2
    except ModuleNotFoundError as exc:
        raise MissingDependencyError("mask refinement needs OpenCV: pip install 'fiton-usd[capture]'") from exc
    from .keypoints import BODY_25

    h, w = coarse.shape
    labels = np.full((h, w), cv2.GC_PR_BGD, dtype=np.uint8)
    labels[coarse > 0.3] = cv2.GC_PR_FGD
    # a coarse mask overshoots by a few percent of the image: only its core is certain
    margin = max(3, min(h, w) // 25)
    core = cv2.erode((coarse > 0.9).astype(np.uint8), np.ones((margin, margin), np.uint8))
    labels[core > 0] = cv2.GC_FGD
    grown = cv2.dilate((coarse > 0.1).astype(np.uint8), np.ones((15, 15), np.uint8), iterations=2)
    labels[grown == 0] = cv2.GC_BGD
    if keypoints is not None:
        bones = (("neck", "mid_hip"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
                 ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"), ("left_hip", "left_knee"),
                 ("left_knee", "left_ankle"), ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
                 ("neck", "nose"))
        sure = np.zeros((h, w), np.uint8)
        for a, b in bones:
            pa, pb = keypoints[BODY_25.index(a)], keypoints[BODY_25.index(b)]
            if pa[2] > 0.5 and pb[2] > 0.5:
                cv2.line(sure, (int(pa[0]), int(pa[1])), (int(pb[0]), int(pb[1])), 1, thickness=max(2, h // 200))
        labels[sure > 0] = cv2.GC_FGD
    image = (np.clip(pixels, 0, 1) * 255).astype(np.uint8)[..., ::-1].copy()  # OpenCV wants BGR
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    try:
        cv2.grabCut(image, labels, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    except cv2.error as exc:  # a degenerate seed (all one label): keep the coarse mask
        log.warning("GrabCut failed (%s); keeping the coarse mask", exc)
        return coarse > 0.5
    return np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD))
