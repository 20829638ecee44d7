"""Hair that follows the body through every clip: weights from where a strand lies, a rest shape out of the skin.

:func:`~fiton_usd.hair.strands.grow_strands` binds every point of a strand to its root's skin
weights: the head joint, blended with the neck only at the nape. That holds for hair on the skull,
but not for hair that lies on the neck, shoulders or back: measured on the composed stage (plain
UsdSkel, tools/eval_hair_clips.py), long01 rigid with the head had 12,500 control points inside the
body in ``head_turn`` and 21,500 in ``neck_bend``, deeper than 5 cm (the torso turned under hair
that turned with the head), and 240 points in the shoulders in ``arms_raise``. Keeping such a
strand outside with one rest shape would lift it 5 cm off the back at rest.

:func:`settle_clips` therefore does two things, both authored in the hair layer (every client
skins the result with plain UsdSkel; nothing happens at render time):

1. **Weights from where a strand lies.** Each control point after the root takes the skin weights
   of the body at its closest point on the skin, blended with its root's weights by how far it is
   from the skin (:data:`~fiton_usd.hair.constants.FOLLOW_CONTACT_M`, fading over
   :data:`~fiton_usd.hair.constants.FOLLOW_FADE_M`), then smoothed along the strand. On the skull
   that is the head joint alone, at the nape the head and the neck, on the shoulders and back the
   shoulders and back: hair rests on the body as a garment does. Points off the body (an afro's
   volume) keep the root's weights. The roots keep the skin's own weights, so they stay exactly
   on the skinned scalp.
2. **A rest shape that stays out in every frame.** Every distinct frame of every clip is skinned;
   a control point closer than the clearance to its anchor triangle (the skin triangle closest to
   it at rest, posed with the body) is moved out along that triangle's normal, and the move is
   carried back to the rest pose through the inverse of the point's blended skinning transform.
   Frames are visited in turn, in a few passes, and each pass's moves are spread to the strand's
   neighbouring points (half of the larger move), so strands stay smooth; roots never move.

Points whose weights and whose anchor triangle's corners are one and the same joint (the skull's
hair on the skull) keep their rest distance in every pose and are not looked at. Everything is
plain numpy over arrays; nothing here imports pxr.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import numpy as np

from ..errors import ShapeError
from . import constants as C
from ._surface import check_skin
from ._types import HairStrands

log = logging.getLogger(__name__)

__all__ = ["clip_transforms", "follow_weights", "settle_clips", "settle_for_avatar", "skin_rest_points"]

#: Skinning influences a strand point keeps (the body's skin keeps as many: MAX_SKIN_INFLUENCES).
_MAX_INFLUENCES = 4
#: Weights below this are dropped (then the rest renormalised).
_MIN_WEIGHT = 1e-4


# ------------------------------------------------------------------------------------------ frames
def key_frames(pose: np.ndarray, count: int) -> np.ndarray:
    """Indices of at most ``count`` frames of ``pose (T, J, 3)`` that stand for a smooth clip: evenly
    spaced from the first to the last, and the frame farthest from the rest pose (a swing's extreme)."""
    frames = len(pose)
    if frames <= count:
        return np.arange(frames)
    deflection = np.linalg.norm(np.asarray(pose, dtype=np.float64), axis=2).sum(axis=1)
    even = np.round(np.linspace(0, frames - 1, max(count - 1, 2))).astype(int)
    return np.unique(np.concatenate([even, [int(np.argmax(deflection))]]))


def clip_transforms(parents: np.ndarray, rest_joints: np.ndarray, clips, *,
                    frames_per_clip: int | None = None) -> np.ndarray:
    """``(F, J, 4, 4) float64``: the skinning transforms of every distinct frame of ``clips``, the rest pose first.

    Args:
        parents: ``(J,) int`` parent per joint (-1 for the root); parents precede children.
        rest_joints: ``(J, 3)`` metres, the joints' world positions in the bind pose (world-aligned
            joint frames: the bind transforms are translations, as fiton's skeletons are).
        clips: :class:`~fiton_usd.assemble.Clip` values (``pose (T, J, 3)`` local axis-angle,
            ``translation (T, 3)`` of the root).
        frames_per_clip: at most this many frames of each clip (:func:`key_frames`); None: all.

    A skinning transform takes a rest-pose point bound to a joint to its posed place, as UsdSkel's
    ``ComputeSkinningTransforms`` does (joint world transform times the inverse bind transform).
    """
    from ..models._core import rigid_transforms, rodrigues

    parents = np.asarray(parents)
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    j = len(parents)
    poses, moves = [np.zeros((1, j, 3))], [np.zeros((1, 3))]
    for clip in clips:
        pose = np.asarray(clip.pose, dtype=np.float64).reshape(-1, j, 3)
        keep = np.arange(len(pose)) if frames_per_clip is None else key_frames(pose, frames_per_clip)
        poses.append(pose[keep])
        moves.append(np.asarray(clip.translation, dtype=np.float64).reshape(-1, 3)[keep])
    pose, move = np.concatenate(poses), np.concatenate(moves)
    _, skin = rigid_transforms(rodrigues(pose.reshape(-1, 3)).reshape(len(pose), j, 3, 3),
                               np.broadcast_to(rest_joints, (len(pose), j, 3)).copy(), parents)
    out = np.tile(np.eye(4), (len(pose), j, 1, 1))
    out[:, :, :3] = skin
    out[:, :, :3, 3] += move[:, None]
    # the same pose twice (a swing's way out and back) is settled once
    _, first = np.unique(np.round(out.reshape(len(out), -1), 6), axis=0, return_index=True)
    return out[np.sort(first)]


def skin_rest_points(part, expression: dict | None = None) -> np.ndarray:
    """``(V, 3) float64`` a skin mesh part's rest points with the clips' expression blend shapes applied.

    UsdSkel applies a mesh's blend shapes before skinning; every fiton clip holds the avatar's
    expression, so this is the surface the clips skin.
    """
    points = np.asarray(part.points, dtype=np.float64).copy()
    for name, weight in (expression or {}).items():
        offsets = getattr(part, "blend_shapes", {}).get(name)
        if offsets is not None and weight:
            points += float(weight) * np.asarray(offsets, dtype=np.float64)
    return points


# ----------------------------------------------------------------------------------------- helpers
def _root_rows(strands: HairStrands) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First point ``(S,)`` of each strand, ``(N,) bool`` root points (repeated roots), ``(N,)`` each point's strand."""
    from .strands import ROOT_REPEATS

    repeats = ROOT_REPEATS if strands.basis == "bspline" else 1
    counts = np.asarray(strands.counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    is_root = np.zeros(int(counts.sum()), bool)
    for r in range(min(repeats, int(counts.min()))):
        is_root[starts + r] = True
    return starts, is_root, np.repeat(np.arange(len(counts)), counts)


def _dense(indices: np.ndarray, weights: np.ndarray, num_joints: int) -> np.ndarray:
    out = np.zeros((len(indices), num_joints))
    np.add.at(out, (np.arange(len(indices))[:, None], np.asarray(indices)), np.asarray(weights, dtype=np.float64))
    return out


def _sparse(dense: np.ndarray, k: int = _MAX_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest weights per row, renormalised: ``(indices (N, k) int32, weights (N, k) float32)``."""
    k = min(k, dense.shape[1])
    idx = np.argsort(-dense, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(dense, idx, axis=1)
    w[w < _MIN_WEIGHT] = 0.0
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    keep = max(1, int((w > 0).sum(axis=1).max()))
    idx, w = idx[:, :keep], w[:, :keep]
    return np.where(w > 0, idx, 0).astype(np.int32), w.astype(np.float32)


def _anchors(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray):
    """Each point's closest skin triangle ``(N,)``, barycentric ``(N, 3)`` and distance ``(N,)`` (rest pose).

    The triangles around the point's nearest skin vertex are projected on exactly: the closest
    point of the surface unless a long, thin triangle reaches past that vertex (an anchor, not a proof).
    """
    from scipy.spatial import cKDTree

    from ..garments.collision import closest_points_on_triangles

    _, nearest = cKDTree(vertices).query(points, workers=-1)
    # the triangles around every vertex, padded with the first one
    flat = triangles.ravel()
    order = np.argsort(flat, kind="stable")
    owner = (order // 3)
    first = np.searchsorted(flat[order], np.arange(len(vertices)))
    degree = np.bincount(flat, minlength=len(vertices))
    ring = np.arange(int(degree.max()))
    slot = np.minimum(ring[None], np.maximum(degree[:, None] - 1, 0)) + first[:, None]
    incident = owner[np.minimum(slot, len(owner) - 1)]  # (V, D)
    # only each point's own ring (a vertex has 6 triangles on average, the padding up to D would
    # triple nothing but the cost)
    count = np.maximum(degree[nearest], 1)
    rows = np.repeat(np.arange(len(points)), count)
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    cand = incident[nearest[rows], np.arange(len(rows)) - starts[rows]]  # (M,)
    corners = vertices[triangles[cand]]  # (M, 3, 3)
    closest, bary = closest_points_on_triangles(points[rows], corners[:, 0], corners[:, 1], corners[:, 2])
    dist = np.linalg.norm(closest - points[rows], axis=1)
    # the nearest candidate per point: rows are grouped, so the group minimum is a reduceat
    best_dist = np.minimum.reduceat(dist, starts)
    is_best = dist == best_dist[rows]
    first = np.flatnonzero(is_best)[np.unique(rows[is_best], return_index=True)[1]]
    return cand[first], bary[first], dist[first]


def _neighbours(strand_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's previous and next point on its strand (itself at the strand's ends)."""
    n = len(strand_of)
    here = np.arange(n)
    prev, nxt = np.maximum(here - 1, 0), np.minimum(here + 1, n - 1)
    return np.where(strand_of[prev] == strand_of, prev, here), np.where(strand_of[nxt] == strand_of, nxt, here)


def _neighbour_mean(values: np.ndarray, strand_of: np.ndarray) -> np.ndarray:
    prev, nxt = _neighbours(strand_of)
    return 0.5 * (values[prev] + values[nxt])


def _smooth_along(values: np.ndarray, strand_of: np.ndarray, fixed: np.ndarray, passes: int) -> np.ndarray:
    """``values (N, ...)`` averaged with their neighbours on the same strand ``passes`` times; ``fixed`` rows kept."""
    out = values.copy()
    prev, nxt = _neighbours(strand_of)
    for _ in range(passes):
        out = np.where(fixed.reshape(-1, *([1] * (out.ndim - 1))), out, 0.25 * out[prev] + 0.5 * out + 0.25 * out[nxt])
    return out


def _ring_vertices(triangles: np.ndarray, which: np.ndarray, num_vertices: int) -> np.ndarray:
    """``(A, R)`` skin vertices sharing a triangle with a corner of each triangle ``which`` (padded with a corner)."""
    import scipy.sparse as sp

    rows = np.concatenate([triangles[:, i] for i in range(3) for _ in range(3)])
    cols = np.concatenate([triangles[:, j] for _ in range(3) for j in range(3)])
    adjacency = sp.csr_matrix((np.ones(len(rows), bool), (rows, cols)), shape=(num_vertices, num_vertices))
    corners = triangles[which]  # (A, 3)
    near = adjacency[corners.ravel()]
    near = sp.csr_matrix((np.ones(near.nnz, bool), near.indices, near.indptr), shape=near.shape)
    # the three corners' neighbourhoods, merged per anchor triangle
    group = sp.csr_matrix((np.ones(corners.size, bool), (np.repeat(np.arange(len(which)), 3), np.arange(corners.size))),
                          shape=(len(which), corners.size))
    merged = (group @ near).tocsr()
    width = int(np.diff(merged.indptr).max())
    out = np.repeat(corners[:, :1], width, axis=1)
    for i in range(len(which)):
        cols = merged.indices[merged.indptr[i]:merged.indptr[i + 1]]
        out[i, :len(cols)] = cols
    return out


def _heights_over(local: np.ndarray) -> np.ndarray:
    """``(A, R)`` heights of ``local[:, 3:]`` over the plane of the triangle ``local[:, :3]`` (``(A, 3 + R, 3)``)."""
    normal = _face_normals(local[:, :3])
    return np.einsum("ard,ad->ar", local[:, 3:] - local[:, :1], normal)


def _face_normals(corners: np.ndarray) -> np.ndarray:
    """Unit normals ``(N, 3)`` of triangles ``corners (N, 3, 3)`` (counter-clockwise: outwards)."""
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


# ----------------------------------------------------------------------------------------- weights
def follow_weights(strands: HairStrands, vertices: np.ndarray, triangles: np.ndarray, joint_indices: np.ndarray,
                   joint_weights: np.ndarray, *, nape_height: float | None = None,
                   follow_joints: np.ndarray | None = None, _anchored=None) -> tuple[np.ndarray, np.ndarray]:
    """Skin weights ``(indices (N, K) int32, weights (N, K) float32)`` for every control point of ``strands``.

    Args:
        strands: strands whose roots lie on the skin ``vertices (V, 3)`` metres, ``triangles (F, 3)``
            (:func:`~fiton_usd.hair.transfer.carry_onto_surface` puts them there).
        joint_indices, joint_weights: ``(V, k)`` the skin's weights (the strands' joint indices).
        nape_height: metres (y), the neck joint's height: points lower than it by
            :data:`~fiton_usd.hair.constants.NAPE_BLEND_M` hang onto the body and take its weights
            however far from it they are (None: only the points near the skin do).
        follow_joints: the joints a strand point may take from the skin (None: all); the skin's
            weights are renormalised over them (the root's weights where the skin has none: an arm).

    Roots keep their weights; the other points blend their root's weights with the skin's at their
    closest point, wholly within :data:`~fiton_usd.hair.constants.FOLLOW_CONTACT_M` of the skin or
    below the nape, not at all beyond ``FOLLOW_CONTACT_M + FOLLOW_FADE_M`` above it (see the module
    docstring); then the weights are smoothed along each strand.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    num_joints = int(max(np.max(joint_indices), np.max(strands.joint_indices))) + 1
    starts, is_root, strand_of = _root_rows(strands)
    points = np.asarray(strands.points, dtype=np.float64)
    tri, bary, dist = _anchors(points, vertices, triangles) if _anchored is None else _anchored
    skin = _dense(joint_indices, joint_weights, num_joints)
    if follow_joints is not None:
        allowed = np.zeros(num_joints, bool)
        allowed[np.asarray(follow_joints, dtype=np.int64)] = True
        skin = skin * allowed
    at_skin = np.einsum("nk,nkj->nj", bary, skin[triangles[tri]])
    root = _dense(strands.joint_indices[starts], strands.joint_weights[starts], num_joints)[strand_of]
    # the skin's weight on the joints hair may follow, renormalised; where it has none (an arm), the root's
    held = at_skin.sum(axis=1, keepdims=True)
    at_skin = np.where(held > 0.05, at_skin / np.maximum(held, 1e-12), root)
    share = np.clip((C.FOLLOW_CONTACT_M + C.FOLLOW_FADE_M - dist) / C.FOLLOW_FADE_M, 0.0, 1.0)
    if nape_height is not None:
        share = np.maximum(share, np.clip((nape_height - points[:, 1]) / C.NAPE_BLEND_M, 0.0, 1.0))
    share[is_root] = 0.0
    dense = (1.0 - share)[:, None] * root + share[:, None] * at_skin
    dense = _smooth_along(dense, strand_of, is_root, C.FOLLOW_SMOOTHING_PASSES)
    idx, w = _sparse(dense)
    # roots keep their weights exactly (a dropped or rounded weight would move a root off the skinned scalp)
    ri, rw = np.asarray(strands.joint_indices), np.asarray(strands.joint_weights, dtype=np.float32)
    width = max(idx.shape[1], ri.shape[1])
    idx, w = (np.pad(a, ((0, 0), (0, width - a.shape[1]))) for a in (idx, w))
    idx[is_root], w[is_root] = 0, 0.0
    idx[is_root, :ri.shape[1]], w[is_root, :ri.shape[1]] = ri[is_root], rw[is_root]
    return idx, w


# ------------------------------------------------------------------------------------------ settle
def _blend(joint_indices: np.ndarray, joint_weights: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """``(N, 3, 4)`` each point's blended skinning transform ``Σ w T`` (a sum over the few influences)."""
    out = joint_weights[:, 0, None, None] * transforms[joint_indices[:, 0], :3]
    for k in range(1, joint_indices.shape[1]):
        out += joint_weights[:, k, None, None] * transforms[joint_indices[:, k], :3]
    return out


def _apply(blended: np.ndarray, points: np.ndarray) -> np.ndarray:
    return (blended[:, :, :3] @ points[:, :, None])[..., 0] + blended[:, :, 3]


def settle_clips(strands: HairStrands, vertices: np.ndarray, triangles: np.ndarray, joint_indices: np.ndarray,
                 joint_weights: np.ndarray, transforms: np.ndarray, *, clearance: float | None = None,
                 nape_height: float | None = None, follow_joints: np.ndarray | None = None,
                 passes: int = C.SETTLE_PASSES) -> tuple[HairStrands, dict]:
    """``strands`` re-weighted and settled so no point enters the skin in any frame of ``transforms``.

    Args:
        strands: roots on the skin (see :func:`follow_weights`), rest pose, metres.
        vertices, triangles: the skin the clips deform, rest pose (``(V, 3)`` metres, ``(F, 3)``).
        joint_indices, joint_weights: ``(V, k)`` the skin's weights.
        transforms: ``(F, J, 4, 4)`` skinning transforms of the frames to settle for
            (:func:`clip_transforms`).
        clearance: metres every point after the root keeps from the skin (default: hair's
            :data:`~fiton_usd.hair.constants.HAIR_CLEARANCE_M`, brows' and lashes' 0.3 mm).
        nape_height, follow_joints: see :func:`follow_weights`.
        passes: sweeps over the frames (moves of one frame can matter in another).

    Returns:
        New :class:`HairStrands` (points, joint indices and weights changed; roots and counts kept)
        and figures: ``frames``, ``looked_at`` (points checked), ``moved`` (points whose rest
        position moved), ``max_move_m``, ``violations`` (point-frames still inside after the last
        pass, against the anchor triangles), ``seconds``.

    Raises:
        ShapeError: skin arrays or transforms of mismatched shapes.
    """
    t0 = time.perf_counter()
    vertices, ji, jw = check_skin(vertices, joint_indices, joint_weights)
    triangles = np.asarray(triangles, dtype=np.int64)
    transforms = np.asarray(transforms, dtype=np.float64)
    if transforms.ndim != 4 or transforms.shape[2:] != (4, 4) or transforms.shape[1] <= ji.max():
        raise ShapeError(f"transforms must be (F, J, 4, 4) over the skin's joints, got {transforms.shape}")
    if clearance is None:
        clearance = C.HAIR_CLEARANCE_M if strands.style.kind == "hair" else 0.3e-3
    _, is_root, strand_of = _root_rows(strands)
    points = np.asarray(strands.points, dtype=np.float64).copy()
    anchored = _anchors(points, vertices, triangles)
    pi, pw = follow_weights(strands, vertices, triangles, ji, jw, nape_height=nape_height,
                            follow_joints=follow_joints, _anchored=anchored)
    free = np.flatnonzero(~is_root)
    tri, bary = anchored[0][free], anchored[1][free]
    corners = triangles[tri]  # (n, 3)
    # rigid with its anchor: the point and the anchor's corners all on one joint, with weight 1
    one_joint = pw[free, 0] >= 1.0 - 1e-6
    top = ji[np.arange(len(ji)), np.argmax(jw, axis=1)]
    corner_one = (jw.max(axis=1) >= 1.0 - 1e-6)[corners].all(axis=1)
    same = (top[corners] == pi[free, :1]).all(axis=1)
    # an anchor on the far side of a thin part (an ear, a lip) from its point gives it no side: left out
    rest_height = np.einsum("nd,nd->n", points[free] - np.einsum("nk,nkd->nd", bary, vertices[corners]),
                            _face_normals(vertices[corners]))
    look = ~(one_joint & corner_one & same) & (rest_height >= 0.5 * clearance)
    rows = free[look]
    b = bary[look]
    if not len(rows):  # every point rigid with the skin under it (brows on the head): nothing to settle
        figures = {"frames": int(len(transforms)), "looked_at": 0, "moved": 0, "max_move_m": 0.0, "violations": 0,
                   "seconds": time.perf_counter() - t0}
        return replace(strands, joint_indices=pi, joint_weights=pw), figures
    # each anchor triangle with the skin vertices around it: where they rise over its plane (the skin
    # bunching up as a shoulder lifts), the points over it must rise as much
    anchor_tris, anchor_of = np.unique(tri[look], return_inverse=True)
    ring = _ring_vertices(triangles, anchor_tris, len(vertices))  # (A, R)
    used, slots = np.unique(np.concatenate([triangles[anchor_tris], ring], axis=1), return_inverse=True)
    slots = slots.reshape(len(anchor_tris), -1)
    ui, uw = ji[used], jw[used]
    rest_bump = _heights_over(vertices[used][slots])
    ipts, iw = pi[rows], pw[rows].astype(np.float64)
    violations = 0
    step = np.zeros((len(rows), 3))
    for sweep in range(passes):
        todo = np.ones(len(rows), bool) if sweep == 0 else step.any(axis=1)
        step = np.zeros((len(rows), 3))
        violations = 0
        if not todo.any():
            break
        idx = np.flatnonzero(todo)
        for frame in transforms:
            posed_used = _apply(_blend(ui, uw, frame), vertices[used])
            local = posed_used[slots]  # (A, 3 + R, 3)
            bump = np.maximum(_heights_over(local) - rest_bump, 0.0).max(axis=1)
            blended = _blend(ipts[idx], iw[idx], frame)
            posed = _apply(blended, points[rows[idx]])
            a_of = anchor_of[idx]
            tri_pts = local[a_of, :3]  # (n, 3, 3)
            normal = _face_normals(tri_pts)
            anchor = np.einsum("nk,nkd->nd", b[idx], tri_pts)
            height = np.einsum("nd,nd->n", posed - anchor, normal) - bump[a_of]
            bad = height < clearance * (1.0 - 1e-3)
            if not bad.any():
                continue
            violations += int(bad.sum())
            # the posed move out of the skin, carried back to the rest pose by the point's own transform
            push = (clearance - height[bad])[:, None] * normal[bad]
            rest_move = np.linalg.solve(blended[bad, :, :3], push[..., None])[..., 0]
            points[rows[idx[bad]]] += rest_move
            step[idx[bad]] += rest_move
        if sweep < passes - 1 and step.any():
            # a point left alone on a strand moves by half its neighbours' mean move: strands stay smooth
            spread = np.zeros_like(points)
            spread[rows] = step
            idle = np.zeros(len(points), bool)
            idle[rows] = ~step.any(axis=1)
            share = 0.5 * _neighbour_mean(spread, strand_of)
            points[idle] += share[idle]
            step[idle[rows]] = share[rows][idle[rows]]
    moved = np.linalg.norm(points - np.asarray(strands.points, dtype=np.float64), axis=1)
    figures = {"frames": int(len(transforms)), "looked_at": int(len(rows)), "moved": int((moved > 1e-7).sum()),
               "max_move_m": float(moved.max(initial=0.0)), "violations": violations,
               "seconds": time.perf_counter() - t0}
    log.info("settled %s through %d frames: %d of %d points looked at, %d moved (at most %.1f mm), %.2f s",
             strands.style.id, figures["frames"], figures["looked_at"], len(points), figures["moved"],
             1e3 * figures["max_move_m"], figures["seconds"])
    return replace(strands, points=points.astype(np.float32), joint_indices=pi, joint_weights=pw), figures


def settle_for_avatar(strands: HairStrands, avatar) -> tuple[HairStrands, dict]:
    """:func:`settle_clips` on ``avatar``'s skin (``parts[0]``, with its expression) through all its clips.

    ``avatar`` is an :class:`~fiton_usd.assemble.Avatar` (its ``parts``, ``parents``,
    ``rest_joints``, ``clips``, ``expression``); the strands' roots must lie on its skin.
    """
    from .transfer import skin_triangles

    skin = avatar.parts[0]
    names = list(avatar.joint_names)
    frames = clip_transforms(avatar.parents, avatar.rest_joints, list(avatar.clips.values()),
                             frames_per_clip=C.SETTLE_FRAMES_PER_CLIP)
    nape = float(np.asarray(avatar.rest_joints)[names.index(C.NAPE_JOINT), 1]) if C.NAPE_JOINT in names else None
    follow = np.array([names.index(j) for j in C.FOLLOW_JOINTS if j in names], dtype=np.int64)
    return settle_clips(strands, skin_rest_points(skin, getattr(avatar, "expression", None)),
                        skin_triangles(skin.faces), skin.joint_indices, skin.joint_weights, frames,
                        nape_height=nape, follow_joints=follow)
