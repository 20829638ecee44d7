"""The face texture: the photo projected into the head's UVs where the face is seen, the rest filled.

Each head triangle is rasterised in UV space with, per corner, the photo pixel
it projects to, how squarely it faces the camera and its 3-D point; texels of
triangles that face the camera and whose point a ray from the camera reaches
unobstructed (Mitsuba ray casting: the nose hides a cheek, a turned head its
far side) take the photo's colour there, feathered by that facing, and
every other texel (the back and top of the head, under the chin) keeps a
skin texture of the face's own dominant skin colour — so no texel is left
untextured, the paper's stated limitation.

The photo's colours carry its lighting, which the renderer would apply a
second time. :func:`delight` divides it out: order-2 spherical-harmonic
shading (the low-frequency light a face receives) is fitted by least squares
to the seen texels' linear luminance over their normals, robustly, so eyes,
brows and lips do not bend it, and each texel's colour is divided by its
shading, normalised so the face keeps its overall tone.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from .texture import rasterize_uv

log = logging.getLogger(__name__)

__all__ = ["project_face_texture", "delight", "VISIBLE_COSINE", "SHADING_RANGE"]

#: Triangles facing the camera less than this (cosine of the view angle) are not taken from the photo.
VISIBLE_COSINE = 0.35
#: Photo pixels this close to the edge of the person mask are not taken.
MASK_MARGIN_PX = 2
#: De-lighting never scales a texel by more than this range (deep shadow keeps some of its shading).
SHADING_RANGE = (0.4, 2.5)
#: Robust refits of the shading: residuals beyond this many robust sigmas are left out.
DELIGHT_REFITS, DELIGHT_CUTOFF_SIGMA = 3, 2.5
_LUMA = np.array([0.2126, 0.7152, 0.0722])


def _sh_basis(normals: np.ndarray) -> np.ndarray:
    """``(N, 3)`` unit normals -> ``(N, 9)`` real spherical harmonics of order 0-2 (unnormalised)."""
    x, y, z = normals[:, 0], normals[:, 1], normals[:, 2]
    return np.stack([np.ones_like(x), x, y, z, x * y, y * z, x * z, x * x - y * y, 3 * z * z - 1], axis=1)


def delight(colours: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Divide the low-frequency shading out of sRGB ``colours (N, 3)`` seen at unit ``normals (N, 3)``.

    Returns the de-lit sRGB colours ``(N, 3)`` and the shading ``(N,)`` divided
    out (median 1, within :data:`SHADING_RANGE`). With fewer than 50 texels the
    colours come back unchanged.
    """
    from ..imageio import linear_to_srgb, srgb_to_linear

    colours = np.asarray(colours, dtype=np.float64)
    if len(colours) < 50:
        return colours, np.ones(len(colours))
    linear = srgb_to_linear(colours).astype(np.float64)
    luma = linear @ _LUMA
    basis = _sh_basis(np.asarray(normals, dtype=np.float64))
    keep = np.ones(len(luma), dtype=bool)
    for _ in range(DELIGHT_REFITS):
        coeffs, *_ = np.linalg.lstsq(basis[keep], luma[keep], rcond=None)
        fitted = basis @ coeffs
        residual = luma - fitted
        sigma = 1.4826 * np.median(np.abs(residual[keep] - np.median(residual[keep]))) + 1e-9
        keep = np.abs(residual) < DELIGHT_CUTOFF_SIGMA * sigma
    reference = np.median(fitted[keep]) if keep.any() else np.median(fitted)
    shading = np.clip(fitted / max(reference, 1e-9), *SHADING_RANGE)
    return np.clip(linear_to_srgb(linear / shading[:, None]), 0.0, 1.0), shading


def _on_person(mask: np.ndarray, xy: np.ndarray, photo_shape: tuple[int, int]) -> np.ndarray:
    """``(N,) bool``: do photo pixels ``xy (N, 2)`` lie on the eroded person ``mask``?"""
    from scipy import ndimage

    m = np.asarray(mask, dtype=bool)
    scale = m.shape[1] / photo_shape[1]
    m = ndimage.binary_erosion(m, iterations=max(1, round(MASK_MARGIN_PX * scale)))
    col = np.clip((xy[:, 0] * scale).astype(int), 0, m.shape[1] - 1)
    row = np.clip((xy[:, 1] * m.shape[0] / photo_shape[0]).astype(int), 0, m.shape[0] - 1)
    return m[row, col]


def _bilinear(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    x = np.clip(xy[:, 0] - 0.5, 0, w - 1)
    y = np.clip(xy[:, 1] - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def project_face_texture(photo: np.ndarray, points_cam: np.ndarray, triangles: np.ndarray, uv: np.ndarray,
                         face_uv: np.ndarray, k: np.ndarray, base: np.ndarray, *,
                         visible: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                         remove_lighting: bool = True, person_mask: np.ndarray | None = None
                         ) -> tuple[np.ndarray, float]:
    """Project ``photo (H, W, 3)`` onto a head seen at ``points_cam (V, 3)`` (OpenCV camera frame).

    Args:
        triangles: ``(F, 3)`` head triangles; ``uv (T, 2)`` and ``face_uv (F, 3)`` their texture coordinates.
        k: ``(3, 3)`` camera intrinsics.
        base: ``(S, S, 3)`` the fill texture (skin of the face's tone), in the same UV layout.
        visible: the ray cast, ``visible(points_cam, triangles, targets (N, 3)) -> (N,) bool``:
            is each target seen from the camera centre past the mesh (the renderer's
            ``fiton_usd.render.visibility.visible_from_camera``; passed in, so this stays array maths).
        remove_lighting: divide the photo's shading out (:func:`delight`).
        person_mask: ``(h, w) bool`` the person in the photo (any resolution); texels whose pixel
            falls off it, eroded by :data:`MASK_MARGIN_PX`, are not taken (the backdrop
            behind the head's outline would darken its rim).

    Returns:
        The texture ``(S, S, 3)`` and the fraction of the head's texels taken from the photo
        (facing the camera and not hidden: ``visible``).
    """
    size = base.shape[0]
    pts = np.asarray(points_cam, dtype=np.float64)
    proj = pts @ np.asarray(k, dtype=np.float64).T
    pix = proj[:, :2] / np.maximum(proj[:, 2:3], 1e-9)
    v = pts[triangles]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    view = -v.mean(axis=1)
    view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-12)
    facing = np.einsum("fi,fi->f", normal, view)
    weight = np.clip((facing - VISIBLE_COSINE) / (1 - VISIBLE_COSINE), 0, 1) ** 0.5
    vertex_normals = np.zeros_like(pts)
    for i in range(3):
        np.add.at(vertex_normals, triangles[:, i], normal)
    corner = np.concatenate([pix[triangles], np.repeat(weight[:, None, None], 3, axis=1), v,
                             vertex_normals[triangles]], axis=-1)
    image, mask = rasterize_uv(uv, face_uv, corner, size)
    texels = mask & (image[..., 2] > 0)
    if texels.any():
        seen = np.asarray(visible(pts, triangles, image[texels][:, 3:6]), dtype=bool)
        if person_mask is not None:
            seen &= _on_person(person_mask, image[texels][:, :2], photo.shape[:2])
        texels[texels] = seen
    out = base.astype(np.float32).copy()
    if texels.any():
        colours = _bilinear(np.asarray(photo, dtype=np.float32), image[texels][:, :2])
        if remove_lighting:
            n = image[texels][:, 6:9]
            colours, shading = delight(colours, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12))
            log.debug("face shading divided out: %.2f-%.2f (5th-95th percentile)", *np.percentile(shading, [5, 95]))
        w = image[texels][:, 2:3]
        out[texels] = w * colours + (1 - w) * out[texels]
    return out, float(texels.sum() / max(mask.sum(), 1))


def photo_head_texture(head, identity: np.ndarray, expression: np.ndarray, world_rotation: np.ndarray,
                       head_position: np.ndarray, head_rest_joint: np.ndarray, camera: dict,
                       photo: np.ndarray, *, visible: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                       size: int = 1024, seed: int = 0,
                       person_mask: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """The head's texture from the photo, for a head placed as the face fit found it.

    The head (``identity``, ``expression``) is carried rigidly by the head joint
    (``world = world_rotation (x − head_rest_joint) + head_position``) and seen
    through ``camera`` (OpenCV ``K``, ``R``, ``t``). The fill's skin tone is the
    dominant skin colour of the photo over the squarely seen face. ``person_mask``
    (the detector's, any resolution) keeps the backdrop out of the head's rim; ``visible`` is
    the ray cast :func:`project_face_texture` takes.

    Returns:
        ``(size, size, 3)`` sRGB texture and figures (tone, photo coverage).
    """
    from ..models._topology import quads_to_triangles
    from .colour import dominant_skin_colour
    from .texture import skin_texture

    out = head.forward(shape=identity, expression=expression, dtype=np.float64)
    pts = out.vertices
    world = (pts - head_rest_joint) @ np.asarray(world_rotation).T + head_position
    r, t = np.asarray(camera["R"], dtype=np.float64), np.asarray(camera["t"], dtype=np.float64)
    cam = world @ r.T + t
    k = np.asarray(camera["K"], dtype=np.float64)
    tris = head.faces
    face_uv = quads_to_triangles(head.face_uv_indices) if head.face_uv_indices.shape[1] == 4 else head.face_uv_indices
    # the face's skin tone: photo colours under the vertices that face the camera squarely
    normals = np.zeros_like(cam)
    v = cam[tris]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    for i in range(3):
        np.add.at(normals, tris[:, i], n)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    facing = np.einsum("vi,vi->v", normals, -cam / np.linalg.norm(cam, axis=1, keepdims=True))
    proj = cam @ k.T
    pix = proj[:, :2] / proj[:, 2:3]
    h, w = photo.shape[:2]
    seen = (facing > 0.6) & (pix[:, 0] >= 0) & (pix[:, 0] < w) & (pix[:, 1] >= 0) & (pix[:, 1] < h)
    tone = dominant_skin_colour(_bilinear(np.asarray(photo, np.float32), pix[seen])) if seen.sum() >= 50 else None
    from .texture import DEFAULT_SKIN_TONE

    tone = tuple(float(c) for c in (tone if tone is not None else DEFAULT_SKIN_TONE))
    base = skin_texture(size, tone=tone, seed=seed)
    texture, coverage = project_face_texture(photo, cam, tris, head.uv, face_uv, k, base, visible=visible,
                                             person_mask=person_mask)
    return texture, {"skinTone": list(tone), "photo_coverage": coverage}
