"""Textures made from arrays: the skin tone, procedural eyes, and UV-space rasterisation.

Images are ``(H, W, 3) float32`` sRGB in [0, 1], row 0 at the top (v = 1), as
image files store them; ``uv`` follows USD's ``st`` convention (v up).
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import ShapeError

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_SKIN_TONE", "skin_texture", "eye_texture", "eye_uv_layout", "rasterize_uv", "normalised_uv"]

#: A medium skin tone, sRGB (the texture derived from the photo replaces it later).
DEFAULT_SKIN_TONE = (0.80, 0.62, 0.53)


def _value_noise(size: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """Smooth (bicubic-eased) value noise ``(size, size)`` in [-1, 1], tileable."""
    grid = rng.uniform(-1.0, 1.0, (cells, cells))
    x = np.arange(size) * cells / size
    i0 = np.floor(x).astype(int)
    t = x - i0
    t = t * t * (3 - 2 * t)
    i1 = (i0 + 1) % cells
    rows = grid[i0][:, i0] * (1 - t)[None] + grid[i0][:, i1] * t[None]
    rows1 = grid[i1][:, i0] * (1 - t)[None] + grid[i1][:, i1] * t[None]
    return rows * (1 - t)[:, None] + rows1 * t[:, None]


def skin_texture(size: int = 1024, *, tone=DEFAULT_SKIN_TONE, seed: int = 0) -> np.ndarray:
    """A uniform skin tone with a subtle mottling (a few % of luminance and redness)."""
    rng = np.random.default_rng(seed)
    lum = sum(a * _value_noise(size, c, rng) for a, c in ((0.025, 16), (0.015, 64), (0.01, 256)))
    red = 0.02 * _value_noise(size, 24, rng)
    img = np.empty((size, size, 3), dtype=np.float32)
    base = np.asarray(tone, dtype=np.float32)
    img[..., 0] = base[0] * (1 + lum + red)
    img[..., 1] = base[1] * (1 + lum - 0.5 * red)
    img[..., 2] = base[2] * (1 + lum - 0.5 * red)
    return np.clip(img, 0.0, 1.0)


def normalised_uv(uv: np.ndarray, face_uv_indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The UVs used by ``face_uv_indices``, renumbered and stretched to fill [0, 1]²."""
    used, inverse = np.unique(face_uv_indices, return_inverse=True)
    sub = uv[used].astype(np.float64)
    lo, hi = sub.min(axis=0), sub.max(axis=0)
    return ((sub - lo) / np.where(hi > lo, hi - lo, 1)).astype(np.float32), \
        inverse.reshape(face_uv_indices.shape).astype(np.int32)


def rasterize_uv(uv: np.ndarray, face_uv_indices: np.ndarray, corner_values: np.ndarray,
                 size: int) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate per-corner values over the faces' UV triangles into an image.

    Args:
        uv: ``(T, 2)`` texture coordinates in [0, 1] (v up).
        face_uv_indices: ``(F, k)`` polygons into ``uv`` (fanned into triangles).
        corner_values: ``(F, k, C)`` a value per face corner (positions, colours, …).
        size: the image is ``size × size``.

    Returns:
        ``image (size, size, C) float64`` and ``mask (size, size) bool`` of covered
        texels; row 0 is v = 1.
    """
    face_uv_indices = np.asarray(face_uv_indices)
    corner_values = np.asarray(corner_values, dtype=np.float64)
    if corner_values.shape[:2] != face_uv_indices.shape:
        raise ShapeError(
            f"corner_values must have shape {face_uv_indices.shape + ('C',)}, got {corner_values.shape}"
        )
    c = corner_values.shape[2]
    image = np.zeros((size, size, c))
    mask = np.zeros((size, size), dtype=bool)
    pix = np.stack([uv[:, 0] * size - 0.5, (1.0 - uv[:, 1]) * size - 0.5], axis=-1)
    k = face_uv_indices.shape[1]
    for f in range(len(face_uv_indices)):
        for t in range(1, k - 1):
            corners = (0, t, t + 1)
            p = pix[face_uv_indices[f, list(corners)]]
            lo = np.floor(p.min(axis=0)).astype(int).clip(0, size - 1)
            hi = np.ceil(p.max(axis=0)).astype(int).clip(0, size - 1)
            xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
            q = np.stack([xs.ravel(), ys.ravel()], axis=-1).astype(np.float64)
            d = (p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[2, 0] - p[0, 0]) * (p[1, 1] - p[0, 1])
            if abs(d) < 1e-12:
                continue
            w1 = ((q[:, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[2, 0] - p[0, 0]) * (q[:, 1] - p[0, 1])) / d
            w2 = ((p[1, 0] - p[0, 0]) * (q[:, 1] - p[0, 1]) - (q[:, 0] - p[0, 0]) * (p[1, 1] - p[0, 1])) / d
            w0 = 1 - w1 - w2
            inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
            if not inside.any():
                continue
            vals = corner_values[f, list(corners)]
            x, y = q[inside, 0].astype(int), q[inside, 1].astype(int)
            image[y, x] = w0[inside, None] * vals[0] + w1[inside, None] * vals[1] + w2[inside, None] * vals[2]
            mask[y, x] = True
    return image, mask


def eye_uv_layout(uv: np.ndarray, face_uv_indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Texture coordinates for the two eye meshes: each eye gets its own half of [0, 1]².

    The first half of the faces (the left eye) maps to u in [0, 0.5], the second
    to [0.5, 1], each stretched from its own UV bounds, so one texture can paint
    each eye where its own front is.
    """
    half = len(face_uv_indices) // 2
    out_uv, out_idx, offset = [], [], 0
    for k, faces in enumerate((face_uv_indices[:half], face_uv_indices[half:])):
        sub, idx = normalised_uv(uv, faces)
        sub = sub * np.array([0.5, 1.0], dtype=np.float32) + np.array([0.5 * k, 0.0], dtype=np.float32)
        out_uv.append(sub)
        out_idx.append(idx + offset)
        offset += len(sub)
    return np.concatenate(out_uv), np.concatenate(out_idx).astype(np.int32)


def eye_texture(points: np.ndarray, faces: np.ndarray, uv: np.ndarray, face_uv_indices: np.ndarray,
                *, size: int = 256, iris=(0.30, 0.20, 0.12)) -> np.ndarray:
    """Sclera, iris and pupil painted by the angle from each eye's forward (+z) pole.

    Positions are rasterised into UV space, so each iris lands where its eye's
    front is, whatever the UV layout (use :func:`eye_uv_layout`). The first half
    of ``points`` and ``faces`` is one eye, the second half the other.
    """
    half_p, half_f = len(points) // 2, len(faces) // 2
    direction = np.empty(faces.shape + (3,))
    for first, stop, p0, p1 in ((0, half_f, 0, half_p), (half_f, len(faces), half_p, len(points))):
        centre = points[p0:p1].mean(axis=0)
        direction[first:stop] = points[faces[first:stop]] - centre
    image, mask = rasterize_uv(uv, face_uv_indices, direction, size)
    unit = image / np.maximum(np.linalg.norm(image, axis=-1, keepdims=True), 1e-12)
    angle = np.arccos(np.clip(unit[..., 2], -1.0, 1.0))
    sclera = np.array([0.90, 0.88, 0.85])
    iris_c = np.asarray(iris)
    t_iris = np.clip((angle - 0.42) / 0.05, 0, 1)[..., None]  # soft limbus
    t_pupil = np.clip((angle - 0.16) / 0.03, 0, 1)[..., None]
    ring = 0.75 + 0.25 * np.clip(angle / 0.42, 0, 1)[..., None]  # darker towards the pupil
    out = iris_c * ring * t_pupil + np.array([0.02, 0.02, 0.02]) * (1 - t_pupil)
    out = out * (1 - t_iris) + sclera * t_iris
    out[~mask] = sclera
    return out.astype(np.float32)
