"""Pattern → triangle mesh: sample the panel outlines, triangulate each panel, pair the seam vertices; weld.

Conventions of the :class:`~fiton_usd.garments.ClothMesh` made here:

* ``points`` are the flat panel coordinates ``(x, y, 0)`` in metres (every panel around its
  own origin, so panels overlap until :func:`fiton_usd.garments.placement.place` moves them);
* ``triangles`` are counter-clockwise in panel 2-D, which is counter-clockwise seen from
  outside the body once placed (panel ``+z`` is the outward normal);
* ``rest_xy`` ``(F, 3, 2)`` metres: the panel 2-D position of each triangle corner;
* ``seams`` ``(S, 2)``: vertex ``k`` of stitch edge ``a`` with vertex ``k`` of edge ``b``
  (``n - k`` when the stitch is reversed); both edges get the same number of samples.
  Pairs that repeat a join already made (a corner where three or four seams meet) are left
  out, so the seams form a forest and welding removes exactly ``len(seams)`` vertices.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import InputError
from ._types import ClothMesh
from .pattern import Panel, Pattern, edge_length, edge_polyline

log = logging.getLogger(__name__)

__all__ = [
    "INTERIOR_CLEARANCE", "mesh_pattern", "weld", "edge_samples", "edge_lengths_match", "edge_vertex_ids", "panel_mesh",
]

#: Interior lattice points closer than this many mesh resolutions to the outline are dropped,
#: so Delaunay keeps every outline segment and no sliver forms along it.
INTERIOR_CLEARANCE = 0.55

#: Triangles with less area than this fraction of an equilateral triangle of side h are degenerate.
DEGENERATE_AREA_FRACTION = 1e-6


def edge_samples(panel: Panel, i: int, n: int) -> np.ndarray:
    """``(n + 1, 2) float64`` cm: ``n + 1`` points at equal arc length along edge ``i``, ends included."""
    dense = edge_polyline(panel, i, max(64, 8 * n))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, dense[:, 0]), np.interp(t, s, dense[:, 1])], axis=1)


def _segment_counts(pattern: Pattern, h: float) -> dict[tuple[str, int], int]:
    """Samples (segments) per edge: ``ceil(length / h)``, the larger of both for sewn edges."""
    counts = {(p.name, i): max(1, int(np.ceil(edge_length(p, i) / h - 1e-9)))
              for p in pattern.panels for i in range(len(p.edges))}
    for s in pattern.stitches:
        counts[s.a] = counts[s.b] = max(counts[s.a], counts[s.b])
    return counts


def _inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """``(N,) bool``: even-odd point-in-polygon of ``points (N, 2)`` against the closed ``polygon (M, 2)``."""
    x, y = points[:, 0:1], points[:, 1:2]
    a, b = polygon[None], np.roll(polygon, -1, axis=0)[None]
    straddles = (a[..., 1] > y) != (b[..., 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[..., 0] + (y - a[..., 1]) * (b[..., 0] - a[..., 0]) / (b[..., 1] - a[..., 1])
    return (straddles & (x < xc)).sum(axis=1) % 2 == 1


def _distance_to_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """``(N,)`` distance of each point to the closed polyline ``polygon (M, 2)``."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    ap = points[:, None] - a[None]
    t = np.clip(np.einsum("nmk,mk->nm", ap, ab) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
    d = ap - t[..., None] * ab[None]
    return np.sqrt((d * d).sum(-1)).min(axis=1)


def panel_mesh(boundary: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a simple counter-clockwise polygon whose outline is sampled every ~``h``.

    Args:
        boundary: ``(B, 2) float64`` outline samples, counter-clockwise, not repeated at the end.
        h: target edge length, same unit.

    Returns:
        ``points (B + I, 2)`` (the boundary first, unchanged, then interior lattice points) and
        ``triangles (T, 3) int64`` counter-clockwise.
    """
    from scipy.spatial import Delaunay

    # an equilateral lattice of spacing h over the bounding box, kept inside and clear of the outline
    lo, hi = boundary.min(0), boundary.max(0)
    dy = h * np.sqrt(3.0) / 2.0
    rows = np.arange(lo[1] + dy / 2, hi[1], dy)
    lattice = []
    for k, y in enumerate(rows):
        xs = np.arange(lo[0] + (0.5 + 0.5 * (k % 2)) * h, hi[0], h)
        lattice.append(np.stack([xs, np.full_like(xs, y)], axis=1))
    interior = np.concatenate(lattice) if lattice else np.zeros((0, 2))
    if len(interior):
        interior = interior[_inside(interior, boundary)]
    if len(interior):
        interior = interior[_distance_to_polygon(interior, boundary) >= INTERIOR_CLEARANCE * h]
    points = np.concatenate([boundary, interior])

    # Delaunay of all points; keep the triangles inside the outline
    tri = Delaunay(points).simplices.astype(np.int64)
    corners = points[tri]
    tri = tri[_inside(corners.mean(axis=1), boundary)]
    corners = points[tri]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    tri = np.where((area2 < 0)[:, None], tri[:, [0, 2, 1]], tri)  # counter-clockwise
    tri = tri[np.abs(area2) > DEGENERATE_AREA_FRACTION * np.sqrt(3.0) / 2 * h * h]

    # drop interior points no triangle uses (none in practice), keeping the boundary ids
    used = np.zeros(len(points), dtype=bool)
    used[tri.ravel()] = True
    used[: len(boundary)] = True
    remap = np.cumsum(used) - 1
    return points[used], remap[tri]


def mesh_pattern(pattern: Pattern, *, resolution_cm: float | None = None) -> ClothMesh:
    """Mesh every panel of ``pattern`` flat, and pair the vertices of its stitched edges.

    Args:
        pattern: a validated pattern.
        resolution_cm: target edge length in cm (default ``pattern.resolution_cm``).

    Returns:
        A :class:`ClothMesh` with the conventions of this module's docstring.

    Raises:
        InputError: a non-positive resolution.
    """
    h = pattern.resolution_cm if resolution_cm is None else float(resolution_cm)
    if not h > 0:
        raise InputError(f"resolution_cm must be positive, got {resolution_cm!r}")
    return _mesh(pattern, h)[0]


def edge_vertex_ids(pattern: Pattern, *, resolution_cm: float | None = None) -> dict[tuple[str, int], np.ndarray]:
    """``(panel name, edge index)`` → ``(n + 1,) int64`` vertex ids along that edge (both corners) in
    the mesh :func:`mesh_pattern` makes with the same arguments."""
    return _mesh(pattern, pattern.resolution_cm if resolution_cm is None else float(resolution_cm))[1]


def _mesh(pattern: Pattern, h: float) -> tuple[ClothMesh, dict[tuple[str, int], np.ndarray]]:
    counts = _segment_counts(pattern, h)

    all_points, all_tris, face_panel = [], [], []
    edge_ids: dict[tuple[str, int], np.ndarray] = {}  # global vertex ids along each edge, both ends
    offset = 0
    for k, panel in enumerate(pattern.panels):
        n_edges = len(panel.edges)
        boundary, starts = [], []
        for i in range(n_edges):
            starts.append(sum(len(b) for b in boundary))
            boundary.append(edge_samples(panel, i, counts[(panel.name, i)])[:-1])
        boundary = np.concatenate(boundary)
        nb = len(boundary)
        for i in range(n_edges):
            n = counts[(panel.name, i)]
            edge_ids[(panel.name, i)] = offset + (starts[i] + np.arange(n + 1)) % nb
        pts, tris = panel_mesh(boundary, h)
        _check_boundary_kept(tris, nb, panel.name)
        all_points.append(pts)
        all_tris.append(tris + offset)
        face_panel.append(np.full(len(tris), k, dtype=np.int64))
        offset += len(pts)

    xy = np.concatenate(all_points) / 100.0  # cm -> m
    triangles = np.concatenate(all_tris)
    points = np.concatenate([xy, np.zeros((len(xy), 1))], axis=1)

    pairs = []
    for s in pattern.stitches:
        ia, ib = edge_ids[s.a], edge_ids[s.b]
        pairs.append(np.stack([ia, ib[::-1] if s.reverse else ib], axis=1))
    seams = _seam_forest(np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=np.int64), len(points))

    attachments = {name: np.unique(np.concatenate([edge_ids[ref] for ref in refs]))
                   for name, refs in pattern.attachments.items()}
    log.debug("%s: %d vertices, %d triangles, %d seam pairs at %.2f cm",
              pattern.info.id, len(points), len(triangles), len(seams), h)
    cloth = ClothMesh(points=points, triangles=triangles, rest_xy=xy[triangles], face_panel=np.concatenate(face_panel),
                      panel_names=tuple(p.name for p in pattern.panels), seams=seams, attachments=attachments)
    return cloth, edge_ids


def _check_boundary_kept(tris: np.ndarray, nb: int, panel: str) -> None:
    """Warn when an outline segment is not a triangle edge (the Delaunay cut across the outline)."""
    edges = {tuple(e) for t in tris for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    missing = [i for i in range(nb) if (i, (i + 1) % nb) not in edges]
    if missing:
        log.warning("panel %r: %d outline segments are not mesh edges (first at sample %d); "
                    "use a finer resolution", panel, len(missing), missing[0])


def _find(parent: np.ndarray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def _seam_forest(pairs: np.ndarray, n: int) -> np.ndarray:
    """The pairs that join two not-yet-joined vertex groups, in order (union-find)."""
    parent = np.arange(n)
    kept = []
    for a, b in pairs:
        ra, rb = _find(parent, int(a)), _find(parent, int(b))
        if ra != rb:
            parent[rb] = ra
            kept.append((a, b))
    return np.array(kept, dtype=np.int64).reshape(-1, 2)


def weld(cloth: ClothMesh) -> tuple[ClothMesh, np.ndarray]:
    """Merge the seam vertex pairs of ``cloth`` into single vertices.

    Each group of vertices joined by seams (union-find) becomes one vertex at their mean
    position. ``rest_xy`` and ``face_panel`` are per triangle and stay as they are;
    attachments are remapped.

    Returns:
        ``(welded, old_to_new)``: the mesh with no seams, and ``(V,) int64`` new id of each old vertex.

    Raises:
        InputError: a seam joins two corners of one triangle (it would collapse).
    """
    n = len(cloth.points)
    parent = np.arange(n)
    for a, b in np.asarray(cloth.seams, dtype=np.int64).reshape(-1, 2):
        ra, rb = _find(parent, int(a)), _find(parent, int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([_find(parent, i) for i in range(n)])
    _, old_to_new = np.unique(roots, return_inverse=True)
    m = int(old_to_new.max()) + 1 if n else 0
    sums = np.zeros((m, 3))
    np.add.at(sums, old_to_new, cloth.points)
    points = sums / np.bincount(old_to_new, minlength=m)[:, None]
    triangles = old_to_new[cloth.triangles]
    collapsed = (triangles[:, 0] == triangles[:, 1]) | (triangles[:, 1] == triangles[:, 2]) | \
                (triangles[:, 2] == triangles[:, 0])
    if collapsed.any():
        raise InputError(f"welding collapses {int(collapsed.sum())} triangles (first: triangle "
                         f"{int(np.argmax(collapsed))}): a seam joins two corners of one triangle; mesh finer")
    welded = ClothMesh(points=points, triangles=triangles, rest_xy=cloth.rest_xy.copy(),
                       face_panel=cloth.face_panel.copy(), panel_names=cloth.panel_names,
                       seams=np.zeros((0, 2), dtype=np.int64),
                       attachments={k: np.unique(old_to_new[v]) for k, v in cloth.attachments.items()})
    return welded, old_to_new.astype(np.int64)


def edge_lengths_match(pattern: Pattern, *, resolution_cm: float | None = None, tol: float = 0.01) -> bool:
    """Whether every stitch's two edges got the same number of vertices at matching arc-length positions.

    Positions are fractions of each edge's length measured along the meshed (flat) edge, from
    the stitch's start (``b`` read backwards when reversed); they must agree within ``tol``.
    """
    cloth, edge_ids = _mesh(pattern, pattern.resolution_cm if resolution_cm is None else float(resolution_cm))
    for s in pattern.stitches:
        ia, ib = edge_ids[s.a], edge_ids[s.b]
        if len(ia) != len(ib):
            return False
        fa, fb = _arc_fractions(cloth.points[ia]), _arc_fractions(cloth.points[ib[::-1] if s.reverse else ib])
        if np.abs(fa - fb).max() > tol:
            return False
    return True


def _arc_fractions(points: np.ndarray) -> np.ndarray:
    """``(n,)``: cumulative length along the polyline ``points``, as a fraction of its total length."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    return s / s[-1]
