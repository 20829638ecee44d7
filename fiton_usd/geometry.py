"""Mesh measurements over plain arrays: inside tests, heights and girths (metres), welding."""

from __future__ import annotations

import logging

import numpy as np

from .constants import WELD_TOLERANCE
from .errors import ShapeError

log = logging.getLogger(__name__)

__all__ = ["winding_number", "height", "girth", "weld_by_position"]


def winding_number(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray,
                   *, chunk: int = 64) -> np.ndarray:
    """Generalised winding number of ``points (N, 3)`` w.r.t. a triangle mesh.

    Sum of the signed solid angles of the triangles seen from each point over 4π
    (van Oosterom & Strackee): about 1 inside a closed, outward-oriented mesh, 0
    outside, and still well-behaved where the mesh has small holes (eye sockets,
    mouth), which is why it is used instead of ray parity.

    Returns:
        ``(N,) float64``.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError(f"points must have shape (N, 3), got {points.shape}")
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]  # (F, 3, 3)
    out = np.empty(len(points))
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk]
        r = tri[None] - p[:, None, None]  # (n, F, 3, 3)
        a, b, c = r[:, :, 0], r[:, :, 1], r[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
        denom = (la * lb * lc + np.einsum("nfi,nfi->nf", a, b) * lc
                 + np.einsum("nfi,nfi->nf", b, c) * la + np.einsum("nfi,nfi->nf", c, a) * lb)
        out[start:start + chunk] = 2.0 * np.arctan2(det, denom).sum(axis=1) / (4.0 * np.pi)
    return out


def height(vertices: np.ndarray) -> float:
    """Extent along y (the up axis) of ``vertices (V, 3)``, metres."""
    return float(np.ptp(np.asarray(vertices)[:, 1]))


def girth(vertices: np.ndarray, triangles: np.ndarray, y: float, *, max_abs_x: float = 0.2) -> float:
    """Circumference at height ``y``: perimeter of the convex hull of the mesh's section.

    Only the section within ``|x| <= max_abs_x`` counts, which keeps the arms of an
    A-pose out of a chest, waist or hip measurement (a tape measure also spans
    concavities, hence the convex hull).
    """
    from scipy.spatial import ConvexHull

    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(triangles)]
    d = tri[..., 1] - y
    crossing = (d.min(axis=1) < 0) & (d.max(axis=1) > 0)
    pts = []
    for t, dd in zip(tri[crossing], d[crossing], strict=True):
        for i, j in ((0, 1), (1, 2), (2, 0)):
            if dd[i] * dd[j] < 0:
                s = dd[i] / (dd[i] - dd[j])
                pts.append(t[i] + s * (t[j] - t[i]))
    pts = np.array(pts).reshape(-1, 3)
    pts = pts[np.abs(pts[:, 0]) <= max_abs_x][:, [0, 2]]
    if len(pts) < 3:
        return 0.0
    return float(ConvexHull(pts).area)  # in 2-D, "area" is the perimeter


def self_intersections(points: np.ndarray, triangles: np.ndarray, *, eps: float = 1e-9) -> int:
    """How many (edge, triangle) pairs of ``triangles (F, 3)`` cross, skipping pairs that share a vertex.

    Every edge of every triangle is tested against every other triangle
    (Möller–Trumbore on the segment), so this is O(F²): meant for bands of a
    few thousand triangles, such as a stitched seam.
    """
    p = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles)
    v0, v1, v2 = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    e1, e2 = v1 - v0, v2 - v0
    edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    hits = 0
    for start in range(0, len(edges), 256):
        ed = edges[start:start + 256]
        o, d = p[ed[:, 0]][:, None], (p[ed[:, 1]] - p[ed[:, 0]])[:, None]  # (E, 1, 3)
        h = np.cross(d, e2[None])
        a = np.einsum("etk,etk->et", np.broadcast_to(e1[None], h.shape), h)
        ok = np.abs(a) > eps
        f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        s = o - v0[None]
        u = f * np.einsum("etk,etk->et", s, h)
        q = np.cross(s, e1[None])
        v = f * np.einsum("etk,etk->et", np.broadcast_to(d, q.shape), q)
        t = f * np.einsum("etk,etk->et", np.broadcast_to(e2[None], q.shape), q)
        crossing = ok & (u > eps) & (v > eps) & (u + v < 1 - eps) & (t > eps) & (t < 1 - eps)
        shares = (tris[None, :, :, None] == ed[:, None, None, :]).any(axis=(2, 3))
        hits += int((crossing & ~shares).sum())
    return hits


def weld_by_position(vertices: np.ndarray, faces: np.ndarray, *,
                     tolerance: float = WELD_TOLERANCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tolerance``: one vertex per position, whatever the file split.

    OBJ readers split a vertex wherever its texture coordinate or normal differs
    (a UV seam), PLY readers do not; topology figures need the welded mesh.
    Closeness is transitive (a chain of close vertices is one vertex); each
    welded vertex keeps the position of its first copy, in first-copy order, so
    a mesh without copies comes back unchanged.

    Args:
        vertices: ``(V, 3)`` positions; faces: ``(F, k)`` vertex indices.
        tolerance: distance under which two vertices are one (file units).

    Returns:
        ``welded (W, 3)``, ``faces (F, k)`` over the welded vertices (a face whose
        corners merged keeps its repeated index), and ``index_of (V,)``: the welded
        vertex of each input vertex (for averaging colours or other attributes).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ShapeError(f"vertices must have shape (V, 3), got {vertices.shape}")
    n = len(vertices)
    pairs = cKDTree(vertices).query_pairs(r=float(tolerance), output_type="ndarray")
    if not len(pairs):
        return vertices, faces, np.arange(n)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    # number the groups by their first vertex, so the order follows the input
    _, first, group = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    index_of = rank[group.ravel()]
    return vertices[np.sort(first)], index_of[faces], index_of


def fan_triangulate(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons (USD ``faceVertexCounts``/``faceVertexIndices``) → ``(F, 3) int64``.

    Each polygon's triangles come together, in polygon order.
    """
    counts, indices = np.asarray(counts, dtype=np.int64), np.asarray(indices, dtype=np.int64)
    if not len(counts):
        return np.zeros((0, 3), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris, faces = [], []
    for k in range(1, int(counts.max()) - 1):
        has = np.flatnonzero(counts > k + 1)
        s = starts[has]
        tris.append(np.stack([indices[s], indices[s + k], indices[s + k + 1]], axis=1))
        faces.append(has)
    if not tris:
        return np.zeros((0, 3), dtype=np.int64)
    order = np.argsort(np.concatenate(faces), kind="stable")
    return np.concatenate(tris)[order].astype(np.int64)
