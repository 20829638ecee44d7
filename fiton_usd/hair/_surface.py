"""Points bound to a body surface: a triangle's three vertex ids, barycentric coordinates, a framed offset.

A binding names the body's vertices directly (not a triangle number), so it does
not depend on how a model splits its quads, and any body shape of the same
topology carries it: the anchor is the barycentric point of the three vertices,
the offset is expressed in the triangle's frame (first edge, in-plane
perpendicular, face normal) and turns and stretches with it.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["triangle_frames", "bind_points", "carry_points", "barycentric_points", "signed_distance",
           "check_skin"]


def triangle_frames(corners: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` orthonormal frames of triangles ``corners (N, 3, 3)``.

    Rows: first edge, in-plane perpendicular, face normal.
    """
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    e1 = b - a
    n = np.cross(e1, c - a)
    e1 = e1 / np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-12)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    e2 = np.cross(n, e1)
    return np.stack([e1, e2, n], axis=1)


def barycentric_points(vertices: np.ndarray, vertex_ids: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
    """``(N, 3) float64`` points ``Σ barycentric[:, k] · vertices[vertex_ids[:, k]]`` (exactly on the surface)."""
    corners = np.asarray(vertices, dtype=np.float64)[vertex_ids]
    return np.einsum("nk,nkd->nd", np.asarray(barycentric, dtype=np.float64), corners)


def bind_points(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bind ``points (N, 3)`` metres to their closest points on the mesh ``vertices (V, 3)``, ``triangles (F, 3)``.

    Returns:
        ``vertex_ids (N, 3) int32``, ``barycentric (N, 3) float64``, ``offset (N, 3) float64``
        metres in the triangle's frame (:func:`triangle_frames`); the third component is the
        height along the face normal (negative inside).
    """
    from ..garments.skinning import closest_points

    points = np.asarray(points, dtype=np.float64)
    vertices = np.asarray(vertices, dtype=np.float64)
    tri, bary, _, closest = closest_points(points, vertices, triangles)
    ids = np.asarray(triangles, dtype=np.int64)[tri]
    frames = triangle_frames(vertices[ids])
    offset = np.einsum("nij,nj->ni", frames, points - closest)
    return ids.astype(np.int32), bary, offset


def carry_points(vertices: np.ndarray, vertex_ids: np.ndarray, barycentric: np.ndarray,
                 offset: np.ndarray) -> np.ndarray:
    """Bound points on a body ``vertices (V, 3)`` metres of the binding's topology: ``(N, 3) float64``."""
    vertices = np.asarray(vertices, dtype=np.float64)
    corners = vertices[vertex_ids]
    anchor = np.einsum("nk,nkd->nd", np.asarray(barycentric, dtype=np.float64), corners)
    frames = triangle_frames(corners)
    return anchor + np.einsum("nij,ni->nj", frames, np.asarray(offset, dtype=np.float64))


def signed_distance(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, *,
                    within: float = np.inf) -> np.ndarray:
    """``(N,) float64`` metres from ``points (N, 3)`` to the mesh, negative inside; ``inf`` beyond ``within``.

    The closest points are exact (:func:`fiton_usd.garments.skinning.closest_points`); the side comes
    from the barycentric vertex normal there.
    """
    from ..garments.collision import _vertex_normals
    from ..garments.skinning import closest_points

    points = np.asarray(points, dtype=np.float64)
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    tri, bary, dist, closest = closest_points(points, vertices, triangles, max_distance=within)
    out = np.full(len(points), np.inf)
    hit = tri >= 0
    normal = np.einsum("nk,nkd->nd", bary[hit], _vertex_normals(vertices, triangles)[triangles[tri[hit]]])
    side = np.einsum("nd,nd->n", points[hit] - closest[hit], normal)
    out[hit] = np.where(side < 0, -dist[hit], dist[hit])
    return out


def check_skin(vertices: np.ndarray, joint_indices: np.ndarray, joint_weights: np.ndarray):
    """The skin's ``(V, 3) float64`` points and ``(V, K)`` weights as arrays, or :class:`ShapeError`."""
    from ..errors import ShapeError

    vertices = np.asarray(vertices, dtype=np.float64)
    ji, jw = np.asarray(joint_indices), np.asarray(joint_weights, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or ji.shape != jw.shape or len(ji) != len(vertices):
        raise ShapeError(f"skin points {vertices.shape}, joint indices {ji.shape} and weights {jw.shape} must be "
                         "(V, 3), (V, K), (V, K)")
    return vertices, ji, jw
