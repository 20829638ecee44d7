"""Skin weights for garments: transfer from the body, posing, and pushing posed layers out of the body.

A garment follows the avatar's skeleton by linear blend skinning, with weights
taken from the body it was fitted to (Abdrashitov et al. 2023, *Robust Skin
Weights Transfer via Weight Inpainting*):

1. every garment vertex close to the body, with a normal agreeing with the
   body's there, copies the body's weights at its closest point (barycentric);
2. the others (a skirt's hem, a loose sleeve) get harmonic weights inpainted
   over the garment mesh, the matched vertices held fixed;
3. a light smoothing around the inpainted region, then the ``max_influences``
   largest weights are kept and normalised.

Posed garments can still cut into the body (skinning is linear, the body's
flesh is not): :func:`push_out_layers` moves such vertices out of given posed
points, innermost garment first (the garment evaluation's measure); a look bakes
the same fix into the asset as pose correctives (``garments.correctives``).

Units: metres. Triangles are vertex-index triples; the body's are
counter-clockwise seen from outside, a garment's may be wound either way.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..constants import MAX_SKIN_INFLUENCES, MIN_SKIN_WEIGHT
from ..errors import InputError, ShapeError
from ..models._core import rigid_transforms, rodrigues
from ._types import BodySurface
from .collision import closest_points_on_triangles

log = logging.getLogger(__name__)

__all__ = [
    "closest_points",
    "closest_points_reference",
    "vertex_normals",
    "match_weights",
    "inpaint_weights",
    "smooth_weights",
    "limit_influences",
    "transfer_weights",
    "linear_blend_skin",
    "pose_body",
    "push_out_layers",
    "LAPLACIANS",
]

#: Garment vertices farther than this from the body take inpainted weights (Abdrashitov et al. use
#: 5 % of the bounding-box diagonal; 5 cm on a 1.75 m body is about 2.5 %, loose garments stay out).
TRANSFER_MAX_DISTANCE = 0.05
#: ... or whose normal is more than this from the body's (the paper's 30–40°).
TRANSFER_MAX_ANGLE_DEG = 35.0
#: Jacobi smoothing passes over the inpainted region and its rim (the paper smooths a few times).
TRANSFER_SMOOTHING_ITERATIONS = 5
#: Rings of matched vertices around the inpainted region that are smoothed too.
TRANSFER_SMOOTHING_RINGS = 2
#: Share of the neighbour average taken per smoothing pass.
TRANSFER_SMOOTHING_STEP = 0.5
#: Clearance of a pushed-out vertex from the body or the garment below, metres (a jersey's thickness, 2 mm).
LAYER_MARGIN = 0.002
#: An outer-layer vertex farther than this from an inner garment is not checked against it, metres
#: (beyond it the closest point of an open garment surface says nothing about sides).
LAYER_REACH = 0.05
#: Laplacians :func:`inpaint_weights` can use.
LAPLACIANS = ("cotangent", "uniform")

#: Nearest surface samples per query in the first pass of :func:`closest_points` (2 was fastest on the body:
#: with samples this dense most queries go to the second pass anyway).
_CANDIDATES = 2
#: Cotangent weights are clamped into this range: positive keeps the maximum principle
#: (inpainted weights stay between their neighbours'), the upper bound tames slivers.
_COT_RANGE = (1e-3, 1e3)
#: Below this length (metres) a direction is noise and a normal is used instead.
_TINY = 1e-12


# ----------------------------------------------------------------------------------------------------- closest point
def _check_points(name: str, points, width: int = 3) -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ShapeError(f"{name} must have shape (N, {width}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} has non-finite values (first at row {int(np.argwhere(~np.isfinite(arr))[0, 0])})")
    return arr


def _check_triangles(name: str, triangles, num_points: int) -> np.ndarray:
    tri = np.asarray(triangles)
    if tri.ndim != 2 or tri.shape[1] != 3 or not np.issubdtype(tri.dtype, np.integer):
        raise ShapeError(f"{name} must be integer vertex ids of shape (F, 3), got {tri.dtype} {tri.shape}")
    if tri.size and (tri.min() < 0 or tri.max() >= num_points):
        raise InputError(f"{name} refer to vertex {int(tri.max()) if tri.max() >= num_points else int(tri.min())}; "
                         f"valid ids are 0..{num_points - 1}")
    return tri.astype(np.int64)


def _project(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(..., 3)`` of the closest point to ``p`` on triangle ``abc``."""
    return closest_points_on_triangles(p, a, b, c)[1]


def _surface_samples(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points covering every triangle: each surface point is within ``cover`` of a sample of its own triangle.

    A triangle split ``n × n`` into similar sub-triangles (scale 1/n) is covered by
    their centroids within ``r / n``, ``r`` its farthest corner from its centroid;
    ``n = ceil(r / h)``, ``h`` the median ``r`` (most triangles: one sample, their centroid).

    Returns:
        ``samples (S, 3)``, ``owner (S,)`` triangle of each sample and ``cover (S,)`` its covering radius.
    """
    centroid = corners.mean(axis=1)
    radius = np.linalg.norm(corners - centroid[:, None], axis=2).max(axis=1)
    spacing = max(float(np.median(radius)), _TINY)
    levels = np.maximum(1, np.ceil(radius / spacing - 1e-9)).astype(np.int64)
    samples, owners = [centroid[levels == 1]], [np.flatnonzero(levels == 1)]
    for n in np.unique(levels[levels > 1]):
        tris = np.flatnonzero(levels == n)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        up = (i + j <= n - 1)
        down = (i + j <= n - 2)
        bary_bc = np.concatenate([np.stack([i[up] + 1 / 3, j[up] + 1 / 3], 1),
                                  np.stack([i[down] + 2 / 3, j[down] + 2 / 3], 1)]) / n  # (n², 2) on (b, c)
        bary = np.column_stack([1.0 - bary_bc.sum(1), bary_bc])
        samples.append(np.einsum("sk,tkd->tsd", bary, corners[tris]).reshape(-1, 3))
        owners.append(np.repeat(tris, len(bary)))
    owner = np.concatenate(owners)
    # the small margin absorbs rounding in the sub-triangle centroids
    return np.concatenate(samples), owner, radius[owner] / levels[owner] * (1 + 1e-9) + 1e-12


def closest_points(points: np.ndarray, body_points: np.ndarray, body_triangles: np.ndarray, *,
                   max_distance: float = np.inf):
    """Exact closest point on a triangle mesh for each query point.

    Method: a :class:`scipy.spatial.cKDTree` over points sampled on every triangle,
    each surface point within ``h`` of a sample of its own triangle (big triangles
    get several samples). The triangles of the ``k`` nearest samples are projected
    onto exactly; the answer is certain when no other triangle can be nearer, i.e.
    when it is within ``d_k - h`` (``d_k`` the distance of the ``k``-th sample).
    The rest project onto every triangle owning a sample close enough to beat the
    best so far, which contains the true closest triangle. Points far from the
    surface cost the most (their candidate disc grows as ``sqrt(2 d h)``):
    ``max_distance`` skips those farther than it.

    Args:
        points: ``(N, 3)`` query points, metres.
        body_points: ``(V, 3)`` mesh vertices, metres.
        body_triangles: ``(F, 3)`` vertex ids.
        max_distance: metres; points provably farther get triangle ``-1``, distance
            ``inf`` and NaN barycentric and closest point.

    Returns:
        ``triangle (N,) int64``, ``barycentric (N, 3) float64`` (of the triangle's
        corners), ``distance (N,) float64`` metres and ``closest (N, 3) float64``.

    Raises:
        ShapeError, InputError: arrays of the wrong shape, ids out of range, an empty mesh.
    """
    query = _check_points("points", points)
    vertices = _check_points("body_points", body_points)
    tri = _check_triangles("body_triangles", body_triangles, len(vertices))
    if len(tri) == 0:
        raise InputError("body_triangles is empty: there is no surface to find closest points on")
    if not max_distance >= 0:
        raise InputError(f"max_distance must be >= 0 metres, got {max_distance!r}")
    n = len(query)
    out_tri = np.full(n, -1, dtype=np.int64)
    out_bary = np.full((n, 3), np.nan)
    out_dist = np.full(n, np.inf)
    corners = vertices[tri]  # (F, 3, 3)
    samples, owner, cover = _surface_samples(corners)
    spacing = float(cover.max())
    tree = cKDTree(samples)
    k = min(_CANDIDATES, len(samples))

    # 1. The k nearest samples; a point whose nearest sample is beyond max_distance + h is out of reach.
    sample_dist, nearest = tree.query(query, k=k, workers=-1)
    sample_dist, nearest = sample_dist.reshape(n, k), nearest.reshape(n, k)
    active = np.flatnonzero(sample_dist[:, 0] - spacing <= max_distance)
    # 2. Project onto their triangles.
    cand = owner[nearest[active]]  # (A, k)
    c = corners[cand]  # (A, k, 3, 3)
    q = query[active, None]
    bary = _project(q, c[..., 0, :], c[..., 1, :], c[..., 2, :])
    dist = np.linalg.norm(np.einsum("akc,akcd->akd", bary, c) - q, axis=2)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(active))
    out_tri[active], out_bary[active], out_dist[active] = cand[rows, best], bary[rows, best], dist[rows, best]

    # 3. Points step 2 cannot vouch for: every triangle with a sample close enough to
    #    beat the best so far (|q - s| - cover_s <= best), each (point, triangle) once.
    bound = np.inf if k == len(samples) else sample_dist[active, -1] - spacing
    unsure = active[out_dist[active] > bound]
    if len(unsure):
        radius = np.minimum(out_dist[unsure], max_distance) + spacing
        hits = tree.query_ball_point(query[unsure], r=radius, workers=-1)
        counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
        point_of = np.repeat(unsure, counts)
        sample = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])
        near = np.linalg.norm(samples[sample] - query[point_of], axis=1) - cover[sample] <= out_dist[point_of]
        pair = np.unique(point_of[near] * len(tri) + owner[sample[near]])
        point_of, tris = pair // len(tri), pair % len(tri)
        c = corners[tris]
        b = _project(query[point_of], c[:, 0], c[:, 1], c[:, 2])
        d = np.linalg.norm(np.einsum("mc,mcd->md", b, c) - query[point_of], axis=1)
        # the minimum per point: sort by (point, distance), take each point's first entry
        order = np.lexsort((d, point_of))
        first = order[np.r_[0, np.flatnonzero(np.diff(point_of[order])) + 1]]
        take = first[d[first] < out_dist[point_of[first]]]
        out_tri[point_of[take]], out_bary[point_of[take]], out_dist[point_of[take]] = tris[take], b[take], d[take]
    # 4. Beyond max_distance: not found.
    beyond = out_dist > max_distance
    out_tri[beyond], out_bary[beyond], out_dist[beyond] = -1, np.nan, np.inf
    log.debug("closest_points: %d queries, %d in reach, %d re-checked by radius", n, len(active), len(unsure))
    found = out_tri >= 0
    closest = np.full((n, 3), np.nan)
    closest[found] = np.einsum("nc,ncd->nd", out_bary[found], corners[out_tri[found]])
    return out_tri, out_bary, out_dist, closest


def _segment_closest(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("fi,fi->f", p - a, ab) / np.maximum(np.einsum("fi,fi->f", ab, ab), _TINY ** 2), 0, 1)
    return a + t[:, None] * ab


def closest_points_reference(points: np.ndarray, body_points: np.ndarray, body_triangles: np.ndarray):
    """The same as :func:`closest_points` by brute force, one point at a time, for tests.

    Each triangle's closest point is the plane projection when it falls inside the
    triangle, else the nearest of the closest points on its three edges.
    """
    query = _check_points("points", points)
    vertices = _check_points("body_points", body_points)
    tri = _check_triangles("body_triangles", body_triangles, len(vertices))
    a, b, c = (vertices[tri[:, i]] for i in range(3))
    normal = np.cross(b - a, c - a)
    area2 = np.linalg.norm(normal, axis=1)
    unit = normal / np.maximum(area2, _TINY)[:, None]
    out = []
    for p in query:
        # plane projection and its barycentric coordinates (signed areas)
        q = p - np.einsum("fi,fi->f", p - a, unit)[:, None] * unit
        lam = np.stack([np.einsum("fi,fi->f", np.cross(c - b, q - b), unit),
                        np.einsum("fi,fi->f", np.cross(a - c, q - c), unit),
                        np.einsum("fi,fi->f", np.cross(b - a, q - a), unit)], 1) / np.maximum(area2, _TINY)[:, None]
        inside = (lam >= 0).all(axis=1) & (area2 > _TINY)
        edges = np.stack([_segment_closest(p, a, b), _segment_closest(p, b, c), _segment_closest(p, c, a)], 1)
        edge_d = np.linalg.norm(edges - p, axis=2)
        on_edge = edges[np.arange(len(tri)), np.argmin(edge_d, axis=1)]
        candidate = np.where(inside[:, None], q, on_edge)
        d = np.linalg.norm(candidate - p, axis=1)
        f = int(np.argmin(d))
        # barycentric coordinates of the chosen point by least squares on the triangle's corners
        m = np.column_stack([a[f] - c[f], b[f] - c[f]])
        uv = np.linalg.lstsq(m, candidate[f] - c[f], rcond=None)[0]
        out.append((f, np.array([uv[0], uv[1], 1.0 - uv.sum()]), d[f], candidate[f]))
    if not out:
        return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
    f, bary, d, closest = zip(*out, strict=True)
    return np.array(f, dtype=np.int64), np.array(bary), np.array(d), np.array(closest)


def vertex_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """``(V, 3) float64`` unit area-weighted vertex normals (zero for vertices in no triangle)."""
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    a, b, c = (points[triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    normals = np.zeros_like(points)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > _TINY, length, 1.0)


# ---------------------------------------------------------------------------------------------------- weight transfer
def _dense(indices: np.ndarray, weights: np.ndarray, num_joints: int) -> sp.csr_matrix:
    rows = np.repeat(np.arange(len(indices)), indices.shape[1])
    return sp.csr_matrix((np.asarray(weights, np.float64).ravel(), (rows, np.asarray(indices).ravel())),
                         shape=(len(indices), num_joints))


def _check_body(body: BodySurface) -> tuple[np.ndarray, np.ndarray, int]:
    points = _check_points("body.points", body.points)
    tri = _check_triangles("body.triangles", body.triangles, len(points))
    idx, w = np.asarray(body.joint_indices), np.asarray(body.joint_weights)
    if idx.shape != w.shape or idx.ndim != 2 or len(idx) != len(points):
        raise ShapeError(f"body.joint_indices {idx.shape} and body.joint_weights {w.shape} must both be "
                         f"({len(points)}, n), one row per body point")
    num_joints = len(body.joint_names)
    if idx.size and (idx.min() < 0 or idx.max() >= num_joints):
        raise InputError(f"body.joint_indices refer to joint {int(idx.max())}; the body has {num_joints} joints")
    return points, tri, num_joints


def match_weights(garment_points: np.ndarray, garment_triangles: np.ndarray, body: BodySurface, *,
                  max_distance: float = TRANSFER_MAX_DISTANCE, max_angle_deg: float = TRANSFER_MAX_ANGLE_DEG,
                  closest=None):
    """Step 1 of :func:`transfer_weights`: the body's weights at each garment vertex's closest point.

    Args:
        garment_points: ``(G, 3)`` metres, in the body's rest pose.
        garment_triangles: ``(T, 3)`` vertex ids, either winding.
        body: the body, with its skin influences.
        max_distance: metres; farther vertices are not matched.
        max_angle_deg: largest angle between the garment's vertex normal (or its
            opposite: either winding) and the body's normal at the closest point.
        closest: :func:`closest_points` of the garment on the body, when already known.

    Returns:
        ``weights (G, J) float64`` barycentric blends of the body's weights (rows
        sum to 1, for every vertex: the closest point is the fallback of a
        vertex that cannot be inpainted), and ``matched (G,) bool``.
    """
    points = _check_points("garment_points", garment_points)
    triangles = _check_triangles("garment_triangles", garment_triangles, len(points))
    body_points, body_tri, num_joints = _check_body(body)
    if not max_distance > 0:
        raise InputError(f"max_distance must be > 0 metres, got {max_distance!r}")
    if not 0 < max_angle_deg <= 180:
        raise InputError(f"max_angle_deg must be in (0, 180], got {max_angle_deg!r}")
    # 1. Closest body point of every garment vertex.
    tri, bary, dist, _ = closest if closest is not None else closest_points(points, body_points, body_tri)
    corners = body_tri[tri]  # (G, 3) body vertex ids
    # 2. Normals: the garment's per vertex, the body's interpolated at the closest point.
    body_n = np.einsum("gc,gcd->gd", bary, vertex_normals(body_points, body_tri)[corners])
    body_n /= np.maximum(np.linalg.norm(body_n, axis=1, keepdims=True), _TINY)
    garment_n = vertex_normals(points, triangles)
    cosine = np.abs(np.einsum("gd,gd->g", garment_n, body_n))
    no_normal = np.linalg.norm(garment_n, axis=1) < 0.5  # a vertex in no triangle: distance alone decides
    matched = (dist <= max_distance) & ((cosine >= np.cos(np.radians(max_angle_deg)) - 1e-12) | no_normal)
    # 3. Barycentric blend of the three corners' influences, as a dense (G, J) array.
    per_vertex = _dense(body.joint_indices, body.joint_weights, num_joints)
    blend = sp.csr_matrix((bary.ravel(), (np.repeat(np.arange(len(points)), 3), corners.ravel())),
                          shape=(len(points), len(body_points)))
    weights = np.asarray((blend @ per_vertex).todense())
    log.debug("match_weights: %d of %d garment vertices matched", int(matched.sum()), len(points))
    return weights, matched


def _edges(triangles: np.ndarray) -> np.ndarray:
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def _laplacian_weights(points: np.ndarray, triangles: np.ndarray, laplacian: str) -> sp.csr_matrix:
    """Symmetric ``(G, G)`` edge weights (adjacency) of the garment mesh."""
    n = len(points)
    if laplacian == "uniform":
        e = _edges(triangles)
        w = np.ones(len(e))
    else:
        # cot of the corner opposite each edge, half per triangle (clamped: see _COT_RANGE)
        e, w = [], []
        for k in range(3):
            i, j, o = triangles[:, (k + 1) % 3], triangles[:, (k + 2) % 3], triangles[:, k]
            u, v = points[i] - points[o], points[j] - points[o]
            cot = np.einsum("fd,fd->f", u, v) / np.maximum(np.linalg.norm(np.cross(u, v), axis=1), _TINY)
            e.append(np.column_stack([i, j]))
            w.append(0.5 * np.clip(cot, *_COT_RANGE))
        e, w = np.concatenate(e), np.concatenate(w)
    a = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    return (a + a.T).tocsr()


def inpaint_weights(weights: np.ndarray, matched: np.ndarray, garment_points: np.ndarray,
                    garment_triangles: np.ndarray, *, laplacian: str = "cotangent") -> np.ndarray:
    """Step 2 of :func:`transfer_weights`: harmonic weights for the unmatched vertices.

    Solves ``L_uu W_u = -L_um W_m`` (the Laplace equation over the garment mesh
    with the matched rows as Dirichlet constraints), one column per joint. The
    edge weights are positive, so every inpainted value is a weighted mean of its
    neighbours' (the maximum principle): weights stay in [0, 1], rows sum to 1 and
    no vertex picks up a joint none of its neighbours has. A connected part of
    the garment with no matched vertex keeps ``weights`` (closest point).

    Args:
        weights: ``(G, J)`` weights, the matched rows fixed.
        matched: ``(G,) bool``.
        garment_points / garment_triangles: the garment mesh ``(G, 3)``, ``(T, 3)``.
        laplacian: one of :data:`LAPLACIANS`.

    Returns:
        ``(G, J) float64``.
    """
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse.linalg import splu

    if laplacian not in LAPLACIANS:
        raise InputError(f"laplacian must be one of {', '.join(LAPLACIANS)}; got {laplacian!r}")
    points = _check_points("garment_points", garment_points)
    triangles = _check_triangles("garment_triangles", garment_triangles, len(points))
    weights = np.array(weights, dtype=np.float64)
    matched = np.asarray(matched, dtype=bool)
    if weights.ndim != 2 or len(weights) != len(points) or matched.shape != (len(points),):
        raise ShapeError(f"weights {weights.shape} and matched {matched.shape} must have one row per garment "
                         f"point ({len(points)})")
    adjacency = _laplacian_weights(points, triangles, laplacian)
    # 1. Parts of the garment without any matched vertex keep their closest-point weights.
    _, part = connected_components(adjacency, directed=False)
    anchored = np.zeros(part.max() + 1, dtype=bool)
    anchored[part[matched]] = True
    fixed = matched | ~anchored[part]
    free = np.flatnonzero(~fixed)
    if len(free) == 0:
        return weights
    # 2. The Laplace system on the free vertices: (D - A)_uu W_u = A_uf W_f.
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    system = (sp.diags(degree[free]) - adjacency[free][:, free]).tocsc()
    rhs = adjacency[free][:, np.flatnonzero(fixed)] @ weights[fixed]
    used = np.flatnonzero(np.abs(rhs).max(axis=0) > 0)  # joints reaching the free region
    weights[free] = 0.0
    if len(used):
        weights[np.ix_(free, used)] = splu(system).solve(np.ascontiguousarray(rhs[:, used]))
    log.debug("inpaint_weights: %d vertices inpainted over %d joints", len(free), len(used))
    return weights


def smooth_weights(weights: np.ndarray, region: np.ndarray, garment_triangles: np.ndarray, *,
                   iterations: int = TRANSFER_SMOOTHING_ITERATIONS, rings: int = TRANSFER_SMOOTHING_RINGS,
                   step: float = TRANSFER_SMOOTHING_STEP) -> np.ndarray:
    """Step 3 of :func:`transfer_weights`: Jacobi smoothing of ``region`` grown by ``rings`` rings.

    Each pass moves a smoothed row ``step`` of the way to the mean of its
    neighbours' rows (uniform weights); the rest of the mesh is untouched, so
    vertices matched well inside the body's reach keep the body's weights.

    Args:
        weights: ``(G, J)``.
        region: ``(G,) bool`` vertices to smooth (the inpainted ones).
        garment_triangles: ``(T, 3)`` vertex ids.

    Returns:
        ``(G, J) float64``.
    """
    weights = np.array(weights, dtype=np.float64)
    region = np.asarray(region, dtype=bool)
    if iterations <= 0 or not region.any():
        return weights
    n = len(weights)
    e = _edges(np.asarray(garment_triangles, dtype=np.int64))
    adjacency = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adjacency = (adjacency + adjacency.T).tocsr()
    # 1. Grow the region by a few rings, so the seam to the matched weights is smoothed too.
    for _ in range(rings):
        region = region | (adjacency @ region.astype(np.float64) > 0)
    rows = np.flatnonzero(region)
    degree = np.asarray(adjacency.sum(axis=1)).ravel()[rows]
    rows, degree = rows[degree > 0], degree[degree > 0]
    local = adjacency[rows]
    # 2. Jacobi passes over the region.
    for _ in range(iterations):
        mean = (local @ weights) / degree[:, None]
        weights[rows] += step * (mean - weights[rows])
    return weights


def limit_influences(weights: np.ndarray, max_influences: int = MAX_SKIN_INFLUENCES):
    """Dense ``weights (G, J)`` → the ``max_influences`` largest per row, clamped ≥ 0, normalised.

    Weights below ``MIN_SKIN_WEIGHT`` are dropped first.

    Returns:
        ``joint_indices (G, max_influences) int32`` and ``joint_weights (G, max_influences) float32``,
        largest first; unused slots have index 0 and weight 0 (as :meth:`skin_influences`).
    """
    if not isinstance(max_influences, (int, np.integer)) or max_influences < 1:
        raise InputError(f"max_influences must be a positive integer, got {max_influences!r}")
    w = np.clip(np.asarray(weights, dtype=np.float64), 0.0, None)
    w = np.where(w >= MIN_SKIN_WEIGHT, w, 0.0)
    k = min(int(max_influences), w.shape[1])
    idx = np.argsort(-w, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(w, idx, axis=1)
    total = top.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        bad = int(np.flatnonzero(total.ravel() <= 0)[0])
        raise InputError(f"row {bad} of the weights has no positive weight to normalise; every vertex needs one")
    top /= total
    idx = np.where(top > 0, idx, 0)
    out_idx = np.zeros((len(w), max_influences), dtype=np.int32)
    out_w = np.zeros((len(w), max_influences), dtype=np.float32)
    out_idx[:, :k], out_w[:, :k] = idx, top
    return out_idx, out_w


def transfer_weights(garment_points: np.ndarray, garment_triangles: np.ndarray, body: BodySurface, *,
                     max_distance: float = TRANSFER_MAX_DISTANCE, max_angle_deg: float = TRANSFER_MAX_ANGLE_DEG,
                     smoothing_iterations: int = TRANSFER_SMOOTHING_ITERATIONS,
                     max_influences: int = MAX_SKIN_INFLUENCES, laplacian: str = "cotangent", closest=None):
    """Skin weights of a garment from the body it is dressed on (robust transfer by inpainting).

    Args:
        garment_points: ``(G, 3)`` metres, on the body in its rest (bind) pose.
        garment_triangles: ``(T, 3)`` vertex ids, either winding.
        body: the body with its skin influences (``joint_indices / joint_weights``).
        max_distance: metres; farther vertices get inpainted weights.
        max_angle_deg: largest angle between garment and body normals (either
            orientation of the garment) for a vertex to copy the body's weights.
        smoothing_iterations: Jacobi passes around the inpainted region (0: none).
        max_influences: influences kept per vertex.
        laplacian: ``cotangent`` or ``uniform``, for the inpainting.
        closest: :func:`closest_points` of the garment on the body, when already known.

    Returns:
        ``joint_indices (G, max_influences) int32`` into ``body.joint_names`` and
        ``joint_weights (G, max_influences) float32``, rows summing to 1.

    Raises:
        ShapeError, InputError: arrays of the wrong shape, a bad option (quoted).
    """
    # 1. Closest-point weights, and which vertices may keep them.
    weights, matched = match_weights(garment_points, garment_triangles, body,
                                     max_distance=max_distance, max_angle_deg=max_angle_deg, closest=closest)
    # 2. Inpaint the rest over the garment mesh.
    weights = inpaint_weights(weights, matched, garment_points, garment_triangles, laplacian=laplacian)
    # 3. Smooth around what was inpainted, then keep the largest influences.
    weights = smooth_weights(weights, ~matched, garment_triangles, iterations=smoothing_iterations)
    log.info("transfer_weights: %d vertices, %d matched, %d inpainted", len(matched), int(matched.sum()),
             int((~matched).sum()))
    return limit_influences(weights, max_influences)


# ----------------------------------------------------------------------------------------------------------- posing
def linear_blend_skin(points: np.ndarray, joint_indices: np.ndarray, joint_weights: np.ndarray,
                      skinning_transforms: np.ndarray) -> np.ndarray:
    """Skin rest-pose ``points (V, 3)`` with sparse influences ``(V, n)`` and ``skinning_transforms (J, 4, 4)``.

    ``x' = Σ_k w_k T[i_k] x`` (homogeneous), ``T`` taking a rest point bound to a
    joint to its posed position, as :func:`pose_body` returns them.

    Returns:
        ``(V, 3) float64`` metres.
    """
    pts = _check_points("points", points)
    idx, w = np.asarray(joint_indices), np.asarray(joint_weights, dtype=np.float64)
    t = np.asarray(skinning_transforms, dtype=np.float64)
    if idx.shape != w.shape or idx.ndim != 2 or len(idx) != len(pts):
        raise ShapeError(f"joint_indices {idx.shape} and joint_weights {w.shape} must be ({len(pts)}, n)")
    if t.ndim != 3 or t.shape[1:] != (4, 4):
        raise ShapeError(f"skinning_transforms must have shape (J, 4, 4), got {t.shape}")
    if idx.size and (idx.min() < 0 or idx.max() >= len(t)):
        raise InputError(f"joint_indices refer to joint {int(idx.max())}; there are {len(t)} transforms")
    blended = np.einsum("vk,vkij->vij", w, t[idx, :3])  # (V, 3, 4)
    return np.einsum("vij,vj->vi", blended[:, :, :3], pts) + blended[:, :, 3]


def pose_body(body: BodySurface, pose: np.ndarray, translation: np.ndarray | None = None):
    """Pose the body with its own skeleton (the body model's kinematic chain, SMPL convention).

    Args:
        body: the rest-pose body.
        pose: ``(J, 3)`` axis-angle rotation of each joint relative to its parent, radians.
        translation: ``(3,)`` metres added last, or None.

    Returns:
        ``points (V, 3) float64`` the posed body and ``skinning_transforms (J, 4, 4) float64``
        (world transform times inverse rest transform, translation included): the
        same transforms skin the garments with :func:`linear_blend_skin`.
    """
    num_joints = len(body.joint_names)
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (num_joints, 3):
        raise ShapeError(f"pose must have shape ({num_joints}, 3) for this body, got {pose.shape}")
    # 1. The kinematic chain, as the body model computes it.
    _, skinning = rigid_transforms(rodrigues(pose)[None], np.asarray(body.rest_joints, np.float64)[None],
                                   np.asarray(body.parents))
    transforms = np.tile(np.eye(4), (num_joints, 1, 1))
    transforms[:, :3] = skinning[0]
    if translation is not None:
        translation = np.asarray(translation, dtype=np.float64)
        if translation.shape != (3,):
            raise ShapeError(f"translation must have shape (3,), got {translation.shape}")
        transforms[:, :3, 3] += translation
    # 2. Skin the body's points with its own influences.
    return linear_blend_skin(body.points, body.joint_indices, body.joint_weights, transforms), transforms


# ---------------------------------------------------------------------------------------------------------- layering
def _push_out_of(points: np.ndarray, surface_points: np.ndarray, surface_triangles: np.ndarray,
                 surface_normals: np.ndarray, margin: float, reach: float | None):
    """Move ``points`` that are less than ``margin`` on the outer side of a surface to ``margin`` out of it.

    The outer side is that of ``surface_normals`` (per surface vertex, interpolated
    at the closest point). With ``reach`` (open surfaces), only points within it
    whose offset from the closest point is along the normal are considered: a point
    beyond a garment's edge is not on either side of it.

    Returns:
        the moved points, how many moved, and the surface's unit normal at each
        point's closest point (NaN where out of reach).
    """
    tri, bary, dist, closest = closest_points(points, surface_points, surface_triangles,
                                              max_distance=np.inf if reach is None else reach)
    found = tri >= 0
    normal = np.full_like(points, np.nan)
    normal[found] = np.einsum("nc,ncd->nd", bary[found], surface_normals[surface_triangles[tri[found]]])
    normal[found] /= np.maximum(np.linalg.norm(normal[found], axis=1, keepdims=True), _TINY)
    offset = points - closest
    side = np.einsum("nd,nd->n", offset, normal)
    move = found & (side < margin)
    if reach is not None:
        lateral = np.linalg.norm(offset - side[:, None] * normal, axis=1)
        move &= lateral <= 0.5 * dist + 1e-9
    # Out along the offset direction (exactly the face normal inside a triangle), else the normal.
    direction = np.where((np.abs(side) > _TINY)[:, None], offset * np.sign(side)[:, None], normal)
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), _TINY)
    out = points.copy()
    out[move] = closest[move] + margin * direction[move]
    return out, int(move.sum()), normal


def push_out_layers(layers, body_points: np.ndarray, body_triangles: np.ndarray, *,
                    margin: float = LAYER_MARGIN, reach: float = LAYER_REACH) -> list[np.ndarray]:
    """Push posed garment layers out of the body and out of each other, innermost first.

    Every vertex less than ``margin`` outside the body (or inside it) moves to
    ``margin`` out along the body's normal at its closest point. Each following
    layer is then also pushed out of every layer before it (already corrected),
    taken as a surface with its own normals, turned to face away from the body
    (garments may be wound either way); only vertices within ``reach`` of an
    inner garment and over it (not beyond its edges) are checked against it.

    Args:
        layers: ``[(points (V, 3), triangles (F, 3)), ...]`` posed garments, inner first.
        body_points / body_triangles: the posed body, ``(V, 3)`` metres and ``(F, 3)``.
        margin: clearance, metres.
        reach: metres.

    Returns:
        ``[points (V, 3) float64, ...]`` one per layer.
    """
    if not margin >= 0:
        raise InputError(f"margin must be >= 0 metres, got {margin!r}")
    if not reach > 0:
        raise InputError(f"reach must be > 0 metres, got {reach!r}")
    body_pts = _check_points("body_points", body_points)
    body_tri = _check_triangles("body_triangles", body_triangles, len(body_pts))
    body_normals = vertex_normals(body_pts, body_tri)
    done: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for number, layer in enumerate(layers):
        try:
            pts, tri = layer
        except (TypeError, ValueError) as exc:
            raise InputError(f"layer {number} must be a (points, triangles) pair, got {type(layer).__name__}") from exc
        pts = _check_points(f"layer {number} points", pts)
        tri = _check_triangles(f"layer {number} triangles", tri, len(pts))
        # 1. Out of the body.
        pts, moved, away = _push_out_of(pts, body_pts, body_tri, body_normals, margin, None)
        # 2. Out of the garments below, innermost first.
        for inner_pts, inner_tri, inner_normals in done:
            pts, more, _ = _push_out_of(pts, inner_pts, inner_tri, inner_normals, margin, reach)
            moved += more
        log.debug("push_out_layers: layer %d, %d vertex moves", number, moved)
        # 3. This layer's normals, turned away from the body (its normal at the closest point), for the next layers.
        normals = vertex_normals(pts, tri)
        normals *= np.where(np.einsum("nd,nd->n", normals, away) < 0, -1.0, 1.0)[:, None]
        done.append((pts, tri, normals))
    return [d[0] for d in done]
