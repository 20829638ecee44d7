"""Shoes (slot ``feet``): a catalogue shoe carried rigidly onto any open-body avatar's feet, out of the skin.

A catalogue shoe (``catalog/shoes*``, derived by ``tools/derive_shoes.py`` from
MakeHuman's CC0 shoe proxies) is a pair, both shoes in one mesh, sitting on the
template body's feet in its rest pose. Fitting it to another body:

1. **per-foot affine**: each shoe (left: x > 0, the character faces +z) is moved by
   the least-squares affine map taking the template's foot vertices (skin weight on
   ``foot_*`` and ``ball_*`` ≥ :data:`FOOT_WEIGHT`) to the same vertices of the body's
   shape (:func:`~fiton_usd.garments.body.model_body`: open-body's topology, which
   a stitched head does not change at the feet). A shoe is stiff: an affine map
   follows the foot's length, width, height and splay, and keeps the sole flat and
   the shoe's shape, where a surface binding would ripple with the skin.
2. **push-out**: shoe points less than :data:`SHOE_CLEARANCE` outside the avatar's own
   skin are moved out along its normal (MakeHuman hides the foot under a shoe, so
   its proxies cut the skin by up to 1 cm at the toes and heel).
3. **cover**: the skin must not show through the shoe either: a shoe's quads are
   coarser than the toes, which poke through between its vertices. Skin points below
   the collar (:func:`collar_heights`) that are outside the shoe's surface, or within
   the clearance of it, push the shoe points around them out along the shoe's normal
   (:func:`cover_skin`).
4. **skin weights** from the avatar's skin (:func:`~fiton_usd.garments.skinning.transfer_weights`):
   the sole and toe box follow ``foot``/``ball``, the collar the ankle.
5. **ground contact**: the shoe's lowest point lies the sole's thickness below the
   bare foot, which stands on y = 0. The avatar must be raised by that much for the
   soles to rest on the floor: ``FittedGarment.figures["floor_lift_m"]`` (≥ 0), which the
   look authors as a translate on the avatar's ``Character`` SkelRoot in the ``feet``
   variant (:mod:`fiton_usd.usd.look`). The fitted points themselves stay in the
   avatar's skeleton space, like every garment's.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..errors import InputError
from ._types import BodySurface, FittedGarment, Garment
from .body import TEMPLATE_MODEL, model_body, template_body

log = logging.getLogger(__name__)

__all__ = ["SHOE_SLOT", "SHOE_METHOD", "FOOT_JOINTS", "FOOT_WEIGHT", "SHOE_CLEARANCE", "fit_shoe", "foot_vertices",
           "foot_affine", "place_on_feet", "shoe_sides", "floor_lift", "collar_heights", "ray_hits", "skin_showing",
           "cover_skin", "settle_on_skin"]

#: The look slot shoes fill.
SHOE_SLOT = "feet"
#: ``FittedGarment.method`` of a fitted shoe.
SHOE_METHOD = "rigid"
#: Joints of each foot (``l``: the avatar's left, +x): the ankle's ``foot`` and the toes' ``ball``.
FOOT_JOINTS = {"l": ("foot_l", "ball_l"), "r": ("foot_r", "ball_r")}
#: A body vertex is part of a foot when its weights on :data:`FOOT_JOINTS` sum to at least this
#: (open-body: 1,057 vertices per foot, heel to toes, ankle bone below the calf's share).
FOOT_WEIGHT = 0.5
#: m a shoe is pushed out of the skin to: the garment fit's collision clearance
#: (``fit.COLLISION_CLEARANCE``), so posed skinning error (≤ 1 mm at the ankle) stays outside.
SHOE_CLEARANCE = 0.002
#: Push-out passes: the collider's normals are approximate near the toes' creases; a second pass
#: catches what the first left (a third changed no shoe of the catalogue).
PUSH_OUT_PASSES = 2
#: m: skin points this far below the collar's local height, or lower, are under the shoe and must
#: not show through it (the collar's rim itself stands off the ankle).
COLLAR_MARGIN = 0.005
#: m: a skin point showing through moves the shoe points within this of it (falloff to 0 at the
#: radius): about one quad of a MakeHuman shoe at the toes.
COVER_RADIUS = 0.015
#: m: skin points farther than this from the shoe are not under it (in the shoe's cavity, the
#: toes are at most 1 cm from the sole or the toe box).
COVER_REACH = 0.015
#: Cover passes: each moves the shoe by at most the deepest poke's need. On the catalogue's shoes
#: (default, tall, short and heavy bodies) 50-130 skin points show before, 4-10 after four passes,
#: 2-4 after six, none by more than 1 mm.
COVER_PASSES = 6
#: m: a skin point under the shoe shows when the ray along its normal leaves the shoe without
#: crossing it within this (the shoe's cavity is at most 4 cm across the toes; a poke's ray
#: crosses nothing): the shoe's sole and its insole face the foot like its lining, so which side
#: of the nearest face a point lies on does not tell.
COVER_RAY_LENGTH = 0.05
#: Shoe points move only where their normal agrees with the shoe's normal at the poke by at
#: least this cosine (the sole is not pushed down by a toe poking through the toe box).
COVER_NORMAL_COSINE = 0.3


def foot_vertices(body: BodySurface, side: str, *, threshold: float = FOOT_WEIGHT) -> np.ndarray:
    """``(n,) int64`` vertices of ``body`` whose skin weights on the ``side`` foot's joints sum to ≥ ``threshold``.

    Raises:
        InputError: an unknown side, or a skeleton without the foot joints (named).
    """
    if side not in FOOT_JOINTS:
        raise InputError(f"foot side {side!r}: choose one of {', '.join(FOOT_JOINTS)}")
    names = list(body.joint_names)
    missing = [j for j in FOOT_JOINTS[side] if j not in names]
    if missing:
        raise InputError(f"body {body.model!r} has no joint {', '.join(map(repr, missing))}: shoes need "
                         f"{TEMPLATE_MODEL}'s skeleton ({', '.join(j for js in FOOT_JOINTS.values() for j in js)})")
    ids = np.array([names.index(j) for j in FOOT_JOINTS[side]])
    idx, w = np.asarray(body.joint_indices), np.asarray(body.joint_weights, dtype=np.float64)
    share = np.where(np.isin(idx, ids), w, 0.0).sum(axis=1)
    return np.flatnonzero(share >= threshold)


def foot_affine(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(4, 3) float64`` least-squares affine map ``[p, 1] @ M ≈ q`` taking ``source (n, 3)`` to ``target (n, 3)``.

    Centred on the source's centroid before solving, so the linear part is not traded
    against the translation.

    Raises:
        InputError: fewer than 4 point pairs, or arrays of different shapes.
    """
    source, target = np.asarray(source, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if source.shape != target.shape or source.ndim != 2 or source.shape[1] != 3 or len(source) < 4:
        raise InputError(f"an affine foot map needs two matching (n >= 4, 3) point sets, got {source.shape} "
                         f"and {target.shape}")
    c_src, c_tgt = source.mean(axis=0), target.mean(axis=0)
    linear, *_ = np.linalg.lstsq(source - c_src, target - c_tgt, rcond=None)  # (3, 3), row-vector convention
    return np.vstack([linear, c_tgt - c_src @ linear])


def shoe_sides(points: np.ndarray) -> dict[str, np.ndarray]:
    """Each shoe's points of a pair ``points (N, 3)``: ``{"l": x > 0, "r": x <= 0}`` as ``(N,) bool`` masks."""
    left = np.asarray(points)[:, 0] > 0.0
    return {"l": left, "r": ~left}


def place_on_feet(points: np.ndarray, source_body: BodySurface, target_body: BodySurface) -> np.ndarray:
    """A pair of shoes ``points (N, 3)`` metres on ``source_body``'s feet, carried onto ``target_body``'s.

    Both bodies of one topology (vertex ids correspond). Each shoe moves by its
    :func:`foot_affine` fitted on :func:`foot_vertices` of the source.

    Returns:
        ``(N, 3) float64`` metres.
    """
    points = np.asarray(points, dtype=np.float64)
    out = points.copy()
    for side, mask in shoe_sides(points).items():
        feet = foot_vertices(source_body, side)
        m = foot_affine(source_body.points[feet], target_body.points[feet])
        out[mask] = points[mask] @ m[:3] + m[3]
    return out


def collar_heights(points: np.ndarray, triangles: np.ndarray, query: np.ndarray) -> np.ndarray:
    """``(Q,) float64`` metres: the collar's height over each ``query (Q, 3)`` point, from its nearest rim point.

    The collar is the boundary of each shoe's largest connected piece (laces and eyelets are
    pieces of their own); the nearest of its points is found in the floor plane (x, z), on
    the query point's side.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    points, triangles = np.asarray(points, dtype=np.float64), np.asarray(triangles, dtype=np.int64)
    query = np.asarray(query, dtype=np.float64)
    edges = np.sort(triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    rim = np.zeros(len(points), dtype=bool)
    rim[unique[counts == 1].ravel()] = True
    n = len(points)
    _, piece = connected_components(coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)),
                                    directed=False)
    out = np.full(len(query), -np.inf)  # a side without a rim covers nothing
    query_sides = shoe_sides(query)
    for side, mask in shoe_sides(points).items():
        if not mask.any():
            continue
        largest = np.bincount(piece[mask]).argmax()
        collar = np.flatnonzero(rim & mask & (piece == largest))
        if not len(collar):
            continue
        _, nearest = cKDTree(points[collar][:, [0, 2]]).query(query[query_sides[side]][:, [0, 2]])
        out[query_sides[side]] = points[collar[nearest], 1]
    return out


def ray_hits(origins: np.ndarray, directions: np.ndarray, points: np.ndarray, triangles: np.ndarray, *,
             length: float, chunk: int = 128) -> np.ndarray:
    """``(R,) int64``: how many triangles each ray crosses within ``length`` metres (Möller–Trumbore).

    Args:
        origins, directions: ``(R, 3)``; directions of unit length.
        points: ``(N, 3)`` metres; ``triangles (T, 3)``.
    """
    origins, directions = np.asarray(origins, dtype=np.float64), np.asarray(directions, dtype=np.float64)
    corners = np.asarray(points, dtype=np.float64)[np.asarray(triangles, dtype=np.int64)]
    a, e1, e2 = corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    out = np.zeros(len(origins), dtype=np.int64)
    for start in range(0, len(origins), chunk):
        o, d = origins[start:start + chunk], directions[start:start + chunk]
        # only the triangles whose box meets the chunk's segments' box
        box_lo = np.minimum(o, o + length * d).min(axis=0)
        box_hi = np.maximum(o, o + length * d).max(axis=0)
        near = np.flatnonzero(np.all(hi >= box_lo, axis=1) & np.all(lo <= box_hi, axis=1))
        if not len(near):
            continue
        o, d = o[:, None], d[:, None]
        pv = np.cross(d, e2[near][None])
        det = np.einsum("rtd,td->rt", pv, e1[near])
        inv = 1.0 / np.where(np.abs(det) < 1e-14, np.inf, det)
        tv = o - a[near][None]
        u = np.einsum("rtd,rtd->rt", tv, pv) * inv
        qv = np.cross(tv, e1[near][None])
        v = np.einsum("rtd,rtd->rt", np.broadcast_to(d, qv.shape), qv) * inv
        t = np.einsum("td,rtd->rt", e2[near], qv) * inv
        out[start:start + chunk] = ((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6) & (t < length)).sum(axis=1)
    return out


def skin_showing(points: np.ndarray, triangles: np.ndarray, skin: np.ndarray, skin_triangles: np.ndarray, *,
                 clearance: float = SHOE_CLEARANCE, reach: float = COVER_REACH,
                 collar_margin: float = COLLAR_MARGIN, candidates: np.ndarray | None = None):
    """The skin points under a shoe that show through it, or lie within ``clearance`` under its surface.

    A skin point is under the shoe when it lies below the collar (:func:`collar_heights`) within
    ``reach`` of the shoe; it shows when it is outside the nearest shoe face (or within
    ``clearance`` inside it) and the ray along the skin's normal crosses no shoe face within
    :data:`COVER_RAY_LENGTH`.

    Args:
        points: ``(N, 3)`` metres, the shoes; ``triangles (T, 3)`` wound outwards (away from the foot).
        skin: ``(S, 3)`` metres, the skin's points; ``skin_triangles (F, 3)`` wound outwards.
        candidates: ``(C,) int64`` skin points to look at (default: all).

    Returns:
        ``(ids (P,) int64`` into ``skin``, ``need (P,) float64`` metres the shoe must move out there to
        be ``clearance`` outside the point, ``normal (P, 3)`` the shoe's unit normal at its closest point).
    """
    from .skinning import closest_points, vertex_normals

    points, skin = np.asarray(points, dtype=np.float64), np.asarray(skin, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    # only the skin near the shoe and below its collar is under it
    near = np.arange(len(skin)) if candidates is None else np.asarray(candidates, dtype=np.int64)
    box = skin[near]
    near = near[(box[:, 1] < points[:, 1].max()) & np.all(box >= points.min(axis=0) - reach, axis=1)
                & np.all(box <= points.max(axis=0) + reach, axis=1)]
    near = near[skin[near, 1] < collar_heights(points, triangles, skin[near]) - collar_margin]
    tri, bary, _, closest = closest_points(skin[near], points, triangles, max_distance=reach)
    found = tri >= 0
    near, bary, closest, tri = near[found], bary[found], closest[found], tri[found]
    normal = np.einsum("nc,ncd->nd", bary, vertex_normals(points, triangles)[triangles[tri]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    side = np.einsum("nd,nd->n", skin[near] - closest, normal)  # > 0: the skin is outside the shoe
    showing = side > -clearance
    near, side, normal = near[showing], side[showing], normal[showing]
    skin_normal = vertex_normals(skin, skin_triangles)[near]
    escapes = ray_hits(skin[near], skin_normal, points, triangles, length=COVER_RAY_LENGTH) == 0
    return near[escapes], side[escapes] + clearance, normal[escapes]


def cover_skin(points: np.ndarray, triangles: np.ndarray, skin: np.ndarray, skin_triangles: np.ndarray, *,
               clearance: float = SHOE_CLEARANCE, radius: float = COVER_RADIUS,
               passes: int = COVER_PASSES) -> tuple[np.ndarray, int]:
    """Move a shoe's points out until no skin under it shows through (:func:`skin_showing`).

    Each pass moves every shoe point within ``radius`` of a showing skin point along the shoe's
    own normal by that point's need, scaled by ``1 − distance / radius`` (the largest such move
    wins), where the shoe's normal there agrees with the normal at the poke. Only the first
    pass and the final count look at all the skin; the passes between look within two radii
    of the last pass's pokes (the shoe moved nowhere else).

    Args:
        points: ``(N, 3)`` metres; ``triangles (T, 3)`` wound outwards.
        skin: ``(S, 3)`` metres; ``skin_triangles (F, 3)`` wound outwards.

    Returns:
        ``(points (N, 3) float64``, skin points still showing after the last pass``)``.
    """
    from scipy.spatial import cKDTree

    from .skinning import vertex_normals

    points = np.array(points, dtype=np.float64)
    skin = np.asarray(skin, dtype=np.float64)
    skin_tree, candidates = cKDTree(skin), None
    for _ in range(passes):
        ids, need, normal = skin_showing(points, triangles, skin, skin_triangles, clearance=clearance,
                                         candidates=candidates)
        if not len(ids):
            break
        shoe_normal = vertex_normals(points, triangles)
        pokes = cKDTree(skin[ids])
        move = np.zeros(len(points))
        reached = np.flatnonzero(np.isfinite(pokes.query(points, distance_upper_bound=radius)[0]))
        for v, found in zip(reached, pokes.query_ball_point(points[reached], radius), strict=True):
            if found:
                found = np.asarray(found)
                falloff = 1.0 - np.linalg.norm(skin[ids[found]] - points[v], axis=1) / radius
                agree = normal[found] @ shoe_normal[v] >= COVER_NORMAL_COSINE
                move[v] = np.max(np.where(agree, np.clip(falloff, 0.0, 1.0) * need[found], 0.0))
        points += move[:, None] * shoe_normal
        candidates = np.unique(np.concatenate(skin_tree.query_ball_point(skin[ids], 2 * radius)).astype(np.int64))
    return points, len(skin_showing(points, triangles, skin, skin_triangles, clearance=0.0)[0])


def settle_on_skin(points: np.ndarray, triangles: np.ndarray, body: BodySurface, *,
                   clearance: float = SHOE_CLEARANCE, collider=None) -> tuple[np.ndarray, int]:
    """A placed shoe pair out of ``body``'s skin, and the skin out of sight under it (steps 2 and 3 above).

    Args:
        points: ``(N, 3)`` metres on the body's feet; ``triangles (T, 3)`` wound outwards.
        body: the skin (its own points and triangles, any topology).
        collider: a ``collision.BodyCollider`` of the skin, if already built.

    Returns:
        ``(points (N, 3) float64``, skin points still showing: :func:`cover_skin`).
    """
    from .collision import BodyCollider, push_out

    if collider is None:
        collider = BodyCollider(np.asarray(body.points, dtype=np.float64), np.asarray(body.triangles, dtype=np.int64))
    for _ in range(PUSH_OUT_PASSES):
        points = push_out(points, collider, clearance)
    points, showing = cover_skin(points, triangles, body.points, body.triangles, clearance=clearance)
    # covering moves points along the shoe's normals, a few of them into the skin where it curves
    return push_out(points, collider, clearance), showing


def floor_lift(points: np.ndarray) -> float:
    """Metres (≥ 0) the avatar rises so the shoes' lowest point ``points (N, 3)`` is on y = 0."""
    return max(0.0, -float(np.asarray(points)[:, 1].min()))


def fit_shoe(garment: Garment, body: BodySurface, *, clearance: float = SHOE_CLEARANCE) -> FittedGarment:
    """Fit a catalogue shoe pair to ``body`` (rest pose), skin it, and measure the lift onto its soles.

    Args:
        garment: a ``feet`` garment (``catalog/shoes*``), on the template body's feet.
        body: the avatar's body (``usd.look.read_body`` or ``body.body_of_shape``), an open-body
            avatar (a stitched head is fine: the feet are the body model's).
        clearance: metres the shoe is pushed out of the skin to.

    Returns:
        :class:`FittedGarment`, points ``(V, 3) float32`` metres in the avatar's skeleton space
        (soles below y = 0), method :data:`SHOE_METHOD`, figures: ``floor_lift_m`` (the avatar's
        rise for its soles to stand on y = 0), ``inside_share`` (vertices more than 1 mm inside the
        skin), ``skin_showing`` (skin points under the shoe still outside it), ``fit_seconds``,
        ``seconds``, ``method``.

    Raises:
        InputError: a garment of another slot; a body that is not an open-body avatar (named).
    """
    from .collision import BodyCollider
    from .fit import inside_fraction
    from .skinning import transfer_weights

    gid = garment.info.id
    if garment.info.slot != SHOE_SLOT:
        raise InputError(f"garment {gid!r} fills slot {garment.info.slot!r}, not {SHOE_SLOT!r}: fit it with "
                         "garments.fit.fit_garment")
    if not clearance >= 0:
        raise InputError(f"shoe clearance must be >= 0 metres, got {clearance!r}")
    started = time.perf_counter()
    shaped = model_body(body)
    if shaped is None:
        raise InputError(f"shoe {gid!r} is fitted to the feet of an {TEMPLATE_MODEL} avatar; this avatar's body "
                         f"model is {body.model!r}: build the avatar with --model {TEMPLATE_MODEL}, or dress it "
                         "without the feet slot")
    # 1. each shoe follows its foot's affine map, template -> this shape
    points = place_on_feet(garment.mesh.points, template_body(), shaped)
    # 2.-3. out of the avatar's own skin (its vertex ids may differ from the model's: a stitched head)
    collider = BodyCollider(np.asarray(body.points, dtype=np.float64), np.asarray(body.triangles, dtype=np.int64))
    points, showing = settle_on_skin(points, garment.mesh.triangles, body, clearance=clearance, collider=collider)
    fit_seconds = time.perf_counter() - started
    # 4. skin weights from the foot and ankle
    indices, weights = transfer_weights(points, garment.mesh.triangles, body)
    # 5. the rise that puts the soles, not the bare feet, on the floor
    lift = floor_lift(points)
    figures = {"fit_seconds": fit_seconds, "inside_share": inside_fraction(points, collider),
               "floor_lift_m": lift, "skin_showing": showing, "method": SHOE_METHOD}
    figures["seconds"] = time.perf_counter() - started
    log.info("fitted shoe %s in %.2f s: lift %.1f mm, %.2f%% inside", gid, figures["seconds"], 1e3 * lift,
             100 * figures["inside_share"])
    return FittedGarment(garment=garment, points=points.astype(np.float32), joint_indices=indices,
                         joint_weights=weights, joint_names=tuple(body.joint_names), method=SHOE_METHOD,
                         figures=figures)
