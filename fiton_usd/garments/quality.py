"""Checks of a fitted garment's geometry: edge stretch against the pattern, and self-intersections.

A fit (``fit.fit_garment``) moves the catalogue drape onto another body; where it
goes wrong the cloth shows it in two ways a renderer and a DCC show alike:

* **torn**: an edge far longer than it was cut. The flat pattern (``ClothMesh.rest_xy``)
  gives every edge its rest length; ``stretch = fitted length / rest length − 1``.
  The catalogue's own drapes are not stretch-free (the waistband's side corners and
  a jacket's cuff hold a few edges at 1.5–2.7 and a tight chest 0.3–0.5, the XPBD
  drape's compliance), so an edge is *torn* when it is stretched more than
  :data:`TEAR_STRETCH` beyond what the template drape stretches it (:func:`edge_stretch`
  with ``reference``);
* **folded through itself**: two triangles of the garment that cross, not counting
  triangles that share a vertex (:func:`self_intersections`: a cKDTree over triangle
  bounding spheres, then an exact segment–triangle test both ways;
  :func:`self_intersections_reference` tests every pair, for the tests). The template
  drape may hold a few crossings where layers meet (a collar, an armhole), so what
  fails a fit is crossings beyond the template's own plus :data:`CROSSINGS_ALLOWED_SHARE` of
  its triangles.

:func:`check_fit` gives both as a :class:`FitCheck`. Core maths: numpy and scipy only.
"""

from __future__ import annotations

import functools
import itertools
import logging
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ShapeError

log = logging.getLogger(__name__)

__all__ = ["STRETCH_TOLERANCE", "COMPRESSION_TOLERANCE", "TEAR_STRETCH", "CROSSINGS_ALLOWED_SHARE",
           "ELASTIC_BAND_RINGS", "TRAINED_SD", "SLOT_MEASURES", "FitCheck", "RangeCheck", "rest_edges",
           "edge_stretch", "elastic_band", "triangle_pairs_cross", "self_intersections",
           "self_intersections_reference", "check_fit", "body_measures", "wearer_sigma", "trained_shape_limit",
           "check_range"]

#: Stretch above which an edge is reported as *over-stretched* (``over_share``): 30 % is past what
#: knit jersey takes before it shows (woven cotton far less); on the template drapes 3–7 % of edges
#: are above it (a tight chest, a waistband), so it is a figure to watch, not a failure.
STRETCH_TOLERANCE = 0.3
#: Compression below which an edge is reported as *compressed* (``compressed_share``): shorter than
#: 70 % of its cut, the cloth must have buckled (or the fit crumpled it) at a scale the mesh does
#: not resolve; also a figure, not a failure.
COMPRESSION_TOLERANCE = 0.3
#: Stretch beyond the template drape's own above which an edge is *torn*: twice its rest length more
#: than the drape holds it, which reads as a gap in any render. On the catalogue (issue 14) the fits
#: to bodies in range reach 0.1–0.6 beyond the drape (one: 0.99, trousers on a 1.88 m wearer), the
#: full drapes on a 2.05 m body 0.3–0.5; the torn shins of that body's trousers reached 7.6.
TEAR_STRETCH = 1.0
#: Edge steps from a held waistband (``build.HELD_ATTACHMENTS``, a belt or elastic) within which
#: stretch is the band's, not a tear: 4 rings are 6 cm at the catalogue's 1.5 cm mesh. The drape of
#: the size-M trousers on a 2.05 m body stretches its waist corners to 4.8× (issue 14), all of it
#: within 4 rings of the band; no other edge of that drape is torn.
ELASTIC_BAND_RINGS = 4
#: Crossing triangle pairs a fit may add to those of its template drape, per triangle, before it
#: counts as folded through itself. Where two layers are pressed between body parts (the crotch of
#: shorts, a jacket's armpit, a dress's side) the fits leave a few shallow crossings: up to 0.7 % of
#: the triangles on bodies in range, and the full drape up to 0.5 % (a t-shirt: 34 pairs); a torn
#: flap or a sleeve folded into the body crosses 2–3 % (issue 14's trousers and jacket, 2.05 m).
CROSSINGS_ALLOWED_SHARE = 0.01


@dataclass
class FitCheck:
    """What :func:`check_fit` found on one fitted garment.

    Attributes:
        stretch_max / stretch_p99: largest and 99th-percentile edge stretch against the pattern
            (``length / rest length − 1``; 0.3 is 30 % longer).
        over_share: share of edges stretched more than :data:`STRETCH_TOLERANCE`.
        compressed_share: share of edges shorter than ``1 −`` :data:`COMPRESSION_TOLERANCE` of their cut.
        torn_edges: edges stretched more than :data:`TEAR_STRETCH` beyond the template drape's stretch.
        tear_max: the largest stretch beyond the template drape's (0 when there is no reference).
        torn_stretch_max: the largest stretch against the pattern of a torn edge (0 when none is).
        self_intersections: crossing pairs of non-adjacent triangles.
        reference_intersections: the same count on the template drape (``None`` without one).
        intersections_allowed: the most crossings that pass: the template's plus
            :data:`CROSSINGS_ALLOWED_SHARE` of the triangles.
        passed: no torn edge and no more than ``intersections_allowed`` crossings.
        seconds: time the checks took.
    """

    stretch_max: float
    stretch_p99: float
    over_share: float
    compressed_share: float
    torn_edges: int
    tear_max: float
    torn_stretch_max: float
    self_intersections: int
    reference_intersections: int | None
    intersections_allowed: int
    passed: bool
    seconds: float

    def figures(self) -> dict:
        """The check as plain JSON-ready numbers (``FittedGarment.figures["checks"]``)."""
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}

    def problems(self) -> list[str]:
        """What failed, in words a user reads (empty when it passed)."""
        out = []
        if self.torn_edges:
            out.append(f"{self.torn_edges} torn edges (up to {1 + self.torn_stretch_max:.1f}× their cut)")
        if self.self_intersections > self.intersections_allowed:
            added = self.self_intersections - (self.reference_intersections or 0)
            out.append(f"{added} triangle pairs folded through each other")
        return out


def rest_edges(triangles: np.ndarray, rest_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's unique edges ``(E, 2) int64`` (``i < j``, sorted) and their rest lengths ``(E,)`` metres.

    Args:
        triangles: ``(F, 3) int64``.
        rest_xy: ``(F, 3, 2)`` metres, each corner in its flat panel (``ClothMesh.rest_xy``);
            an edge two faces share gets the mean of their two lengths (a welded seam).

    Raises:
        ShapeError: mis-shaped arrays.
    """
    triangles = np.asarray(triangles, dtype=np.int64)
    rest_xy = np.asarray(rest_xy, dtype=np.float64)
    if triangles.ndim != 2 or triangles.shape[1] != 3 or rest_xy.shape != (len(triangles), 3, 2):
        raise ShapeError(f"need triangles (F, 3) and rest_xy (F, 3, 2), got {triangles.shape} and {rest_xy.shape}")
    a = np.array([0, 1, 2])
    b = np.array([1, 2, 0])
    i, j = triangles[:, a].ravel(), triangles[:, b].ravel()
    length = np.linalg.norm(rest_xy[:, b] - rest_xy[:, a], axis=2).ravel()
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    key = lo * (int(triangles.max()) + 1) + hi
    unique, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    first = np.unique(inverse, return_index=True)[1]
    edges = np.stack([lo[first], hi[first]], axis=1)
    return edges, np.bincount(inverse, weights=length) / counts


def elastic_band(edges: np.ndarray, held: np.ndarray, vertices: int, *, rings: int | None = None) -> np.ndarray:
    """Vertex ids within ``rings`` (default :data:`ELASTIC_BAND_RINGS`) edge steps of the ``held`` vertices."""
    import scipy.sparse as sp

    rings = ELASTIC_BAND_RINGS if rings is None else rings
    adjacency = sp.coo_matrix((np.ones(2 * len(edges)), (edges.ravel(), edges[:, ::-1].ravel())),
                              shape=(vertices, vertices)).tocsr()
    inside = np.zeros(vertices, dtype=bool)
    inside[np.asarray(held, dtype=np.int64)] = True
    for _ in range(rings):
        inside |= (adjacency @ inside.astype(np.float64)) > 0
    return np.flatnonzero(inside)


def edge_stretch(points: np.ndarray, edges: np.ndarray, rest_length: np.ndarray) -> np.ndarray:
    """``(E,) float64``: ``|points[j] − points[i]| / rest_length − 1`` of each edge ``(i, j)``."""
    p = np.asarray(points, dtype=np.float64)
    return np.linalg.norm(p[edges[:, 1]] - p[edges[:, 0]], axis=1) / np.maximum(rest_length, 1e-12) - 1.0


# --- self-intersections --------------------------------------------------------------------------

#: Parameter slack of the segment–triangle test: a crossing within 1e-9 of an edge or corner is a touch.
_EPS = 1e-9


def _segments_cross(o: np.ndarray, d: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                    v2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment ``o + t·d, t ∈ (0, 1)`` against the open triangle ``v0 v1 v2`` (Möller–Trumbore), ``(P,)`` each.

    Returns:
        ``crossing`` (bool) and ``depth`` (metres): how far the segment's nearer end lies
        beyond the triangle's plane, 0 where it does not cross.
    """
    e1, e2 = v1 - v0, v2 - v0
    h = np.cross(d, e2)
    a = np.einsum("pk,pk->p", e1, h)
    ok = np.abs(a) > 1e-18  # parallel (and coplanar) segments do not cross
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = o - v0
    u = f * np.einsum("pk,pk->p", s, h)
    q = np.cross(s, e1)
    v = f * np.einsum("pk,pk->p", d, q)
    t = f * np.einsum("pk,pk->p", e2, q)
    crossing = ok & (u > _EPS) & (v > _EPS) & (u + v < 1 - _EPS) & (t > _EPS) & (t < 1 - _EPS)
    n = np.cross(e1, e2)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    across = np.abs(np.einsum("pk,pk->p", n, d))  # the segment's extent along the normal
    depth = np.where(crossing, across * np.minimum(t, 1.0 - t), 0.0)
    return crossing, depth


def triangle_pairs_cross(points: np.ndarray, triangles: np.ndarray,
                         pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether triangles ``pairs[:, 0]`` and ``pairs[:, 1]`` cross (an edge of one pierces the other).

    Two non-coplanar triangles intersect exactly when one of their six edges crosses the other
    triangle; coplanar overlaps (zero volume, not a fold) are not counted.

    Returns:
        ``crossing (P,) bool`` and ``depth (P,)`` metres: the deepest of the piercing edges,
        measured at its shallower end (how far the one sheet passes through the other).
    """
    p = np.asarray(points, dtype=np.float64)
    tri = p[np.asarray(triangles, dtype=np.int64)]  # (F, 3, 3)
    hit = np.zeros(len(pairs), dtype=bool)
    depth = np.zeros(len(pairs))
    for first, second in ((0, 1), (1, 0)):
        a, b = tri[pairs[:, first]], tri[pairs[:, second]]
        for k in range(3):
            o = a[:, k]
            crossing, deep = _segments_cross(o, a[:, (k + 1) % 3] - o, b[:, 0], b[:, 1], b[:, 2])
            hit |= crossing
            depth = np.maximum(depth, deep)
    return hit, depth


def _share_a_vertex(triangles: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    a, b = triangles[pairs[:, 0]], triangles[pairs[:, 1]]
    return (a[:, :, None] == b[:, None, :]).any(axis=(1, 2))


#: Triangles up to this many times the median bounding radius are paired through one fixed-radius
#: search; larger ones (stretched by a fit) each search their own reach (a few per thousand).
_SMALL_RADIUS_FACTOR = 1.5


def _candidate_pairs(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """``(P, 2)`` triangle pairs ``i < j`` whose bounding spheres (about the centroid) overlap."""
    from scipy.spatial import cKDTree

    tri = points[triangles]
    centre = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
    # most triangles are near the mesh's edge length; those a fit stretched are handled apart
    small = _SMALL_RADIUS_FACTOR * float(np.median(radius)) if len(radius) else 0.0
    is_big = radius > small
    big = np.flatnonzero(is_big)
    # small against small: centroids within two small radii
    rest = np.flatnonzero(~is_big)
    tree = cKDTree(centre[rest])
    parts = [rest[tree.query_pairs(2.0 * small, output_type="ndarray")]]
    if len(big):  # each big one against the small ones within its reach (each such pair found once)
        found = tree.query_ball_point(centre[big], radius[big] + small, return_sorted=False)
        counts = np.fromiter(map(len, found), dtype=np.int64, count=len(found))
        others = np.fromiter(itertools.chain.from_iterable(found), dtype=np.int64, count=int(counts.sum()))
        parts.append(np.stack([np.repeat(big, counts), rest[others]], axis=1))
        bi, bj = np.triu_indices(len(big), k=1)  # big against big: every pair
        parts.append(np.stack([big[bi], big[bj]], axis=1))
    pairs = np.sort(np.concatenate(parts).reshape(-1, 2), axis=1)
    gap = np.linalg.norm(centre[pairs[:, 0]] - centre[pairs[:, 1]], axis=1)
    return pairs[gap <= radius[pairs[:, 0]] + radius[pairs[:, 1]]]


def self_intersections(points: np.ndarray, triangles: np.ndarray, *, min_depth: float = 0.0,
                       return_pairs: bool = False):
    """Crossing pairs of triangles of one mesh, triangles that share a vertex left out.

    A cKDTree over the triangles' bounding spheres finds the pairs that may touch (about
    15 per triangle on a garment), then :func:`triangle_pairs_cross` tests them exactly.
    About 40 ms for a 5k-vertex garment here.

    Args:
        points: ``(V, 3)`` metres.
        triangles: ``(F, 3) int64``.
        min_depth: metres: only crossings deeper than this count (:func:`triangle_pairs_cross`'s depth).
        return_pairs: also return the crossing pairs.

    Returns:
        The count, or ``(count, pairs (P, 2) int64)`` (``i < j``, sorted) with ``return_pairs``.
    """
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or triangles.ndim != 2 or triangles.shape[1] != 3:
        raise ShapeError(f"need points (V, 3) and triangles (F, 3), got {points.shape} and {triangles.shape}")
    pairs = _candidate_pairs(points, triangles) if len(triangles) > 1 else np.zeros((0, 2), dtype=np.int64)
    pairs = pairs[~_share_a_vertex(triangles, pairs)]
    hit, depth = triangle_pairs_cross(points, triangles, pairs)
    return _count(pairs[hit], depth[hit], min_depth, return_pairs)


def self_intersections_reference(points: np.ndarray, triangles: np.ndarray, *, min_depth: float = 0.0,
                                 return_pairs: bool = False):
    """:func:`self_intersections` by testing every pair of triangles: O(F²), for the tests."""
    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    found, depths = [], []
    for i in range(len(triangles) - 1):
        others = np.arange(i + 1, len(triangles))
        pairs = np.stack([np.full(len(others), i), others], axis=1)
        pairs = pairs[~_share_a_vertex(triangles, pairs)]
        hit, deep = triangle_pairs_cross(points, triangles, pairs)
        found.append(pairs[hit])
        depths.append(deep[hit])
    crossing = np.concatenate(found) if found else np.zeros((0, 2), dtype=np.int64)
    return _count(crossing, np.concatenate(depths) if depths else np.zeros(0), min_depth, return_pairs)


def _count(pairs: np.ndarray, depth: np.ndarray, min_depth: float, return_pairs: bool):
    keep = depth > min_depth
    if not return_pairs:
        return int(keep.sum())
    pairs = pairs[keep]
    return len(pairs), pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


# --- the check -----------------------------------------------------------------------------------

def check_fit(points: np.ndarray, triangles: np.ndarray, rest_xy: np.ndarray, *,
              reference: np.ndarray | None = None, reference_intersections: int | None = None,
              elastic: np.ndarray | None = None, edges: tuple[np.ndarray, np.ndarray] | None = None) -> FitCheck:
    """Check fitted garment ``points (V, 3)`` metres against its pattern and its template drape.

    Args:
        points: the fitted garment.
        triangles: ``(F, 3) int64``.
        rest_xy: ``(F, 3, 2)`` metres, the flat pattern (``ClothMesh.rest_xy``).
        reference: ``(V, 3)`` the template drape (``Garment.mesh.points``), whose own stretch is
            not counted as a tear; ``None``: tears are counted against the pattern alone.
        reference_intersections: the template drape's self-intersections, when known (computed
            from ``reference`` otherwise).
        elastic: vertex ids of an elastic band (a waistband, :func:`elastic_band`): edges touching
            them stretch around a larger body by design and are not counted as torn.
        edges: ``(edges, rest_length)`` of :func:`rest_edges`, when already known (per garment).

    Returns:
        A :class:`FitCheck`.
    """
    import time

    started = time.perf_counter()
    edges, rest = rest_edges(triangles, rest_xy) if edges is None else edges
    stretch = edge_stretch(points, edges, rest)
    base = np.zeros_like(stretch) if reference is None else np.maximum(edge_stretch(reference, edges, rest), 0.0)
    excess = stretch - base
    if elastic is not None and len(elastic):
        band = np.zeros(int(triangles.max()) + 1, dtype=bool)
        band[np.asarray(elastic, dtype=np.int64)] = True
        excess = np.where(band[edges[:, 0]] | band[edges[:, 1]], 0.0, excess)
    is_torn = excess > TEAR_STRETCH
    torn = int(np.count_nonzero(is_torn))
    crossings = self_intersections(points, triangles)
    if reference_intersections is None and reference is not None:
        reference_intersections = self_intersections(reference, triangles)
    allowed = (reference_intersections or 0) + int(CROSSINGS_ALLOWED_SHARE * len(triangles))
    return FitCheck(stretch_max=float(stretch.max()), stretch_p99=float(np.percentile(stretch, 99)),
                    over_share=float(np.mean(stretch > STRETCH_TOLERANCE)),
                    compressed_share=float(np.mean(stretch < -COMPRESSION_TOLERANCE)),
                    torn_edges=torn, tear_max=float(max(excess.max(), 0.0)),
                    torn_stretch_max=float(stretch[is_torn].max()) if torn else 0.0,
                    self_intersections=int(crossings), reference_intersections=reference_intersections,
                    intersections_allowed=allowed, passed=torn == 0 and crossings <= allowed,
                    seconds=time.perf_counter() - started)


# --- the bodies a garment's fit was trained on ---------------------------------------------------

#: Standard deviations of the wearers' distribution (``body.sample_wearer_shapes``, what
#: ``tools/train_garments.py`` drapes on) that count as trained: ±2 SD holds 95 % of them. The
#: correction's own ``shape_limit`` is the largest |β| drawn, one body on one side (β₀: 32 bodies
#: drew −0.98 … +0.45, stored as ±0.98); beyond 2 SD the training has a body or two, not a range.
TRAINED_SD = 2.0
#: Body measures each slot's fit depends on (:func:`body_measures`), named in a range warning.
SLOT_MEASURES = {
    "top": ("stature", "chest girth", "arm length"),
    "outer": ("stature", "chest girth", "arm length"),
    "bottom": ("stature", "hip girth", "leg length"),
    "full": ("stature", "chest girth", "hip girth", "arm length"),
    "feet": (),
}


@dataclass
class RangeCheck:
    """Whether a body is one the garment's learned fit was trained on.

    Attributes:
        in_range: every measure of the slot within the trained range.
        measures: ``{name: metres}`` of the body (the slot's :data:`SLOT_MEASURES`).
        ranges: ``{name: (low, high)}`` metres, the trained range of each.
        outside: the measures outside, in words: ``stature 2.05 m is outside the 1.54–1.92 m its
            fit was trained on``.
        shape_limit: ``(K,)`` the per-coefficient bound the learned correction is evaluated within.
        clipped: shape coefficients beyond that bound, in words (the fit's checks decide on them).
    """

    in_range: bool
    measures: dict
    ranges: dict
    outside: list
    shape_limit: np.ndarray
    clipped: list = field(default_factory=list)

    def figures(self) -> dict:
        return {"in_range": self.in_range, "outside": list(self.outside), "clipped": list(self.clipped),
                "measures_m": {k: round(v, 3) for k, v in self.measures.items()},
                "trained_m": {k: [round(lo, 3), round(hi, 3)] for k, (lo, hi) in self.ranges.items()}}


def body_measures(points: np.ndarray, triangles: np.ndarray, joint_names, rest_joints: np.ndarray) -> dict:
    """Rest-pose measures a garment's fit depends on, metres.

    ``stature`` (soles to crown), ``arm length`` (shoulder joint to wrist, left), ``leg length``
    (hip joint to the floor through knee and ankle, left), ``chest girth`` (half-way from the
    upper spine to the shoulder joints) and ``hip girth`` (at the hip joints): tape-measure
    girths of the body's section (``geometry.girth``).
    """
    from ..geometry import girth

    names = list(joint_names)
    joint = {name: np.asarray(rest_joints[names.index(name)], dtype=np.float64)
             for name in ("upperarm_l", "lowerarm_l", "hand_l", "thigh_l", "calf_l", "foot_l", "spine_03")}

    def length(*chain: str) -> float:
        return float(sum(np.linalg.norm(joint[b] - joint[a]) for a, b in zip(chain, chain[1:], strict=False)))

    chest_y = 0.5 * (joint["spine_03"][1] + joint["upperarm_l"][1])
    return {"stature": float(np.ptp(points[:, 1])),
            "arm length": length("upperarm_l", "lowerarm_l", "hand_l"),
            "leg length": length("thigh_l", "calf_l", "foot_l") + float(joint["foot_l"][1]),
            "chest girth": girth(points, triangles, chest_y),
            "hip girth": girth(points, triangles, float(joint["thigh_l"][1]))}


def _measures_of_shape(shape: tuple) -> dict:
    from .body import body_of_shape

    body = body_of_shape(np.asarray(shape, dtype=np.float64))
    return body_measures(body.points, body.triangles, body.joint_names, body.rest_joints)


def wearer_sigma(dims: int) -> np.ndarray:
    """``(dims,)``: spread of each shape coefficient among the wearers of one size (``sample_wearer_shapes``)."""
    from .body import STATURE_SIGMA

    sigma = np.ones(dims)
    sigma[:1] = STATURE_SIGMA
    return sigma


@functools.lru_cache(maxsize=8)
def _trained_ranges(limit: tuple) -> dict:
    """``{measure: (low, high)}`` over wearers within ``limit (K,)``: linear in β about the template.

    The measures are smooth in β; with the template's gradient (one body per coefficient, a
    step of 0.25σ) the range is the template's measure ± :data:`TRAINED_SD` of the wearers'
    spread of it, clipped where a coefficient's limit is nearer.
    """
    dims = len(limit)
    sigma = wearer_sigma(dims)
    base = _measures_of_shape(tuple(np.zeros(dims)))
    step = 0.25
    gradient = {name: np.zeros(dims) for name in base}
    for k in range(dims):
        beta = np.zeros(dims)
        beta[k] = step * sigma[k]
        moved = _measures_of_shape(tuple(beta))
        for name in base:
            gradient[name][k] = (moved[name] - base[name]) / beta[k]
    spread = np.minimum(TRAINED_SD * sigma, np.asarray(limit))  # each coefficient's reach, in β
    reach = {name: float(np.sqrt(np.sum((gradient[name] * spread) ** 2))) for name in base}
    return {name: (base[name] - reach[name], base[name] + reach[name]) for name in base}


def trained_shape_limit(shape_limit, dims: int) -> np.ndarray:
    """``(dims,)``: the per-coefficient bound within which a learned fit is trusted.

    The smaller of the correction's ``shape_limit`` (the largest |β| drawn) and :data:`TRAINED_SD`
    of the wearers' spread (``body.sample_wearer_shapes``).
    """
    limit = np.broadcast_to(np.asarray(shape_limit, dtype=np.float64), (dims,))
    return np.minimum(limit, TRAINED_SD * wearer_sigma(dims))


def check_range(garment_id: str, slot: str, shape_limit, shape: np.ndarray, measures: dict) -> RangeCheck:
    """Whether a body of ``shape (k,)`` and ``measures`` (:func:`body_measures`) is in a fit's trained range.

    Args:
        garment_id / slot: the garment (named in the messages) and its slot (:data:`SLOT_MEASURES`).
        shape_limit: the learned correction's ``shape_limit`` (``DrapeCorrection.shape_limit``).
        shape: the body's shape coefficients.
        measures: the body's measures.
    """
    shape = np.asarray(shape, dtype=np.float64).ravel()
    dims = int(np.size(shape_limit)) if np.ndim(shape_limit) else max(len(shape), 1)
    limit = trained_shape_limit(shape_limit, dims)
    ranges = _trained_ranges(tuple(float(v) for v in limit))
    names = SLOT_MEASURES.get(slot, ("stature",))
    outside = []
    for name in names:
        low, high = ranges[name]
        value = measures[name]
        if not low <= value <= high:
            outside.append(f"{name} {value:.2f} m is outside the {low:.2f}–{high:.2f} m its fit was trained on")
    # coefficients beyond the trained bound, with every measure in range: the correction is evaluated
    # at the bound (never extrapolated) and the fit's own checks decide; a drape is not called for
    # (a photo's avatar has 32 coefficients, the correction learns 10: all of them would drape)
    clipped = [f"shape coefficient {k} = {shape[k]:.2f} is beyond the ±{limit[k]:.2f} its fit was trained on "
               "(its correction is taken at the bound)"
               for k in range(min(dims, len(shape))) if abs(shape[k]) > limit[k] + 1e-9]
    return RangeCheck(in_range=not outside, measures={n: measures[n] for n in names},
                      ranges={n: ranges[n] for n in names}, outside=outside, shape_limit=limit, clipped=clipped)
