"""Strands grown on the body's own head, carried onto the head an avatar really has (a stitched head).

The catalogue's bindings are of the open body's topology, so :func:`~fiton_usd.hair.strands.grow_strands`
grows a style on the body's own scalp. A personalised head stitched on in its place
(``--head open-head``) has its own surface: measured on the demo's Kai (open-head, identity
1,-0.5,0.5), its scalp lies 0.8 mm (median) to 2 mm (worst) outside the body's, so hair grown
on the body's scalp lies *inside* the stitched head and the avatar renders bald.

:func:`carry_onto_surface` moves each strand rigidly by its root's offset to the closest point of the
new surface, where the root is re-bound (exactly on a triangle whose corners share their skin
weights, else on its nearest corner: :data:`~fiton_usd.hair.constants.ROOT_WEIGHT_SPREAD`), every
point takes the new root's skin weights, and the points after the root are pushed out of the new
surface to :data:`~fiton_usd.hair.constants.HAIR_CLEARANCE_M`. The offsets vary smoothly over the
scalp (they are a millimetre or two), so the style keeps its shape.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ShapeError
from . import constants as C
from ._surface import check_skin
from ._types import HairStrands

#: Roots are looked for on the skin within this of the body's scalp's box (the stitched scalp lies
#: 0.8-2 mm from the body's, see the module docstring).
ROOT_SEARCH_M = 0.03

__all__ = ["carry_onto_surface", "root_offsets", "grow_for_avatar", "skin_triangles"]


def _root_rows(strands: HairStrands, repeats: int) -> tuple[np.ndarray, np.ndarray]:
    """Each strand's first point index ``(S,)`` and a mask ``(N,)`` of its root points (repeated roots)."""
    starts = np.concatenate([[0], np.cumsum(strands.counts)[:-1]]).astype(np.int64)
    is_root = np.zeros(len(strands.points), bool)
    for r in range(repeats):
        is_root[starts + r] = True
    return starts, is_root


def _dense_weights(joint_indices: np.ndarray, joint_weights: np.ndarray, num_joints: int) -> np.ndarray:
    dense = np.zeros((len(joint_indices), num_joints))
    np.add.at(dense, (np.arange(len(joint_indices))[:, None], joint_indices), joint_weights)
    return dense


def root_offsets(strands: HairStrands, points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """``(S,) float64`` metres: each strand root's distance to the surface ``points (V, 3)``, ``triangles (F, 3)``."""
    from ..garments.skinning import closest_points

    return closest_points(np.asarray(strands.roots, dtype=np.float64), np.asarray(points, dtype=np.float64),
                          np.asarray(triangles))[2]


def carry_onto_surface(strands: HairStrands, points: np.ndarray, triangles: np.ndarray,
                       joint_indices: np.ndarray, joint_weights: np.ndarray, *,
                       clearance: float | None = None) -> HairStrands:
    """``strands`` moved onto the skin ``points (V, 3)`` metres, ``triangles (F, 3)`` (see the module docstring).

    Args:
        strands: grown on the body's own head (:func:`~fiton_usd.hair.strands.grow_strands`).
        points, triangles: the avatar's skin in the rest pose (the stitched mesh, quads split).
        joint_indices, joint_weights: ``(V, K)`` the skin's weights; their joint indices are the
            strands' (the body's joints first, as in every fiton avatar).
        clearance: metres the points after the root keep from the skin (default: hair's
            :data:`~fiton_usd.hair.constants.HAIR_CLEARANCE_M`, brows' and lashes' 0.3 mm).

    Returns:
        New :class:`HairStrands`: the same strands, roots exactly on the new surface, every point
        skinned with its root's new weights.

    Raises:
        ShapeError: skin arrays of mismatched shapes.
    """
    from ..garments.skinning import closest_points
    from .strands import ROOT_REPEATS, _collider, _push_out, _push_out_exact, _vertex_normals

    vertices, ji, jw = check_skin(points, joint_indices, joint_weights)
    tris = np.asarray(triangles, dtype=np.int64)
    if clearance is None:
        clearance = C.HAIR_CLEARANCE_M if strands.style.kind == "hair" else 0.3e-3
    repeats = ROOT_REPEATS if strands.basis == "bspline" else 1
    starts, is_root = _root_rows(strands, repeats)
    old_roots = np.asarray(strands.points, dtype=np.float64)[starts]
    # the skin near the roots (a personalised scalp lies millimetres from the body's): a small search tree
    corners = vertices[tris]
    lo, hi = old_roots.min(axis=0) - ROOT_SEARCH_M, old_roots.max(axis=0) + ROOT_SEARCH_M
    near = np.flatnonzero(((corners.max(axis=1) >= lo) & (corners.min(axis=1) <= hi)).all(axis=1))
    tri, bary, _, _ = closest_points(old_roots, vertices, tris[near])
    tri = near[tri]
    corners = tris[tri]
    num_joints = int(max(ji.max(), strands.joint_indices.max())) + 1
    corner_w = _dense_weights(ji[corners.ravel()], jw[corners.ravel()], num_joints).reshape(len(tri), 3, -1)
    # a root skins onto the skinned surface exactly only where its triangle's corners share their weights
    shared = np.abs(corner_w - corner_w[:, :1]).max(axis=(1, 2)) <= C.ROOT_WEIGHT_SPREAD
    bary = np.where(shared[:, None], bary, np.eye(3)[np.argmax(bary, axis=1)])
    new_roots = np.einsum("sk,skd->sd", bary, vertices[corners])
    root_w = np.einsum("sk,skj->sj", bary, corner_w)
    # every point of a strand moves with its root, then leaves the new skin
    strand_of = np.repeat(np.arange(strands.num_strands), strands.counts)
    moved = np.asarray(strands.points, dtype=np.float64) + (new_roots - old_roots)[strand_of]
    free = moved[~is_root]
    normals = _vertex_normals(vertices, tris)
    free = _push_out(free, _collider(vertices, tris, free.min(axis=0), free.max(axis=0)), clearance)
    moved[~is_root] = _push_out_exact(free, vertices, tris, normals, clearance)
    moved[is_root] = new_roots[strand_of[is_root]]
    # weights: the root's, on every point (as grown), all of them (a dropped joint would move the root)
    k = max(1, int((root_w > 1e-7).sum(axis=1).max()))
    order = np.argsort(-root_w, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(root_w, order, axis=1)
    w[w < 1e-7] = 0.0
    w /= w.sum(axis=1, keepdims=True)
    order = np.where(w > 0, order, 0)
    return replace(strands, points=moved.astype(np.float32),
                   joint_indices=order[strand_of].astype(np.int32), joint_weights=w[strand_of].astype(np.float32))


def skin_triangles(faces: np.ndarray) -> np.ndarray:
    """``(F', 3)`` triangles of a mesh part's polygons ``faces (F, 3 or 4)`` (quads split along 0-2)."""
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] not in (3, 4):
        raise ShapeError(f"faces must be (F, 3) triangles or (F, 4) quads, got {faces.shape}")
    return faces if faces.shape[1] == 3 else np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])


def grow_for_avatar(style, model, shape, avatar, **grow) -> HairStrands:
    """A style grown (``grow``: :func:`~fiton_usd.hair.strands.grow_strands`'s keywords) on the avatar's own head.

    An avatar with its body's head gets the strands as grown; one with a stitched head
    (``avatar.head`` set) gets them carried onto its skin, ``avatar.parts[0]``
    (:func:`carry_onto_surface`). The strands are settled through the avatar's clips
    (:func:`~fiton_usd.hair.settle.settle_for_avatar`: add the clips first). Head hair gets a
    scalp cap on that skin (:func:`~fiton_usd.hair.cap.scalp_cap`).
    """
    from .cap import scalp_cap
    from .settle import settle_for_avatar
    from .strands import grow_strands

    stitched = getattr(avatar, "head", None) is not None
    strands = grow_strands(style, model, shape, clear_of_body=not stitched, **grow)
    skin = avatar.parts[0]
    triangles = skin_triangles(skin.faces)
    if stitched:
        strands = carry_onto_surface(strands, skin.points, triangles, skin.joint_indices, skin.joint_weights)
    # through every clip the avatar has so far: weights from where a strand lies, kept out of the skin
    strands = settle_for_avatar(strands, avatar)[0]
    if strands.style.kind == "hair":
        strands.cap = scalp_cap(strands.roots, skin.points, triangles, skin.joint_indices, skin.joint_weights)
    return strands
