"""Hair strands grown on a body from a catalogue style's shell, and kept outside the body in every pose.

:func:`grow_strands` makes a style's strands on one body shape, in its rest pose:

1. **Roots** on the scalp triangles under the style's shell (catalogue data), area-weighted,
   as barycentric points of body triangles: exactly on the body's surface. A root lies inside a
   triangle only when its three corners share their skin weights (most of the crown: the head
   joint alone); on the nape, where the body blends the head into the neck, a root sits on a
   vertex. Either way the root, skinned with the body's own weights, stays on the skinned
   surface in every pose (linear blend skinning of an interior point equals the point of the
   skinned corners only when the corners' weights agree).
2. **Guide strands** grow from their roots step by step: off the scalp along its normal up to the
   shell (the style's outer layer), then along it: gravity pulls each strand down, the shell's
   points hold it to the style's surface, a combing direction away from the crown's whorl gives
   the crown a flow, and big styles (an afro) push outwards. Every step is kept outside the body
   (:data:`~fiton_usd.hair.constants.HAIR_CLEARANCE_M`). A strand ends where the shell does
   (no shell point within :data:`~fiton_usd.hair.constants.SHELL_REACH_M`): its far edge.
3. **Children** around the guides: each child root (sampled like the guides') takes the
   inverse-distance blend of its three nearest guides' shapes (relative to their roots), with
   a seeded, smooth jitter growing towards the tip, and is pushed outside the body again.
4. Each strand is resampled to a fixed number of control points; widths taper root to tip;
   colours run from the root colour to a lighter tip; every point of a strand carries its root's
   skin weights (the head joint, blended with the neck only near the nape as the body's own
   weights are there).

Eyebrows and eyelashes are short strands on their shells: brow hairs lie on the skin under the
brow shell pointing outwards from the nose; lashes run from the lid edge (the shell's edge
nearest the body) to the shell's far edge with an upward curl.

The basis is **B-spline** (``bspline``: USD ``BasisCurves`` with ``basis = "bspline"``, Mitsuba's
``bsplinecurve``): control points give smooth, C2 strands with few points (12 per head hair), and
Mitsuba intersects B-spline curves natively; a cubic B-spline does not pass through its control
points, so each strand's first control point is repeated (three equal points pin the curve to
the root; roots stay exactly on the scalp).

:func:`settle` poses strands with the body (linear blend skinning) and pushes points that
entered the head or shoulders back out along the body's normal; roots stay on the scalp.
Everything is deterministic for a seed.
"""

from __future__ import annotations

import logging
import os

import numpy as np

from ..errors import InputError, ShapeError
from . import constants as C
from ._face import clear_face, face_zone, hold_outside
from ._surface import barycentric_points
from ._types import HairColour, HairStrands, HairStyle
from .catalog import DEFAULT_EYEBROWS, check_topology, load_binding, load_style, rest_vertices, shell

log = logging.getLogger(__name__)

__all__ = ["grow_strands", "settle", "skin_strands", "skinning_transforms", "ROOT_REPEATS"]

#: Copies of the root at the start of each bspline strand (a cubic B-spline starts at its root
#: only when its first three control points coincide).
ROOT_REPEATS = 3
#: Roots sit where the body is skinned to these joints alone: the hair follows the head, and the
#: neck near the nape (the body's own weights there).
ROOT_JOINTS = ("head", "neck_01")
#: How the step direction is mixed per volume class: (inertia, gravity, outward push).
_FLOW = {"flat": (0.6, 0.5, 0.04), "full": (0.6, 0.42, 0.1), "big": (0.55, 0.12, 0.45)}
#: Pull towards the shell's local points per metre of distance (1 cm off: 0.35 of a step's direction).
_SHELL_PULL_PER_M = 35.0
#: Weight of the combing direction (away from the whorl) while a strand is within 12 cm of its root.
_COMB = 0.3
#: Child jitter: root-to-tip amplitude, metres, and how fast it grows along the strand (t ** power).
_JITTER_M = {"flat": 0.004, "full": 0.006, "big": 0.012}
_JITTER_POWER = 1.3


def _rng(seed: int, style_id: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), *style_id.encode()])


# ----------------------------------------------------------------------------------------- roots
def _root_sampler(body: np.ndarray, triangles: np.ndarray, weights: np.ndarray, allowed: np.ndarray):
    """Area-weighted sampling of roots on ``triangles (R, 3)`` (vertex ids) of the body ``(V, 3)``.

    Only triangles whose corners are skinned to the ``allowed`` joints alone (the head and the neck)
    take roots. Returns a function ``(rng, n) -> (vertex_ids (n, 3), barycentric (n, 3))``; on a
    triangle whose corners' skin weights differ, the root is its corner nearest the sample.
    """
    others = np.delete(weights, allowed, axis=1).max(axis=1) if weights.shape[1] > len(allowed) else None
    if others is not None:
        triangles = triangles[(others[triangles] <= 1e-6).all(axis=1)]
    if len(triangles) == 0:
        raise InputError("no scalp triangle of this body is skinned to the head and neck alone")
    corners = body[triangles]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    prob = area / area.sum()
    w = weights[triangles]  # (R, 3, J)
    uniform = np.abs(w - w[:, :1]).max(axis=(1, 2)) <= C.ROOT_WEIGHT_SPREAD

    def sample(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        tri = rng.choice(len(triangles), size=n, p=prob)
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        bary = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
        snap = ~uniform[tri]
        one_hot = np.eye(3)[np.argmax(bary, axis=1)]
        bary = np.where(snap[:, None], one_hot, bary)
        return triangles[tri], bary

    return sample, float(uniform.mean())


def _vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    from ..garments.collision import _vertex_normals as normals

    return normals(vertices, triangles)


def _collider(body: np.ndarray, triangles: np.ndarray, box_low: np.ndarray, box_high: np.ndarray):
    """A :class:`~fiton_usd.garments.collision.BodyCollider` over the body's triangles near a box (the hair)."""
    from ..garments.collision import BodyCollider

    # the whole body: a part of it would give points near a cut the wrong side
    return BodyCollider(body, triangles, candidates=6)


#: How far one push-out pass may move a point beyond its box (it moves to the clearance from the skin,
#: which the box's reach already allows; a margin for points pushed out of a crease).
_PASS_GROWTH_M = 5e-3


def _push_out_exact(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, normals: np.ndarray,
                    clearance: float) -> np.ndarray:
    """Points nearer the body than ``clearance`` (or inside) moved out to it along the body's normal.

    The closest points are exact (:func:`fiton_usd.garments.skinning.closest_points`); the side comes
    from the barycentric vertex normal there. Points farther than the clearance are not looked at.
    """
    from ..garments.skinning import closest_points

    out = np.array(points, dtype=np.float64)
    todo = np.arange(len(out))
    if len(out) == 0:
        return out
    # only triangles whose boxes reach the points' box (grown by the reach) can be within reach: a search
    # tree over them, not over the whole body, is what six passes per style rebuild
    reach = clearance + 1e-3 + _PASS_GROWTH_M
    corners = np.asarray(vertices, dtype=np.float64)[np.asarray(triangles)]
    lo, hi = out.min(axis=0) - reach, out.max(axis=0) + reach
    near = ((corners.max(axis=1) >= lo) & (corners.min(axis=1) <= hi)).all(axis=1)
    if not near.any():
        return out
    triangles = np.asarray(triangles)[near]
    # a point pushed off one triangle can come near another in a crease (behind the ears): a few passes
    for _ in range(6):
        tri, bary, dist, closest = closest_points(out[todo], vertices, triangles, max_distance=clearance + 1e-3)
        hit = tri >= 0
        n = np.einsum("nk,nkd->nd", bary[hit], normals[triangles[tri[hit]]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        side = np.einsum("nd,nd->n", out[todo[hit]] - closest[hit], n)
        signed = np.where(side < 0, -dist[hit], dist[hit])
        move = signed < clearance * 0.999
        ids = todo[hit][move]
        if len(ids) == 0:
            break
        out[ids] = closest[hit][move] + n[move] * clearance
        todo = ids
    return out


def _push_out(points: np.ndarray, collider, clearance: float) -> np.ndarray:
    if len(points) == 0:
        return points
    near = collider.near(points, clearance + 0.02)
    if not near.any():
        return points
    out = points.copy()
    distance, normal, _ = collider.signed_distance(points[near])
    depth = np.maximum(clearance - distance, 0.0)
    out[near] += depth[:, None] * normal
    return out


# ----------------------------------------------------------------------------------------- guides
def _grow_guides(roots: np.ndarray, normals: np.ndarray, shell_points: np.ndarray, collider, *, volume: str,
                 whorl: np.ndarray, max_length: float, step: float = C.GROW_STEP_M) -> list[np.ndarray]:
    """Grow guide polylines from ``roots (G, 3)`` with scalp ``normals (G, 3)`` through the shell points."""
    from scipy.spatial import cKDTree

    tree = cKDTree(shell_points)
    inertia, gravity_w, outward_w = _FLOW[volume]
    gravity = np.array([0.0, -1.0, 0.0])
    g = len(roots)
    p = roots + normals * C.HAIR_CLEARANCE_M
    d = normals.copy()
    # the shell above each root: where its lift ends
    lift_to, _ = tree.query(roots, k=1)
    paths = [[roots[i].copy(), p[i].copy()] for i in range(g)]
    length = np.full(g, C.HAIR_CLEARANCE_M)
    lifted = np.zeros(g, bool)
    active = np.ones(g, bool)
    max_steps = int(np.ceil(max_length / step))
    for _ in range(max_steps):
        idx = np.nonzero(active)[0]
        if len(idx) == 0:
            break
        pi, di = p[idx], d[idx]
        dist, near = tree.query(pi, k=8)
        local = shell_points[near].mean(axis=1)
        gap = dist[:, 0]
        lifted[idx] |= gap < 0.5 * C.SHELL_REACH_M
        up = lifted[idx]
        # body normal at the point: outward push of big styles, and the lift
        _, body_normal, _ = collider.signed_distance(pi)
        towards = local - pi
        towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-9)
        comb = pi - whorl
        comb -= np.einsum("ni,ni->n", comb, body_normal)[:, None] * body_normal
        comb /= np.maximum(np.linalg.norm(comb, axis=1, keepdims=True), 1e-9)
        combing = (length[idx] < 0.12)[:, None] * _COMB * comb
        pull = np.minimum(gap * _SHELL_PULL_PER_M, 1.0)[:, None] * towards
        lift_dir = body_normal + 0.8 * towards + 0.2 * gravity + combing
        fall_dir = inertia * di + gravity_w * gravity + outward_w * body_normal + pull + combing
        new_d = np.where(up[:, None], fall_dir, lift_dir)
        new_d /= np.maximum(np.linalg.norm(new_d, axis=1, keepdims=True), 1e-9)
        new_p = _push_out(pi + step * new_d, collider, C.HAIR_CLEARANCE_M)
        moved = np.linalg.norm(new_p - pi, axis=1)
        new_gap, _ = tree.query(new_p, k=1)
        # a strand ends past the shell's far edge, when it cannot lift to a shell, or when stuck
        off_shell = up & (new_gap > C.SHELL_REACH_M)
        no_shell = ~up & (length[idx] > lift_to[idx] + C.SHELL_REACH_M)
        stuck = moved < 0.25 * step
        stop = off_shell | no_shell | stuck | (length[idx] + moved > max_length)
        keep = ~stop
        for i, q in zip(idx[keep], new_p[keep], strict=True):
            paths[i].append(q)
        p[idx[keep]] = new_p[keep]
        d[idx[keep]] = (new_p[keep] - pi[keep]) / moved[keep, None]
        length[idx[keep]] += moved[keep]
        active[idx[stop]] = False
    return [np.asarray(path) for path in paths]


def _resample(path: np.ndarray, n: int, min_length: float, normal: np.ndarray) -> np.ndarray:
    """``(n, 3)`` points evenly spaced by arc length along a polyline (a stub along ``normal`` if too short)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    total = seg.sum()
    if total < min_length:
        path = np.stack([path[0], path[0] + normal * min_length])
        seg = np.array([min_length])
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, path[:, k]) for k in range(3)], axis=1)


# ----------------------------------------------------------------------------------------- growing
def grow_strands(style: HairStyle | str, model, shape=None, *, colour: HairColour | None = None,
                 density: float = 1.0, seed: int = 0, catalog: str | os.PathLike | None = None,
                 clear_of_body: bool = True) -> HairStrands:
    """A style's strands on a body shape, in the rest pose, skinned to the body's skeleton.

    Args:
        style: a :class:`HairStyle` or catalogue id (hair, eyebrows or eyelashes).
        model: the body model (the open body: the catalogue's bindings are of its topology).
        shape: ``(k,)`` shape coefficients (``None``: the template).
        colour: the hair colour (``None``: :class:`HairColour`'s default dark brown).
        density: strands relative to the catalogue's default (0.05-4): 1 gives about 14k head
            strands (1,200 guides, 11 children each, times the style's coverage), 500 brow and
            240 lash strands.
        seed: the random seed (same inputs and seed, same strands).
        clear_of_body: push every point but the roots out of the body to the clearance (False for
            strands about to be carried onto another skin, which pushes them out of that one:
            :func:`fiton_usd.hair.transfer.carry_onto_surface`).

    Returns:
        :class:`HairStrands`: ``points (N, 3) float32`` metres, ``counts``, ``widths``, ``colours``,
        ``guides``, ``joint_indices``/``joint_weights`` (indices into ``model.joint_names``), basis
        ``bspline``.

    Raises:
        InputError: an unknown style, a density out of range, or a body model whose topology is not
            the catalogue binding's.
    """
    style = load_style(style, catalog) if isinstance(style, str) else style
    if not 0.05 <= float(density) <= 4.0:
        raise InputError(f"density must be within 0.05-4 (1 is the catalogue's default), got {density!r}")
    colour = colour or HairColour()
    binding = load_binding(style, catalog)
    check_topology(binding, model)
    body = rest_vertices(model, shape)
    rng = _rng(seed, style.id)
    weights = np.asarray(model.skin_weights, dtype=np.float64)
    names = list(model.joint_names)
    allowed = np.array([names.index(j) for j in ROOT_JOINTS if j in names], dtype=np.int64)
    sample, _ = _root_sampler(body, binding.root_triangles, weights, allowed)
    shell_points, shell_faces = shell(style, model, vertices=body, catalog=catalog)
    triangles = np.asarray(model.faces)
    normals = _vertex_normals(body, triangles)
    box_low, box_high = shell_points.min(axis=0), shell_points.max(axis=0)
    collider = _collider(body, triangles, box_low, box_high)

    if style.kind == "hair":
        guides_n = max(8, int(round(C.GUIDE_COUNT * density * max(style.coverage, 0.3))))
        children_n = guides_n * C.CHILDREN_PER_GUIDE
        brows = shell(load_style(DEFAULT_EYEBROWS, catalog), model, vertices=body, catalog=catalog)[0]
        zone = face_zone(brows)
        curves, root_ids, root_bary = _head_hair(style, body, normals, shell_points, shell_faces, collider, sample,
                                                 rng, guides_n, children_n, zone)
        root_width, clearance = C.ROOT_WIDTH_M, C.HAIR_CLEARANCE_M
    else:
        count = C.BROW_STRANDS if style.kind == "eyebrows" else C.LASH_STRANDS
        n = max(4, int(round(count * density)))
        curves, root_ids, root_bary, guides_n = _short_hair(style, body, normals, shell_points, sample, rng, n)
        root_width = C.BROW_ROOT_WIDTH_M if style.kind == "eyebrows" else C.LASH_ROOT_WIDTH_M
        clearance = 0.3e-3
    s, n_pts = curves.shape[:2]
    # roots exactly on the surface, the rest outside it
    curves[:, 0] = barycentric_points(body, root_ids, root_bary)
    # deep points first (the collider's candidates), then exactly within the clearance
    rest = curves[:, 1:].reshape(-1, 3)
    if clear_of_body:
        rest = _push_out(rest, collider, clearance)
        rest = _push_out_exact(rest, body, triangles, normals, clearance)
    rest = rest.reshape(s, n_pts - 1, 3)
    curves[:, 1:] = rest
    if style.kind == "hair":  # the push-out slides a fringe's tips down the brow ridge: held at the brows
        curves = hold_outside(curves, zone)
    # pin the B-spline to its root: repeat the root
    curves = np.concatenate([np.repeat(curves[:, :1], ROOT_REPEATS - 1, axis=1), curves], axis=1)
    n_pts = curves.shape[1]
    t = np.concatenate([np.zeros(ROOT_REPEATS - 1), np.linspace(0.0, 1.0, n_pts - ROOT_REPEATS + 1)])
    widths = root_width * (1.0 - (1.0 - C.TIP_WIDTH_FRACTION) * t)
    base = np.asarray(colour.display_srgb, dtype=np.float64)
    tip = base + C.TIP_LIGHTENING * (1.0 - base)
    shade = 1.0 + 0.06 * rng.standard_normal(s)
    colours = (base[None, None] * (1 - t)[None, :, None] + tip[None, None] * t[None, :, None]) * shade[:, None, None]
    # skin weights: the root's, on every point of its strand
    ji, jw = _root_weights(weights, root_ids, root_bary)
    k = ji.shape[1]
    guides = np.zeros(s, bool)
    guides[:guides_n] = True
    return HairStrands(
        style=style,
        points=curves.reshape(-1, 3).astype(np.float32),
        counts=np.full(s, n_pts, dtype=np.int32),
        widths=np.broadcast_to(widths, (s, n_pts)).reshape(-1).astype(np.float32),
        colours=np.clip(colours, 0.0, 1.0).reshape(-1, 3).astype(np.float32),
        guides=guides,
        joint_indices=np.repeat(ji, n_pts, axis=0).reshape(-1, k).astype(np.int32),
        joint_weights=np.repeat(jw, n_pts, axis=0).reshape(-1, k).astype(np.float32),
        basis="bspline",
        colour=colour,
    )


def _root_weights(weights: np.ndarray, ids: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per root ``(indices (S, K), weights (S, K))``: the barycentric blend of its corners' skin weights."""
    blended = np.einsum("sk,skj->sj", bary, weights[ids])
    blended[blended < 1e-7] = 0.0
    k = max(1, int((blended > 0).sum(axis=1).max()))
    idx = np.argsort(-blended, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(blended, idx, axis=1)
    w /= w.sum(axis=1, keepdims=True)
    idx = np.where(w > 0, idx, 0)
    return idx.astype(np.int32), w


def _head_hair(style, body, normals, shell_points, shell_faces, collider, sample, rng, guides_n, children_n, zone):
    from scipy.spatial import cKDTree

    # shell points: vertices plus quad centres (cards are up to 2 cm wide)
    dense = np.concatenate([shell_points, shell_points[shell_faces].mean(axis=1)])
    g_ids, g_bary = sample(rng, guides_n)
    g_roots = barycentric_points(body, g_ids, g_bary)
    g_normals = np.einsum("nk,nkd->nd", g_bary, normals[g_ids])
    g_normals /= np.linalg.norm(g_normals, axis=1, keepdims=True)
    # the crown's whorl: behind the top of the scalp
    top = g_roots[np.argmax(g_roots[:, 1])]
    whorl = top + np.array([0.0, -0.01, -0.05])
    max_length = C.MAX_STRAND_BY_LENGTH_M[style.length] * rng.uniform(0.8, 1.0, 1)[0]
    paths = _grow_guides(g_roots, g_normals, dense, collider, volume=style.volume, whorl=whorl,
                         max_length=max_length)
    n = C.HEAD_HAIR_POINTS
    guides = np.stack([_resample(p, n, 0.008, nm) for p, nm in zip(paths, g_normals, strict=True)])
    # children: inverse-distance blend of the three nearest guides' shapes
    c_ids, c_bary = sample(rng, children_n)
    c_roots = barycentric_points(body, c_ids, c_bary)
    dist, near = cKDTree(g_roots).query(c_roots, k=3)
    w = 1.0 / np.maximum(dist, 1e-4) ** 2
    w /= w.sum(axis=1, keepdims=True)
    shapes = guides - guides[:, :1]
    children = c_roots[:, None] + np.einsum("ck,ckpd->cpd", w, shapes[near])
    t = np.linspace(0.0, 1.0, n)
    # a smooth jitter: two random offsets blended along the strand, growing to the tip
    amp = _JITTER_M[style.volume] * t ** _JITTER_POWER
    a, b = rng.standard_normal((2, children_n, 1, 3))
    children += amp[None, :, None] * (a * np.cos(np.pi * t)[None, :, None] + b * np.sin(np.pi * t)[None, :, None])
    curves, _ = clear_face(np.concatenate([guides, children]), zone)
    return curves, np.concatenate([g_ids, c_ids]), np.concatenate([g_bary, c_bary])


def _short_hair(style, body, normals, shell_points, sample, rng, n):
    """Brow hairs (flat on the skin, pointing outwards) or lashes (lid edge to the shell's far edge)."""
    ids, bary = sample(rng, n)
    roots = barycentric_points(body, ids, bary)
    nrm = np.einsum("nk,nkd->nd", bary, normals[ids])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    if style.kind == "eyebrows":
        side = np.sign(roots[:, 0])[:, None] * np.array([1.0, 0.0, 0.0]) + np.array([0.0, 0.35, 0.0])
        side -= np.einsum("ni,ni->n", side, nrm)[:, None] * nrm
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        length = 0.006 + 0.003 * rng.random(n)
        t = np.linspace(0.0, 1.0, C.BROW_POINTS)
        lift = 0.0006 * np.sin(np.pi * t * 0.8)
        curves = roots[:, None] + side[:, None] * (length[:, None] * t)[..., None] + nrm[:, None] * lift[None, :, None]
    else:
        from scipy.spatial import cKDTree

        # the lash card's far edge: shell points farthest from the lid, nearest this root
        height = np.linalg.norm(shell_points - roots.mean(axis=0), axis=1)
        _, far = cKDTree(shell_points).query(roots, k=12)
        tips = shell_points[far[np.arange(n), np.argmax(height[far], axis=1)]]
        length = np.linalg.norm(tips - roots, axis=1, keepdims=True)
        t = np.linspace(0.0, 1.0, C.LASH_POINTS)
        # upper lashes curl up, lower ones down
        up = np.where(tips[:, 1] >= roots[:, 1], 1.0, -1.0)[:, None]
        curl = (0.25 * length * up * np.sin(np.pi * t)[None])[..., None] * np.array([0.0, 1.0, 0.0])
        along = (tips - roots)[:, None] * t[None, :, None]
        curves = roots[:, None] + along + curl + nrm[:, None] * 0.0004 * t[None, :, None]
    return curves, ids, bary, n


# ----------------------------------------------------------------------------------------- posing
def skinning_transforms(model, shape=None, pose=None, translation=None) -> np.ndarray:
    """``(J, 4, 4) float64``: each joint's rest-to-posed transform for a body shape and ``pose (J, 3)`` axis-angle."""
    from ..models._core import rigid_transforms, rodrigues

    j = model.num_joints
    pose = np.zeros((j, 3)) if pose is None else np.asarray(pose, dtype=np.float64).reshape(-1, 3)
    if pose.shape != (j, 3):
        raise ShapeError(f"pose must have shape ({j}, 3) for {model.name}, got {pose.shape}")
    joints = np.asarray(model.forward(shape=shape, dtype=np.float64).joints, dtype=np.float64).reshape(j, 3)
    _, skin = rigid_transforms(rodrigues(pose)[None], joints[None], np.asarray(model.parents))
    out = np.tile(np.eye(4), (j, 1, 1))
    out[:, :3] = skin[0]
    if translation is not None:
        out[:, :3, 3] += np.asarray(translation, dtype=np.float64).reshape(3)
    return out


def skin_strands(strands: HairStrands, transforms: np.ndarray) -> np.ndarray:
    """``(N, 3) float64`` the strands' points skinned by ``transforms (J, 4, 4)`` (linear blend skinning)."""
    from ..garments.skinning import linear_blend_skin

    return linear_blend_skin(np.asarray(strands.points, dtype=np.float64), strands.joint_indices,
                             strands.joint_weights, transforms)


def settle(strands: HairStrands, model, shape=None, pose=None, *, translation=None,
           clearance: float = C.HAIR_CLEARANCE_M, body_vertices: np.ndarray | None = None) -> np.ndarray:
    """One clip frame's strand points: skinned with the body, kept outside the head and shoulders.

    Args:
        strands: grown on this body shape (:func:`grow_strands`).
        model, shape: the body (``shape`` as for :func:`grow_strands`).
        pose: ``(J, 3)`` axis-angle per joint, radians (``None``: the rest pose).
        translation: ``(3,)`` metres, or None.
        clearance: metres every point but the roots keeps from the body.
        body_vertices: the posed body ``(V, 3)`` if already computed (it must match ``pose``).

    Returns:
        ``(N, 3) float32`` metres: roots on the posed scalp (skinned with the scalp's own weights),
        the other points pushed out along the body's normal where they entered it.
    """
    transforms = skinning_transforms(model, shape, pose, translation)
    points = skin_strands(strands, transforms)
    if body_vertices is None:
        body_vertices = np.asarray(model.forward(shape=shape, pose=pose, translation=translation,
                                                 dtype=np.float64).vertices, dtype=np.float64).reshape(-1, 3)
    starts = np.concatenate([[0], np.cumsum(strands.counts)[:-1]])
    is_root = np.zeros(len(points), bool)
    for r in range(ROOT_REPEATS if strands.basis == "bspline" else 1):
        is_root[starts + r] = True
    triangles = np.asarray(model.faces)
    normals = _vertex_normals(body_vertices, triangles)
    free = points[~is_root]
    collider = _collider(body_vertices, triangles, free.min(axis=0), free.max(axis=0))
    free = _push_out(free, collider, clearance)
    points[~is_root] = _push_out_exact(free, body_vertices, triangles, normals, clearance)
    return points.astype(np.float32)
