"""Neck cut and stitching: one watertight-at-the-neck mesh from a body and a placed head.

Pure functions over arrays (metres). :func:`stitch` keeps the body below its
neck loop and the head above its own, then joins the two loops: welded when
they coincide vertex for vertex (a head cut from the same topology, aligned),
else bridged by a triangle strip zipped along both loops. A band of rings on
either side is then faired (uniform Laplacian), the face above it untouched.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..models._topology import boundary_loops, faces_on_side_of_loop, quads_to_triangles

log = logging.getLogger(__name__)

__all__ = ["StitchResult", "cut_below", "bridge", "stitch", "vertex_rings"]

#: Loops of one vertex count closer than this everywhere (metres) are welded:
#: the head's loop snaps onto the body's. Farther, or of other counts: bridged.
WELD_GAP = 0.02


@dataclass
class StitchResult:
    """The stitched mesh and where each of its parts came from.

    Attributes:
        points: ``(V, 3)`` metres; triangles: ``(F, 3)``.
        body_vertex: ``(V,)`` body vertex id of each vertex, or -1.
        head_vertex: ``(V,)`` head vertex id of each vertex, or -1 (welded
            vertices carry both ids).
        bridge_faces: ``(B,)`` indices of the bridge triangles (empty when welded).
        face_source: ``(F,)`` 0 body, 1 head, 2 bridge.
        band: vertex ids that were faired.
        welded: whether the loops were welded.
    """

    points: np.ndarray
    triangles: np.ndarray
    body_vertex: np.ndarray
    head_vertex: np.ndarray
    bridge_faces: np.ndarray
    face_source: np.ndarray
    band: np.ndarray
    welded: bool


def cut_below(faces: np.ndarray, loop: np.ndarray, seed_vertex: int) -> np.ndarray:
    """``(F,) bool``: the faces on ``seed_vertex``'s side of the closed vertex ``loop``."""
    mask = faces_on_side_of_loop(faces, loop, seed_vertex)
    if mask.all():
        # fine if the loop is already the mesh's boundary (a body cut by a plane)
        loop_set = set(np.asarray(loop).tolist())
        if not any(set(b.tolist()) == loop_set for b in boundary_loops(faces)):
            raise InputError("the neck loop does not separate the mesh (it is not a closed cut)")
    return mask


def bridge(loop_a: np.ndarray, loop_b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Triangles ``(n + m, 3)`` zipping two closed loops of vertex ids.

    Both loops run the same way round (see ``align.order_loop``) and start at
    corresponding vertices. At each step the zipper advances along the loop whose
    next diagonal is shorter, so no triangle is twisted; the strip's winding is
    chosen so its normals point away from the loops' axis, like the skin's.
    """
    n, m = len(loop_a), len(loop_b)
    i = j = 0
    tris = []
    while i < n or j < m:
        a0, a1 = loop_a[i % n], loop_a[(i + 1) % n]
        b0, b1 = loop_b[j % m], loop_b[(j + 1) % m]
        advance_a = j >= m or (i < n and np.linalg.norm(points[a1] - points[b0])
                               <= np.linalg.norm(points[b1] - points[a0]))
        if advance_a:
            tris.append((a0, a1, b0))
            i += 1
        else:
            tris.append((a0, b1, b0))
            j += 1
    tris = np.array(tris, dtype=np.int64)
    centre = points[np.concatenate([loop_a, loop_b])].mean(axis=0)
    v = points[tris]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    outward = v.mean(axis=1) - centre
    outward[:, 1] = 0.0  # the neck is roughly vertical: outward is horizontal
    if (np.einsum("ij,ij->i", normal, outward) < 0).mean() > 0.5:
        tris = tris[:, [0, 2, 1]]
    return tris


def vertex_rings(triangles: np.ndarray, seeds: np.ndarray, rings: int, num_vertices: int) -> list[np.ndarray]:
    """Vertex sets at edge distance 1..``rings`` from ``seeds`` (ring 0 is ``seeds``)."""
    import scipy.sparse as sp

    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(num_vertices, num_vertices)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.int8)
    seen = np.zeros(num_vertices, dtype=bool)
    seen[seeds] = True
    frontier = np.zeros(num_vertices, dtype=bool)
    frontier[seeds] = True
    out = [np.flatnonzero(frontier)]
    for _ in range(rings):
        nxt = (adj @ frontier.astype(np.int8)) > 0
        nxt &= ~seen
        seen |= nxt
        frontier = nxt
        out.append(np.flatnonzero(nxt))
    return out


def _fair(points: np.ndarray, triangles: np.ndarray, band: np.ndarray, iterations: int) -> np.ndarray:
    """Uniform Laplacian smoothing of the ``band`` vertices only (others fixed)."""
    import scipy.sparse as sp

    n = len(points)
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.float64)
    degree = np.asarray(adj.sum(axis=1)).ravel()
    out = points.copy()
    for _ in range(iterations):
        mean = (adj @ out) / np.maximum(degree, 1)[:, None]
        out[band] = 0.5 * out[band] + 0.5 * mean[band]
    return out


def stitch(body_points: np.ndarray, body_faces: np.ndarray, body_loop: np.ndarray, body_seed: int,
           head_points: np.ndarray, head_faces: np.ndarray, head_loop: np.ndarray, *,
           band_rings: int = 2, fair_iterations: int = 8) -> StitchResult:
    """Join a body below its neck loop with a (placed) head above its boundary loop.

    Args:
        body_points: ``(Vb, 3)``; body_faces: ``(Fb, k)`` polygons; body_loop: the
            body's ordered neck loop; body_seed: a body vertex below it (a foot).
        head_points: ``(Vh, 3)`` already aligned; head_faces: ``(Fh, k)``;
            head_loop: the head's ordered boundary loop (its only boundary).
        band_rings: rings on each side of the seam that are faired.

    Raises:
        InputError: the head has not exactly one boundary loop, or ``head_loop``
            is not it.
    """
    loops = boundary_loops(head_faces)
    if not any(set(lp.tolist()) == set(np.asarray(head_loop).tolist()) for lp in loops):
        raise InputError(f"head_loop is none of the head's {len(loops)} boundary loops")
    body_tris = quads_to_triangles(body_faces) if body_faces.shape[1] == 4 else body_faces
    head_tris = quads_to_triangles(head_faces) if head_faces.shape[1] == 4 else head_faces
    keep = cut_below(body_tris, body_loop, body_seed)
    body_tris = body_tris[keep]
    used_body = np.unique(body_tris)
    nb = len(used_body)
    body_index = np.full(len(body_points), -1)
    body_index[used_body] = np.arange(nb)
    head_points = np.asarray(head_points, dtype=np.float64).copy()
    gap = (np.linalg.norm(body_points[body_loop] - head_points[head_loop], axis=1).max()
           if len(body_loop) == len(head_loop) else np.inf)
    welded = bool(gap < WELD_GAP)
    if welded:
        # same ring topology: the head's loop takes the body's positions and the offset
        # fades out over the head's first rings, so the neck stays smooth
        delta = body_points[body_loop] - head_points[head_loop]
        rings = vertex_rings(head_tris, np.asarray(head_loop), band_rings + 1, len(head_points))
        for k, ring in enumerate(rings[1:], start=1):
            if len(ring):
                nearest = np.argmin(np.linalg.norm(head_points[ring][:, None] - head_points[head_loop][None],
                                                   axis=2), axis=1)
                head_points[ring] += (1.0 - k / (band_rings + 2)) * delta[nearest]
        keep_head = np.setdiff1d(np.arange(len(head_points)), head_loop)
    else:
        keep_head = np.arange(len(head_points))
    head_index = np.full(len(head_points), -1)
    head_index[keep_head] = nb + np.arange(len(keep_head))
    if welded:
        head_index[head_loop] = body_index[body_loop]
    points = np.vstack([body_points[used_body], head_points[keep_head]]).astype(np.float64)
    tris = [body_index[body_tris], head_index[head_tris]]
    source = [np.zeros(len(body_tris), dtype=np.int8), np.ones(len(head_tris), dtype=np.int8)]
    bridge_faces = np.zeros(0, dtype=np.int64)
    if not welded:
        strip = bridge(body_index[body_loop], head_index[head_loop], points)
        start = sum(len(t) for t in tris)
        bridge_faces = np.arange(start, start + len(strip))
        tris.append(strip)
        source.append(np.full(len(strip), 2, dtype=np.int8))
    triangles = np.concatenate(tris).astype(np.int64)
    body_vertex = np.full(len(points), -1)
    body_vertex[:nb] = used_body
    head_vertex = np.full(len(points), -1)
    head_vertex[head_index] = np.arange(len(head_points))
    seam = np.unique(np.concatenate([body_index[body_loop], head_index[head_loop]]))
    band = np.concatenate(vertex_rings(triangles, seam, band_rings, len(points)))
    # a bridged seam is faired; a welded one already continues the surface
    faired = points if welded or not fair_iterations else _fair(points, triangles, band, fair_iterations)
    return StitchResult(faired, triangles, body_vertex, head_vertex, bridge_faces,
                        np.concatenate(source), band, welded)
