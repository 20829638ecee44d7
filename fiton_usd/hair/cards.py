"""Hair cards: a style's guide strands baked into textured ribbons, for clients that draw no curves.

:func:`bake_cards` makes one card per guide strand (a guide stands for its children): a ribbon of
quads along the strand, a few strands wide, lying across the strand and facing out from the scalp,
skinned like the strand (every card point carries its strand point's joints and weights), with
``st`` texture coordinates into a strand-alpha texture (:func:`strand_alpha_texture`: many thin
strands down each card, tapering and fading to the tip, coloured root to tip from the strands'
colours). ``usd.hair_cards`` authors them as a ``UsdGeom.Mesh`` with a UsdPreviewSurface (ARKit's
viewers, ``fiton package --arkit``). Nothing here imports pxr or mitsuba.

A card's frame at each of its points (``c``, metres, on the strand):

* ``t``: the strand's direction there;
* ``w = t x n`` (normalised): across the strand (the card's width, narrower at the root edge and
  the tip), in the scalp's tangent plane — ``n`` is the
  outward scalp normal at the strand's root, so the card lies like a shingle on the head. Where the
  strand leaves the scalp along ``n`` (``|t x n|`` below
  :data:`~fiton_usd.hair.constants.CARD_DEGENERATE_SINE`), ``w`` is taken from the nearest point
  that has one; at the root ``w`` is made exactly perpendicular to ``n``, so the card's root edge
  lies in the scalp's tangent plane, centred on the root;
* the card's normal ``w x t``, which faces away from the scalp (the faces wind counter-clockwise
  seen from it: USD's ``rightHanded`` orientation).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import constants as C
from ._types import HairColour, HairStrands, HairStyle

log = logging.getLogger(__name__)

__all__ = ["HairCards", "bake_cards", "strand_alpha_texture", "scalp_normals", "sphere_normals"]


@dataclass
class HairCards:
    """A style's cards: ``UsdGeom.Mesh``-ready arrays (metres, skeleton space, the body's rest pose).

    Attributes:
        style, colour: the strands' :class:`HairStyle` and :class:`HairColour`.
        points: ``(P, 3) float32`` card vertices, two per card row (left, right), card after card.
        face_vertex_counts: ``(F,) int32``, all 4 (quads).
        face_vertex_indices: ``(4 F,) int32`` into ``points``; counter-clockwise seen from outside.
        st: ``(P, 2) float32`` texture coordinates (vertex interpolation) in [0, 1]: ``s`` across the
            card (one of the texture's patterns), ``t`` from 1 at the root to 0 at the tip (the
            texture's top row is the root).
        normals: ``(P, 3) float32`` unit card normals, facing away from the scalp.
        joint_indices: ``(P, K) int32``, joint_weights: ``(P, K) float32``: the strand point's skin
            influences (the same joints ``strands.joint_indices`` index; rows sum to 1).
        card_counts: ``(G,) int32`` points per card (the card of guide ``g`` follows card ``g - 1``).
        roots: ``(G, 3) float32`` the guide roots; root_normals: ``(G, 3)`` the scalp normals used.
        width_m: the cards' width at the root, metres.
        texture: ``(H, W, 4) uint8`` the strand-alpha texture, sRGB colour, straight (unpremultiplied) alpha.
    """

    style: HairStyle
    colour: HairColour
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    st: np.ndarray
    normals: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    card_counts: np.ndarray
    roots: np.ndarray
    root_normals: np.ndarray
    width_m: float
    texture: np.ndarray

    @property
    def num_cards(self) -> int:
        return int(len(self.card_counts))

    @property
    def root_edges(self) -> np.ndarray:
        """``(G, 2, 3)`` each card's first two points: the ends of its root edge."""
        starts = np.concatenate([[0], np.cumsum(self.card_counts)[:-1]]).astype(np.int64)
        return np.stack([self.points[starts], self.points[starts + 1]], axis=1)


# ----------------------------------------------------------------------------------- normals
def scalp_normals(roots: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """``(N, 3) float64`` outward normals of the body surface at ``roots (N, 3)`` metres.

    The smooth (vertex-normal) normal at each root's closest point on ``vertices (V, 3)``,
    ``triangles (T, 3)`` (wound counter-clockwise seen from outside, as the body meshes are): a
    root on a vertex takes the vertex's normal, not one of its triangles'.
    """
    from ..garments.skinning import closest_points, vertex_normals

    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    tri, bary, _, _ = closest_points(np.asarray(roots, dtype=np.float64), vertices, triangles)
    n = np.einsum("nk,nkd->nd", bary, np.asarray(vertex_normals(vertices, triangles), np.float64)[triangles[tri]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def sphere_normals(roots: np.ndarray) -> np.ndarray:
    """``(N, 3) float64`` normals of the least-squares sphere through ``roots (N, 3)``: a skull's, without a body.

    Good for a head of hair; for brows or lashes (a small patch) prefer :func:`scalp_normals`.
    """
    p = np.asarray(roots, dtype=np.float64)
    if len(p) < 4:
        return np.tile([0.0, 1.0, 0.0], (len(p), 1))
    # |p|^2 = 2 p.c + (r^2 - |c|^2): linear in the centre c
    a = np.concatenate([2.0 * p, np.ones((len(p), 1))], axis=1)
    sol, *_ = np.linalg.lstsq(a, (p ** 2).sum(axis=1), rcond=None)
    n = p - sol[:3]
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


# ------------------------------------------------------------------------------------ cards
def _on_curve(points: np.ndarray, basis: str) -> tuple[np.ndarray, np.ndarray]:
    """A strand's points on its curve and the control point each stands for.

    The root's repeated copies (a pinned B-spline's) are dropped; a B-spline's point at a knot is
    ``(P[i-1] + 4 P[i] + P[i+1]) / 6``; the ends are the root and the last control point (where a
    pinned curve ends).
    """
    moved = np.nonzero(np.linalg.norm(points - points[0], axis=1) > 1e-9)[0]
    keep = np.concatenate([[0], np.arange(moved[0], len(points))]) if len(moved) else np.array([0])
    q = points[keep]
    if basis == "bspline" and len(q) > 2:
        q = q.copy()
        q[1:-1] = (points[keep[:-2]] + 4.0 * points[keep[1:-1]] + points[keep[2:]]) / 6.0
    return q, keep


def _across(c: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents ``t`` and across-directions ``w`` ``(m, 3)`` of the card along points ``c (m, 3)``."""
    t = np.gradient(c, axis=0) if len(c) > 1 else normal[None].copy()
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    w = np.cross(t, normal)
    sine = np.linalg.norm(w, axis=1)
    valid = sine > C.CARD_DEGENERATE_SINE
    if not valid.any():  # a stub straight out of the scalp: any direction across it
        axis = np.eye(3)[np.argmin(np.abs(t[0]))]
        w = np.tile(np.cross(t[0], axis), (len(c), 1))
    else:
        idx = np.nonzero(valid)[0]
        nearest = idx[np.abs(np.arange(len(c))[:, None] - idx[None]).argmin(axis=1)]
        w = w[nearest]
    w -= np.einsum("ij,ij->i", w, t)[:, None] * t  # across the strand
    w[0] -= (w[0] @ normal) * normal  # the root edge in the scalp's tangent plane
    w /= np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-12)
    for i in range(1, len(w)):  # no twist through a half turn
        if w[i] @ w[i - 1] < 0:
            w[i] = -w[i]
    if np.einsum("ij,ij->i", np.cross(w, t), np.broadcast_to(normal, t.shape)).sum() < 0:
        w = -w  # the card faces away from the scalp
    return t, w


def _card_width(roots: np.ndarray) -> float:
    """The cards' root width, metres: :data:`CARD_WIDTH_PER_SPACING` x the median guide spacing, clamped."""
    if len(roots) < 2:
        return C.CARD_MAX_WIDTH_M
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(roots).query(roots, k=2)
    spacing = float(np.median(dist[:, 1]))
    return float(np.clip(C.CARD_WIDTH_PER_SPACING * spacing, C.CARD_MIN_WIDTH_M, C.CARD_MAX_WIDTH_M))


def bake_cards(strands: HairStrands, *, root_normals: np.ndarray | None = None, seed: int = 0) -> HairCards:
    """Bake ``strands`` into cards, one per guide strand (see the module docstring).

    Args:
        strands: the strands (rest pose, metres); their ``guides`` give the cards (all strands
            when none is marked).
        root_normals: ``(G, 3)`` outward scalp normals at the guide roots (:func:`scalp_normals`
            of the body); None: :func:`sphere_normals` of the roots.
        seed: picks each card's texture pattern and draws the texture.

    Returns:
        :class:`HairCards`.

    Raises:
        InputError: arrays that disagree with ``points`` or ``counts``, or ``root_normals`` not one
            per guide.
    """
    sid = strands.style.id
    points = np.asarray(strands.points, dtype=np.float64)
    counts = np.asarray(strands.counts, dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or counts.ndim != 1 or int(counts.sum()) != len(points):
        raise InputError(f"hair {sid!r}: points {points.shape} and counts (summing to {int(counts.sum())}) "
                         "disagree; expected (N, 3) points and counts summing to N")
    ji, jw = np.asarray(strands.joint_indices), np.asarray(strands.joint_weights, dtype=np.float64)
    if ji.shape != jw.shape or ji.ndim != 2 or len(ji) != len(points):
        raise InputError(f"hair {sid!r}: joint_indices {ji.shape} and joint_weights {jw.shape} must both be "
                         f"({len(points)}, K)")
    guides = np.asarray(strands.guides, dtype=bool)
    if guides.shape != counts.shape:
        raise InputError(f"hair {sid!r}: guides has shape {guides.shape}, expected ({len(counts)},)")
    chosen = np.nonzero(guides)[0] if guides.any() else np.arange(len(counts))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    roots = points[starts[chosen]]
    if root_normals is None:
        normals = sphere_normals(roots)
    else:
        normals = np.asarray(root_normals, dtype=np.float64)
        if normals.shape != roots.shape:
            raise InputError(f"hair {sid!r}: root_normals has shape {normals.shape}, expected one per guide "
                             f"{roots.shape}")
        normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    width = _card_width(roots)
    rng = np.random.default_rng([int(seed), *sid.encode()])
    patterns = rng.integers(0, C.CARD_TEXTURE_PATTERNS, len(chosen))
    out_p, out_n, out_st, out_src, faces, card_counts = [], [], [], [], [], []
    base = 0
    for g, s in enumerate(chosen):
        strand = points[starts[s]:starts[s] + counts[s]]
        c, keep = _on_curve(strand, strands.basis)
        if len(c) < 2:  # a strand of one point: a stub along the normal
            c, keep = np.stack([c[0], c[0] + normals[g] * C.CARD_MIN_WIDTH_M]), np.array([0, 0])
        t, w = _across(c, normals[g])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
        along = arc / max(arc[-1], 1e-12)
        half = 0.5 * width * (1.0 - (1.0 - C.CARD_TIP_WIDTH_FRACTION) * along)
        half[0] *= C.CARD_ROOT_WIDTH_FRACTION
        m = len(c)
        out_p.append(np.stack([c - w * half[:, None], c + w * half[:, None]], axis=1).reshape(-1, 3))
        out_n.append(np.repeat(np.cross(w, t), 2, axis=0))
        u0, u1 = patterns[g] / C.CARD_TEXTURE_PATTERNS, (patterns[g] + 1) / C.CARD_TEXTURE_PATTERNS
        out_st.append(np.stack([np.where(np.arange(2 * m) % 2 == 0, u0, u1), np.repeat(1.0 - along, 2)], axis=1))
        out_src.append(np.repeat(starts[s] + keep, 2))
        i = base + 2 * np.arange(m - 1)
        faces.append(np.stack([i, i + 1, i + 3, i + 2], axis=1))  # left, right, next right, next left
        card_counts.append(2 * m)
        base += 2 * m
    src = np.concatenate(out_src)
    nrm = np.concatenate(out_n)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    weights = jw[src]
    weights /= np.maximum(weights.sum(axis=1, keepdims=True), 1e-12)
    faces = np.concatenate(faces)
    colours = np.asarray(strands.colours, dtype=np.float64)
    ends = starts + counts - 1
    texture = strand_alpha_texture(colours[starts].mean(axis=0), colours[ends].mean(axis=0), seed=seed)
    log.info("baked %s: %d cards of %.1f mm from %d strands", sid, len(chosen), width * 1e3, len(counts))
    return HairCards(
        style=strands.style, colour=strands.colour,
        points=np.concatenate(out_p).astype(np.float32),
        face_vertex_counts=np.full(len(faces), 4, dtype=np.int32),
        face_vertex_indices=faces.ravel().astype(np.int32),
        st=np.clip(np.concatenate(out_st), 0.0, 1.0).astype(np.float32),
        normals=nrm.astype(np.float32),
        joint_indices=ji[src].astype(np.int32), joint_weights=weights.astype(np.float32),
        card_counts=np.asarray(card_counts, dtype=np.int32),
        roots=roots.astype(np.float32), root_normals=normals.astype(np.float32),
        width_m=width, texture=texture)


# ---------------------------------------------------------------------------------- texture
def strand_alpha_texture(root_srgb, tip_srgb, *, seed: int = 0, width: int = C.CARD_TEXTURE_WIDTH,
                         height: int = C.CARD_TEXTURE_HEIGHT, patterns: int = C.CARD_TEXTURE_PATTERNS,
                         strands: int = C.CARD_TEXTURE_STRANDS) -> np.ndarray:
    """The cards' texture: ``(height, width, 4) uint8``, sRGB colour and straight alpha.

    ``patterns`` columns side by side, each ``strands`` thin strands running from the top row (the
    root) down, swaying a little, ending between 70 % and 100 % of the height, narrowing from
    :data:`CARD_STRAND_ROOT_PX` to :data:`CARD_STRAND_TIP_PX` and fading over their last
    :data:`CARD_TIP_FADE`. Colour runs from ``root_srgb`` to ``tip_srgb`` (``(3,)`` sRGB in [0, 1]),
    each strand a little lighter or darker; where no strand is, the colour is the gradient's (a
    filtered edge takes no dark fringe) and alpha is 0. A pattern's outer 10 % stays clear, so a
    card's edge never cuts a strand.
    """
    rng = np.random.default_rng(seed)
    root, tip = (np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0) for v in (root_srgb, tip_srgb))
    col = width // patterns
    y = (np.arange(height) + 0.5) / height  # 0 at the root (top row), 1 at the tip
    x = np.arange(col) + 0.5
    gradient = root[None] * (1.0 - y[:, None]) + tip[None] * y[:, None]  # (H, 3)
    out = np.zeros((height, width, 4))
    for p in range(patterns):
        x0 = rng.uniform(0.1, 0.9, strands) * col
        start, end = rng.uniform(0.0, 0.05, strands), rng.uniform(0.7, 1.0, strands)
        amp, freq, phase = rng.uniform(0.3, 1.6, strands), rng.uniform(0.5, 1.6, strands), rng.uniform(0, 6.3, strands)
        shade = np.clip(1.0 + 0.08 * rng.standard_normal(strands), 0.75, 1.25)
        centre = x0[:, None] + amp[:, None] * np.sin(2 * np.pi * freq[:, None] * y[None] + phase[:, None])
        along = np.clip((y[None] - start[:, None]) / (end - start)[:, None], 0.0, 1.0)  # (n, H)
        inside = (y[None] >= start[:, None]) & (y[None] <= end[:, None])
        half = 0.5 * (C.CARD_STRAND_ROOT_PX + (C.CARD_STRAND_TIP_PX - C.CARD_STRAND_ROOT_PX) * along)
        dist = np.abs(x[None, None] - centre[:, :, None])  # (n, H, col)
        # a box-filtered line of width 2 half: its coverage of each pixel
        cover = np.clip(np.minimum(half[:, :, None] + 0.5 - dist, 2.0 * half[:, :, None]), 0.0, 1.0)
        fade = np.clip((1.0 - along) / C.CARD_TIP_FADE, 0.0, 1.0) * inside
        a = cover * fade[:, :, None]
        alpha = 1.0 - np.prod(1.0 - a, axis=0)
        weight = a.sum(axis=0)
        mean_shade = np.where(weight > 1e-9, np.einsum("nhc,n->hc", a, shade) / np.maximum(weight, 1e-9), 1.0)
        rgb = gradient[:, None] * mean_shade[:, :, None]
        out[:, p * col:(p + 1) * col, :3] = rgb
        out[:, p * col:(p + 1) * col, 3] = alpha
    if patterns * col < width:  # leftover columns: clear
        out[:, patterns * col:, :3] = gradient[:, None]
    return np.round(np.clip(out, 0.0, 1.0) * 255).astype(np.uint8)
