"""The face texture: the photo projected into the head's UVs where the face is seen, the rest filled.

Each head triangle is rasterised in UV space with, per corner, the photo pixel
it projects to, how squarely it faces the camera and its 3-D point; texels of
triangles that face the camera and whose point a ray from the camera reaches
unobstructed (Mitsuba ray casting: the nose hides a cheek, a turned head its
far side) take the photo's colour there, feathered by that facing, and
every other texel (the back and top of the head, under the chin) keeps a
skin texture of the face's own dominant skin colour — so no texel is left
untextured, the paper's stated limitation.
"""

from __future__ import annotations

import logging

import numpy as np

from .texture import rasterize_uv

log = logging.getLogger(__name__)

__all__ = ["project_face_texture", "VISIBLE_COSINE"]

#: Triangles facing the camera less than this (cosine of the view angle) are not taken from the photo.
VISIBLE_COSINE = 0.35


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
                         face_uv: np.ndarray, k: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, float]:
    """Project ``photo (H, W, 3)`` onto a head seen at ``points_cam (V, 3)`` (OpenCV camera frame).

    Args:
        triangles: ``(F, 3)`` head triangles; ``uv (T, 2)`` and ``face_uv (F, 3)`` their texture coordinates.
        k: ``(3, 3)`` camera intrinsics.
        base: ``(S, S, 3)`` the fill texture (skin of the face's tone), in the same UV layout.

    Returns:
        The texture ``(S, S, 3)`` and the fraction of the head's texels taken from the photo
        (facing the camera and not hidden: ``fiton_usd.render.visibility.visible_from_camera``).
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
    corner = np.concatenate([pix[triangles], np.repeat(weight[:, None, None], 3, axis=1), v], axis=-1)
    image, mask = rasterize_uv(uv, face_uv, corner, size)
    texels = mask & (image[..., 2] > 0)
    if texels.any():
        from ..render.visibility import visible_from_camera

        seen = visible_from_camera(pts, triangles, image[texels][:, 3:6])
        texels[texels] = seen
    out = base.astype(np.float32).copy()
    if texels.any():
        colours = _bilinear(np.asarray(photo, dtype=np.float32), image[texels][:, :2])
        w = image[texels][:, 2:3]
        out[texels] = w * colours + (1 - w) * out[texels]
    return out, float(texels.sum() / max(mask.sum(), 1))


def photo_head_texture(head, identity: np.ndarray, expression: np.ndarray, world_rotation: np.ndarray,
                       head_position: np.ndarray, head_rest_joint: np.ndarray, camera: dict,
                       photo: np.ndarray, *, size: int = 1024, seed: int = 0) -> tuple[np.ndarray, dict]:
    """The head's texture from the photo, for a head placed as the face fit found it.

    The head (``identity``, ``expression``) is carried rigidly by the head joint
    (``world = world_rotation (x − head_rest_joint) + head_position``) and seen
    through ``camera`` (OpenCV ``K``, ``R``, ``t``). The fill's skin tone is the
    dominant skin colour of the photo over the squarely seen face.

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
    texture, coverage = project_face_texture(photo, cam, tris, head.uv, face_uv, k, base)
    return texture, {"skinTone": list(tone), "photo_coverage": coverage}
