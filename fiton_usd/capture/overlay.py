"""Drawing what was observed over the photo: mask tint, skeleton, keypoints, face landmarks (numpy only)."""

from __future__ import annotations

import logging

import numpy as np

from .keypoints import BODY_25

log = logging.getLogger(__name__)

__all__ = ["draw_overlay", "BONES"]

BONES = (("nose", "neck"), ("neck", "mid_hip"), ("neck", "right_shoulder"), ("right_shoulder", "right_elbow"),
         ("right_elbow", "right_wrist"), ("neck", "left_shoulder"), ("left_shoulder", "left_elbow"),
         ("left_elbow", "left_wrist"), ("mid_hip", "right_hip"), ("right_hip", "right_knee"),
         ("right_knee", "right_ankle"), ("mid_hip", "left_hip"), ("left_hip", "left_knee"),
         ("left_knee", "left_ankle"), ("left_ankle", "left_heel"), ("left_ankle", "left_big_toe"),
         ("right_ankle", "right_heel"), ("right_ankle", "right_big_toe"))


def _disk(img: np.ndarray, x: float, y: float, r: float, colour) -> None:
    h, w = img.shape[:2]
    x0, x1 = int(max(0, x - r)), int(min(w, x + r + 1))
    y0, y1 = int(max(0, y - r)), int(min(h, y + r + 1))
    if x1 <= x0 or y1 <= y0:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    img[y0:y1, x0:x1][(xx - x) ** 2 + (yy - y) ** 2 <= r * r] = colour


def _line(img: np.ndarray, a, b, r: float, colour) -> None:
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) / max(r, 1)) + 2
    for t in np.linspace(0, 1, n):
        _disk(img, a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), r, colour)


def draw_overlay(pixels: np.ndarray, keypoints: np.ndarray | None = None, mask: np.ndarray | None = None,
                 face: np.ndarray | None = None, silhouette: np.ndarray | None = None) -> np.ndarray:
    """The photo with the person mask tinted blue, a fitted ``silhouette`` outlined in orange,
    the skeleton in green, keypoints in yellow (dim when unsure) and face landmarks in red."""
    img = np.clip(np.asarray(pixels, dtype=np.float32).copy(), 0, 1)
    h, w = img.shape[:2]
    size = max(h, w) / 400.0
    if mask is not None:
        img[mask] = 0.7 * img[mask] + 0.3 * np.array([0.2, 0.45, 1.0])
    if silhouette is not None:
        edge = silhouette & ~(np.roll(silhouette, 1, 0) & np.roll(silhouette, -1, 0)
                              & np.roll(silhouette, 1, 1) & np.roll(silhouette, -1, 1))
        img[edge] = [1.0, 0.55, 0.1]
    if keypoints is not None:
        for a, b in BONES:
            pa, pb = keypoints[BODY_25.index(a)], keypoints[BODY_25.index(b)]
            if pa[2] > 0.3 and pb[2] > 0.3:
                _line(img, pa, pb, 1.2 * size, (0.2, 0.9, 0.3))
        for x, y, c in keypoints:
            if c > 0:
                _disk(img, x, y, 2.5 * size, (1.0, 0.9, 0.1) if c > 0.5 else (0.6, 0.5, 0.1))
    if face is not None:
        for x, y, *_ in face:
            _disk(img, x, y, max(0.6, 0.4 * size), (1.0, 0.15, 0.15))
    return img
