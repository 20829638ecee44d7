"""A reference rasteriser: the silhouette of triangles seen by a :class:`~.camera.Camera`.

Plain numpy, one triangle at a time over its pixel bounding box; slow but
obviously right, which is what checking a renderer against needs.
"""

from __future__ import annotations

import logging

import numpy as np

from .camera import Camera

log = logging.getLogger(__name__)

__all__ = ["silhouette"]


def silhouette(points: np.ndarray, triangles: np.ndarray, camera: Camera) -> np.ndarray:
    """``(H, W) bool``: pixels whose centre is covered by a triangle in front of the camera."""
    h, w = camera.height, camera.width
    mask = np.zeros((h, w), dtype=bool)
    cv = camera.opencv()
    depth = (np.asarray(points, dtype=np.float64) @ cv["R"].T + cv["t"])[:, 2]
    px = camera.project(np.asarray(points, dtype=np.float64))
    for tri in np.asarray(triangles):
        if (depth[tri] <= 0).any():
            continue
        p = px[tri]
        lo = np.floor(p.min(axis=0) - 0.5).astype(int)
        hi = np.ceil(p.max(axis=0) - 0.5).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [w - 1, h - 1])
        if (hi < lo).any():
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1) + 0.5, np.arange(lo[1], hi[1] + 1) + 0.5)
        d = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[2, 0] - p[0, 0]) * (p[1, 1] - p[0, 1])
        if abs(d) < 1e-12:
            continue
        w1 = ((xs - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[2, 0] - p[0, 0]) * (ys - p[0, 1])) / d
        w2 = ((p[1, 0] - p[0, 0]) * (ys - p[0, 1]) - (xs - p[0, 0]) * (p[1, 1] - p[0, 1])) / d
        inside = (w1 >= 0) & (w2 >= 0) & (w1 + w2 <= 1)
        mask[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] |= inside
    return mask
