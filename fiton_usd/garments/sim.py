"""XPBD cloth: drape a pattern-cut, sewn cloth mesh on a body (or settle one already on it).

The solver is XPBD (Macklin, Müller & Chentanez 2016, *XPBD: position-based
simulation of compliant constrained dynamics*) with Müller et al.'s *small steps*
(2019): many substeps of one iteration each. Within a substep the constraint
groups are solved one after another. Stretch, area and seam constraints are
greedily graph-coloured once; each colour (constraints sharing no movable vertex)
is one vectorised numpy update, so a pass is exactly a Gauss–Seidel sweep in colour
order. Bending (soft, and linear in the positions) and self-collision are one Jacobi
pass each: corrections summed per vertex and divided by the number of constraints
on the vertex (Macklin et al. 2014, *Unified particle physics*, §4.2); bending is
then a single precomputed sparse matrix product. Fully deterministic. The Lagrange
multipliers start at zero in every pass (exact XPBD for one iteration per substep).

Constraints and where their compliance ``α`` (m/N-like, inverse stiffness) comes from:

* stretch: distance of every mesh edge to its rest length (from ``rest_xy``);
  ``α = l² / (3 · fabric.stretch · A_e)``, ``A_e`` a third of the adjacent rest areas
  (3 A_e / l² = √3/2 for equilateral triangles: the spring constant of a triangular
  lattice of Young's modulus × thickness ``fabric.stretch``);
* area (the in-plane shear/compression resistance): triangle area to rest area,
  ``α = A₀ / fabric.shear``;
* bending: the isometric quadratic bending energy of Bergou et al. 2006 (*A quadratic
  bending model for inextensible surfaces*) over each interior edge's four vertices,
  exact for a flat rest shape (a pattern); a linear vector constraint ``C = Σ Kᵢ xᵢ``
  with ``α = (A₀ + A₁) / (3 · fabric.bend)``;
* seams: zero rest length between sewn vertex pairs, stiffness ramped in over
  ``seam_ramp_time`` and the closing speed capped;
* attachments: listed vertices pulled (compliant, zero rest length) towards where they
  started or a given target until ``attachment_release_time``;
* self-collision: vertex–vertex minimum distance (spatial hash in numpy, pairs close in
  the rest shape or within two rings of the mesh excluded);
* body: each vertex near the body keeps to the outside of the tangent plane at its
  closest body point, ``fabric.thickness + collision_margin`` away, with position-based
  Coulomb friction (Macklin et al. 2014 §6.1); contacts are found once per step.

Pinned vertices have infinite mass. :func:`step_reference` is the same step written
with one Python loop per constraint, tested against :func:`step`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError, ShapeError
from ._types import ClothMesh, Fabric
from .collision import BodyCollider

log = logging.getLogger(__name__)

__all__ = ["SimSettings", "ClothSystem", "ClothState", "SimResult", "step", "step_reference", "simulate", "relax",
           "close_pairs"]

#: Standard gravity, m/s².
STANDARD_GRAVITY = 9.80665

#: Self-collision distance when none is set, as a fraction of the median rest edge length: half an edge
#: keeps vertices of two layers from passing between each other's vertices.
SELF_DISTANCE_EDGE_FRACTION = 0.5

#: Pairs closer than this many self-collision distances in the flat pattern never collide (they are neighbours).
SELF_REST_EXCLUSION = 2.5

#: Self-collision pairs are searched once per step within this many self-collision distances (room to move).
SELF_SEARCH_FACTOR = 1.5

#: Body contacts are gathered once per step for vertices within this many collision margins (plus one step
#: of travel) of the body.
CONTACT_BAND_FACTOR = 2.0


@dataclass(frozen=True)
class SimSettings:
    """Settings of a cloth simulation (SI units).

    Attributes:
        dt: step, s (one frame at 60 Hz).
        substeps: XPBD substeps per step ("small steps").
        iterations: constraint iterations per substep.
        gravity: m/s², Y up.
        gravity_ramp_time: s over which gravity rises linearly from 0 (0: full at once).
        damping: 1/s; velocities decay as ``exp(-damping · t)``.
        collision_margin: m, added to ``fabric.thickness`` for the distance kept from the body.
        self_collision: vertex–vertex self-collision on/off.
        self_distance: m, the minimum distance between non-neighbouring cloth vertices;
            ``None``: half the median rest edge length, at least twice the fabric thickness.
        stop_speed: m/s; the cloth is at rest when no vertex is faster...
        stop_steps: ...for this many consecutive steps (after seams and attachments have settled in).
        max_steps: steps at most.
        attachment_release_time: s after which attachments let go.
        attachment_compliance: m/N of the attachment springs.
        seam_ramp_time: s over which the seam stiffness ramps up (0: full at once).
        seam_compliance: m/N of a fully ramped seam.
        seam_max_speed: m/s, the fastest a seam closes.
        relaxation: over-relaxation ``ω`` of the Jacobi self-collision pass (0 to 2).
        track_energy: record the total energy after every step (``SimResult.energy``;
            costs a tenth of a short relax, so relaxes skip it).
    """

    dt: float = 1.0 / 60.0
    substeps: int = 10
    iterations: int = 1
    gravity: tuple[float, float, float] = (0.0, -STANDARD_GRAVITY, 0.0)
    gravity_ramp_time: float = 0.0
    damping: float = 2.0
    collision_margin: float = 0.002
    self_collision: bool = True
    self_distance: float | None = None
    stop_speed: float = 0.02
    stop_steps: int = 10
    max_steps: int = 600
    attachment_release_time: float = 0.5
    attachment_compliance: float = 1e-4
    seam_ramp_time: float = 0.5
    seam_compliance: float = 1e-6
    seam_max_speed: float = 0.5
    relaxation: float = 1.5
    track_energy: bool = True

    def __post_init__(self):
        for name in ("dt", "substeps", "iterations", "max_steps", "stop_steps"):
            if not getattr(self, name) > 0:
                raise InputError(f"SimSettings.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("damping", "collision_margin", "stop_speed", "attachment_release_time", "seam_ramp_time",
                     "gravity_ramp_time", "attachment_compliance", "seam_compliance", "seam_max_speed"):
            if not getattr(self, name) >= 0:
                raise InputError(f"SimSettings.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.relaxation < 2:
            raise InputError(f"SimSettings.relaxation must be in (0, 2), got {self.relaxation!r}")
        if self.self_distance is not None and not self.self_distance > 0:
            raise InputError(f"SimSettings.self_distance must be > 0 metres or None, got {self.self_distance!r}")


@dataclass
class ClothState:
    """Positions ``x (V, 3)`` m, velocities ``v (V, 3)`` m/s and time ``t`` s of the cloth."""

    x: np.ndarray
    v: np.ndarray
    t: float = 0.0


@dataclass
class SimResult:
    """What :func:`simulate` returns.

    Attributes:
        points: ``(V, 3) float64`` metres, final positions.
        steps: steps taken.
        seconds: wall-clock seconds.
        converged: the stop rule was met (the cloth came to rest) before ``max_steps``.
        max_speed: ``(steps,)`` m/s, the fastest free vertex after each step.
        energy: ``(steps,)`` J, kinetic + gravitational + elastic (stretch, area, bending) after each step
            (empty unless ``SimSettings.track_energy``).
        penetrations: vertices deeper than the collision margin inside the body at the end (0 without a body).
    """

    points: np.ndarray
    steps: int
    seconds: float
    converged: bool
    max_speed: np.ndarray
    energy: np.ndarray
    penetrations: int
    velocities: np.ndarray = field(repr=False, default=None)


def _rest_geometry(triangles: np.ndarray, rest_xy: np.ndarray):
    """Edges, rest lengths, areas and bending stencils of a face-varying flat rest shape."""
    f = len(triangles)
    e1 = rest_xy[:, 1] - rest_xy[:, 0]
    e2 = rest_xy[:, 2] - rest_xy[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])  # (F,)
    # half-edges: local corner a -> b, opposite corner o
    local = np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1]])
    a = triangles[:, local[:, 0]].ravel()  # (3F,) face-major
    b = triangles[:, local[:, 1]].ravel()
    face = np.repeat(np.arange(f), 3)
    corner_a, corner_b, corner_o = (np.tile(local[:, k], f) for k in range(3))
    length = np.linalg.norm(rest_xy[face, corner_b] - rest_xy[face, corner_a], axis=1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (int(triangles.max()) + 1) + hi
    uniq, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    edges = np.stack([lo, hi], axis=1)[np.unique(inverse, return_index=True)[1]]
    rest_length = np.bincount(inverse, weights=length) / counts
    edge_area = np.bincount(inverse, weights=np.repeat(area, 3)) / 3.0
    # interior edges (exactly two faces): the bending stencil x0, x1 (edge), x2, x3 (wings)
    order = np.argsort(inverse, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = np.flatnonzero(counts == 2)
    h0, h1 = order[starts[two]], order[starts[two] + 1]
    x0, x1 = a[h0], b[h0]

    def cot_at(h, at_a):
        """cot of the rest angle of half-edge h's face at its corner a (or b) between the edge and the wing."""
        fa, ca, cb, co = face[h], corner_a[h], corner_b[h], corner_o[h]
        origin = np.where(at_a, ca, cb)
        other = np.where(at_a, cb, ca)
        u = rest_xy[fa, other] - rest_xy[fa, origin]
        w = rest_xy[fa, co] - rest_xy[fa, origin]
        cross = np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
        return (u * w).sum(axis=1) / np.maximum(cross, 1e-300)

    x0_is_a1 = a[h1] == x0
    c01 = cot_at(h0, np.ones(len(h0), bool))
    c03 = cot_at(h0, np.zeros(len(h0), bool))
    c02 = cot_at(h1, x0_is_a1)
    c04 = cot_at(h1, ~x0_is_a1)
    wings = np.stack([triangles[face[h0], corner_o[h0]], triangles[face[h1], corner_o[h1]]], axis=1)
    bend_vertices = np.column_stack([x0, x1, wings])
    bend_k = np.stack([c03 + c04, c01 + c02, -c01 - c03, -c02 - c04], axis=1)
    bend_area = area[face[h0]] + area[face[h1]]
    return edges, rest_length, edge_area, area, bend_vertices, bend_k, bend_area


def _ring_pairs(n: int, links: np.ndarray, rings: int) -> np.ndarray:
    """Sorted keys ``i · n + j`` (i < j) of vertex pairs within ``rings`` steps over ``links (L, 2)``."""
    import scipy.sparse as sp

    adj = sp.coo_matrix((np.ones(2 * len(links)), (links.ravel(), links[:, ::-1].ravel())), shape=(n, n)).tocsr()
    adj = (adj + sp.identity(n, format="csr")).astype(bool).astype(np.float64)
    reach = adj
    for _ in range(rings - 1):
        reach = (reach @ adj).astype(bool).astype(np.float64)
    reach = sp.triu(reach, k=1).tocoo()
    return np.unique(reach.row.astype(np.int64) * n + reach.col)


def colour_constraints(vertices: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, list[slice]]:
    """Greedy graph colouring: constraints of one colour share no movable vertex.

    Args:
        vertices: ``(C, m) int64`` the vertices of each constraint.
        weights: ``(V,)`` inverse masses; vertices with weight 0 (pinned) never conflict.

    Returns:
        ``order (C,)`` constraint ids sorted by colour (stable) and one ``slice`` of ``order`` per colour.
    """
    used: dict[int, int] = {}
    colour = np.empty(len(vertices), dtype=np.int64)
    movable = None if weights is None else weights > 0
    for c_id, ids in enumerate(vertices.tolist()):
        ids = [v for v in ids if movable is None or movable[v]]
        mask = 0
        for v in ids:
            mask |= used.get(v, 0)
        free_bit = (~mask) & (mask + 1)  # the lowest colour no vertex of this constraint uses yet
        colour[c_id] = free_bit.bit_length() - 1
        for v in ids:
            used[v] = used.get(v, 0) | free_bit
    order = np.argsort(colour, kind="stable")
    counts = np.bincount(colour) if len(colour) else np.zeros(0, dtype=np.int64)
    ends = np.cumsum(counts)
    return order, [slice(int(e - c), int(e)) for c, e in zip(counts, ends, strict=True) if c > 0]


class ClothSystem:
    """The constraints of a cloth, built once from its mesh and fabric.

    Args:
        cloth: the cloth mesh; ``cloth.points`` are the start positions.
        fabric: its fabric.
        pins: vertex ids held fixed (infinite mass), or ``None``.
        self_distance: m, see :class:`SimSettings`.

    Raises:
        ShapeError / InputError: on mis-shaped or inconsistent mesh arrays.
    """

    def __init__(self, cloth: ClothMesh, fabric: Fabric, pins: np.ndarray | None = None, *,
                 self_distance: float | None = None):
        points = np.asarray(cloth.points, dtype=np.float64)
        triangles = np.asarray(cloth.triangles, dtype=np.int64)
        rest_xy = np.asarray(cloth.rest_xy, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ShapeError(f"cloth.points must have shape (V, 3), got {points.shape}")
        if triangles.ndim != 2 or triangles.shape[1] != 3 or len(triangles) == 0:
            raise ShapeError(f"cloth.triangles must have shape (F, 3) with F > 0, got {triangles.shape}")
        if rest_xy.shape != (len(triangles), 3, 2):
            raise ShapeError(f"cloth.rest_xy must have shape ({len(triangles)}, 3, 2), got {rest_xy.shape}")
        if triangles.min() < 0 or triangles.max() >= len(points):
            raise InputError(f"cloth.triangles refer to vertex ids {triangles.min()}..{triangles.max()} "
                             f"but there are {len(points)} points")
        for name in ("stretch", "shear", "bend", "density"):
            if not getattr(fabric, name) > 0:
                raise InputError(f"fabric.{name} must be > 0, got {getattr(fabric, name)!r}")
        n = len(points)
        self.n = n
        self.start = points.copy()
        self.fabric = fabric
        (self.edges, self.rest_length, edge_area, self.area, self.bend_vertices, self.bend_k,
         bend_area) = _rest_geometry(triangles, rest_xy)
        self.triangles = triangles
        self.stretch_alpha = self.rest_length ** 2 / (3.0 * fabric.stretch * np.maximum(edge_area, 1e-300))
        self.area_alpha = self.area / fabric.shear
        self.bend_alpha = bend_area / (3.0 * fabric.bend)
        # masses: a third of each adjacent rest triangle
        mass = np.bincount(triangles.ravel(), weights=np.repeat(self.area * fabric.density / 3.0, 3), minlength=n)
        self.mass = mass
        inv = np.where(mass > 0, 1.0 / np.where(mass > 0, mass, 1.0), 0.0)
        if pins is not None:
            pins = np.asarray(pins, dtype=np.int64).ravel()
            if len(pins) and (pins.min() < 0 or pins.max() >= n):
                raise InputError(f"pins must be vertex ids in [0, {n}), got {pins.min()}..{pins.max()}")
            inv[pins] = 0.0
        self.inv_mass = inv
        self.free = inv > 0
        seams = np.asarray(cloth.seams, dtype=np.int64).reshape(-1, 2)
        if len(seams) and (seams.min() < 0 or seams.max() >= n):
            raise InputError(f"cloth.seams refer to vertex ids {seams.min()}..{seams.max()}, there are {n} points")
        # Gauss–Seidel in colour order: constraint arrays are permuted so that each colour is a contiguous slice
        order, self.stretch_colours = colour_constraints(self.edges, inv)
        self.edges, self.rest_length, self.stretch_alpha = (x[order] for x in (self.edges, self.rest_length,
                                                                               self.stretch_alpha))
        order, self.area_colours = colour_constraints(self.triangles, inv)
        self.area_triangles, self.area_rest, self.area_alpha = (self.triangles[order], self.area[order],
                                                                self.area_alpha[order])
        self.cache: dict = {}  # per-substep-length operators (the bending matrix)
        order, self.seam_colours = colour_constraints(seams, inv)
        self.seams = seams[order]
        self.attachments = {name: np.asarray(ids, dtype=np.int64).ravel() for name, ids in cloth.attachments.items()}
        for name, ids in self.attachments.items():
            if len(ids) and (ids.min() < 0 or ids.max() >= n):
                raise InputError(f"attachment {name!r} refers to vertex ids outside [0, {n})")
        # self-collision distance and the pairs that never collide
        median_edge = float(np.median(self.rest_length))
        self.self_distance = (self_distance if self_distance is not None
                              else max(SELF_DISTANCE_EDGE_FRACTION * median_edge, 2.0 * fabric.thickness))
        self.excluded = self._excluded_pairs(triangles, rest_xy, np.asarray(cloth.face_panel, dtype=np.int64))

    def _excluded_pairs(self, triangles, rest_xy, face_panel) -> np.ndarray:
        """Sorted keys of pairs that are neighbours: within two rings (edges and seams) or close in the pattern."""
        from scipy.spatial import cKDTree

        n = self.n
        keys = [_ring_pairs(n, np.concatenate([self.edges, self.seams]), 2)]
        if len(face_panel) != len(triangles):
            face_panel = np.zeros(len(triangles), dtype=np.int64)
        corner_vertex = triangles.ravel()
        corner_panel = np.repeat(face_panel, 3)
        corner_xy = rest_xy.reshape(-1, 2)
        for panel in np.unique(corner_panel):
            sel = corner_panel == panel
            vid, first = np.unique(corner_vertex[sel], return_index=True)
            pairs = cKDTree(corner_xy[sel][first]).query_pairs(SELF_REST_EXCLUSION * self.self_distance,
                                                               output_type="ndarray")
            if len(pairs):
                i, j = vid[pairs[:, 0]], vid[pairs[:, 1]]
                keys.append(np.minimum(i, j) * n + np.maximum(i, j))
        return np.unique(np.concatenate(keys))

    def elastic_energy(self, x: np.ndarray) -> float:
        """Stretch + area + bending energy of positions ``x (V, 3)``, J."""
        d = x[self.edges[:, 1]] - x[self.edges[:, 0]]
        c = np.linalg.norm(d, axis=1) - self.rest_length
        e = 0.5 * np.sum(c * c / self.stretch_alpha)
        t = x[self.triangles]
        c = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) - self.area
        e += 0.5 * np.sum(c * c / self.area_alpha)
        cb = np.einsum("bk,bki->bi", self.bend_k, x[self.bend_vertices])
        e += 0.5 * np.sum(np.einsum("bi,bi->b", cb, cb) / self.bend_alpha)
        return float(e)


def close_pairs(points: np.ndarray, radius: float) -> np.ndarray:
    """Pairs of points closer than ``radius``: a spatial hash (cells of ``radius``) in numpy.

    Args:
        points: ``(n, 3) float64`` metres.
        radius: metres, > 0.

    Returns:
        ``(P, 2) int64`` pairs ``i < j``, sorted.
    """
    n = len(points)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    cell = np.floor(points / radius).astype(np.int64)
    cell -= cell.min(axis=0) - 1  # a free cell on every side, so neighbour keys never wrap
    dims = cell.max(axis=0) + 2
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    cells, start, count = np.unique(key[order], return_index=True, return_counts=True)
    found = []
    # the cell itself and 13 of its 26 neighbours: each unordered pair of cells is visited once
    offsets = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1) if (dx, dy, dz) >= (0, 0, 0)]
    for dx, dy, dz in offsets:
        target = key + (dx * dims[1] + dy) * dims[2] + dz
        slot = np.minimum(np.searchsorted(cells, target), len(cells) - 1)
        hit = cells[slot] == target
        n_hit = np.where(hit, count[slot], 0)
        total = int(n_hit.sum())
        if total == 0:
            continue
        i = np.repeat(np.arange(n), n_hit)
        within = np.arange(total) - np.repeat(np.cumsum(n_hit) - n_hit, n_hit)
        j = order[np.repeat(start[slot], n_hit) + within]
        keep = (i < j) if (dx, dy, dz) == (0, 0, 0) else np.ones(total, dtype=bool)
        found.append(np.stack([np.minimum(i, j)[keep], np.maximum(i, j)[keep]], axis=1))
    if not found:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.concatenate(found)
    d = points[pairs[:, 1]] - points[pairs[:, 0]]
    pairs = pairs[np.einsum("ij,ij->i", d, d) < radius * radius]
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


# ---------------------------------------------------------------------------------------------------------------
# the step: shared scaffolding


@dataclass
class _Contacts:
    """Per-step contact sets: body planes and self-collision candidate pairs."""

    body_ids: np.ndarray
    body_normal: np.ndarray
    body_point: np.ndarray
    self_pairs: np.ndarray


def _margin(system: ClothSystem, settings: SimSettings) -> float:
    return system.fabric.thickness + settings.collision_margin


def _ramp(t: float, duration: float) -> float:
    return 1.0 if duration <= 0 else min(1.0, t / duration)


def _attachment_targets(system: ClothSystem, targets: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """Vertex ids ``(A,)`` and target positions ``(A, 3)`` of every attachment."""
    targets = targets or {}
    unknown = sorted(set(targets) - set(system.attachments))
    if unknown:
        raise InputError(f"targets name attachments {unknown!r} that the cloth does not have; "
                         f"it has {sorted(system.attachments)!r}")
    ids, pos = [np.zeros(0, dtype=np.int64)], [np.zeros((0, 3))]
    for name, vid in system.attachments.items():
        goal = targets.get(name)
        goal = system.start[vid] if goal is None else np.asarray(goal, dtype=np.float64).reshape(-1, 3)
        if len(goal) != len(vid):
            raise ShapeError(f"target of attachment {name!r} must have shape ({len(vid)}, 3), got {goal.shape}")
        ids.append(vid)
        pos.append(goal)
    return np.concatenate(ids), np.concatenate(pos)


def _find_contacts(state: ClothState, system: ClothSystem, collider: BodyCollider | None,
                   settings: SimSettings, pair_finder: Callable) -> tuple[np.ndarray, _Contacts]:
    """Push start positions out of the body (no velocity gained) and gather this step's contacts."""
    x = state.x.copy()
    margin = _margin(system, settings)
    ids, normal, point = np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3))
    if collider is not None:
        speed = np.sqrt(np.einsum("ij,ij->i", state.v, state.v))
        band = CONTACT_BAND_FACTOR * margin + speed * settings.dt
        candidates = np.flatnonzero(system.free & collider.near(x, float(band.max(initial=0.0))))
        distance, n, q = collider.signed_distance(x[candidates])
        inside = distance < margin
        x[candidates[inside]] += (margin - distance[inside])[:, None] * n[inside]
        near = distance < band[candidates]
        ids, normal, point = candidates[near], n[near], q[near]
    pairs = np.zeros((0, 2), dtype=np.int64)
    if settings.self_collision:
        pairs = pair_finder(x, SELF_SEARCH_FACTOR * system.self_distance)
        if len(pairs):
            keys = pairs[:, 0] * system.n + pairs[:, 1]
            slot = np.minimum(np.searchsorted(system.excluded, keys), max(len(system.excluded) - 1, 0))
            pairs = pairs[system.excluded[slot] != keys] if len(system.excluded) else pairs
            pairs = pairs[system.free[pairs[:, 0]] | system.free[pairs[:, 1]]]
    return x, _Contacts(ids, normal, point, pairs)


def _brute_pairs(points: np.ndarray, radius: float) -> np.ndarray:
    """Reference for :func:`close_pairs`: every pair tested."""
    found = [(i, j) for i in range(len(points)) for j in range(i + 1, len(points))
             if np.sum((points[j] - points[i]) ** 2) < radius * radius]
    return np.array(found, dtype=np.int64).reshape(-1, 2)


def _advance(state: ClothState, system: ClothSystem, collider: BodyCollider | None, settings: SimSettings,
             targets: dict | None, solve: Callable, pair_finder: Callable) -> ClothState:
    """One step of ``settings.dt``: contacts, then substeps (predict, ``solve`` the constraints, update velocity)."""
    x, contacts = _find_contacts(state, system, collider, settings, pair_finder)
    v = state.v.copy()
    t = state.t
    h = settings.dt / settings.substeps
    gravity = np.asarray(settings.gravity, dtype=np.float64)
    attach_ids, attach_pos = _attachment_targets(system, targets)
    free = system.free[:, None]
    decay = np.exp(-settings.damping * h)
    for _ in range(settings.substeps):
        v = v + free * (h * _ramp(t + h, settings.gravity_ramp_time)) * gravity
        previous = x
        p = x + h * v
        attached = t < settings.attachment_release_time
        p = solve(p, previous, system, contacts, settings, h, t,
                  attach_ids if attached else attach_ids[:0], attach_pos if attached else attach_pos[:0])
        v = free * (p - previous) / h * decay
        x = np.where(free, p, previous)
        t += h
    return ClothState(x, v, t)


# ---------------------------------------------------------------------------------------------------------------
# the fast solve: each colour of a constraint group vectorised (its constraints share no movable vertex)


def _distance_pass(p, w, pairs, rest, alpha_tilde, colours, max_step=None):
    """Distance constraints ``|p_j − p_i| = rest`` (zero rest length allowed), Gauss–Seidel over colours."""
    for sel in colours:
        i, j = pairs[sel, 0], pairs[sel, 1]
        d = p[j] - p[i]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        wi, wj = w[i], w[j]
        wsum = wi + wj
        denom = wsum + alpha_tilde[sel]
        dlam = -(length - rest[sel]) / np.where(denom > 0, denom, 1.0)
        if max_step is not None:
            dlam = np.clip(dlam * wsum, -max_step, max_step) / np.where(wsum > 0, wsum, 1.0)
        n = (dlam / np.where(length > 1e-12, length, 1.0))[:, None] * d
        p[i] -= wi[:, None] * n
        p[j] += wj[:, None] * n
    return p


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(n, 3)`` arrays (faster than ``np.cross`` for this one case)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _area_pass(p, w, triangles, rest_area, alpha_tilde, colours):
    """Triangle area constraints ``A(p) = A₀``, Gauss–Seidel over colours."""
    for sel in colours:
        t = triangles[sel]
        i0, i1, i2 = t[:, 0], t[:, 1], t[:, 2]
        a = p[i0]
        e1, e2 = p[i1] - a, p[i2] - a
        cross = _cross(e1, e2)
        twice = np.sqrt(np.einsum("ij,ij->i", cross, cross))
        nrm = cross / np.where(twice > 1e-300, twice, 1.0)[:, None]
        # ∂A/∂x_k = ½ n × (x_{k+2} − x_{k+1}); its squared length is a quarter of that edge's
        opposite = (e2 - e1, -e2, e1)
        w0, w1, w2 = w[i0], w[i1], w[i2]
        denom = 0.25 * (w0 * np.einsum("ij,ij->i", opposite[0], opposite[0])
                        + w1 * np.einsum("ij,ij->i", e2, e2) + w2 * np.einsum("ij,ij->i", e1, e1)) + alpha_tilde[sel]
        dlam = -(0.5 * twice - rest_area[sel]) / np.where(denom > 0, denom, 1.0)
        for vid, wv, edge in zip((i0, i1, i2), (w0, w1, w2), opposite, strict=True):
            p[vid] += (0.5 * wv * dlam)[:, None] * _cross(nrm, edge)
    return p


def _bend_operator(system: ClothSystem, alpha_tilde: np.ndarray):
    """The Jacobi bending pass as one sparse ``(V, V)`` matrix ``B``: the pass is ``p − B p`` (it is linear)."""
    import scipy.sparse as sp

    ids, k, w = system.bend_vertices, system.bend_k, system.inv_mass
    wk = w[ids]
    denom = np.einsum("bk,bk->b", wk, k * k) + alpha_tilde
    coef = (wk * k) / np.where(denom > 0, denom, 1.0)[:, None]  # (B, 4): Δp_m = −coef_m · Σ_n k_n p_n
    count = np.bincount(ids.ravel(), weights=(wk.ravel() > 0).astype(np.float64), minlength=system.n)
    rows = np.repeat(ids, 4, axis=1).ravel()
    cols = np.tile(ids, (1, 4)).ravel()
    vals = (coef[:, :, None] * k[:, None, :]).ravel() / np.maximum(count, 1.0)[rows]
    return sp.csr_matrix((vals, (rows, cols)), shape=(system.n, system.n))


def _bend_pass(p, system: ClothSystem, h: float):
    """Isometric bending ``C = Σ Kᵢ pᵢ = 0`` (a 3-vector per interior edge), one Jacobi pass averaged per vertex."""
    if not len(system.bend_vertices):
        return p
    key = ("bend", h)
    if key not in system.cache:
        system.cache[key] = _bend_operator(system, system.bend_alpha / (h * h))
    return p - system.cache[key] @ p


def _self_pass(p, w, pairs, distance, omega):
    """Vertex pairs kept at least ``distance`` apart (rigid inequality), one Jacobi pass averaged per vertex."""
    i, j = pairs[:, 0], pairs[:, 1]
    d = p[j] - p[i]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    c = np.minimum(length - distance, 0.0)
    wi, wj = w[i], w[j]
    wsum = wi + wj
    dlam = -c / np.where(wsum > 0, wsum, 1.0)
    n = (dlam / np.where(length > 1e-12, length, 1.0))[:, None] * d
    ids = pairs.ravel()
    active = np.stack([wi, wj], axis=1).ravel() * np.repeat(c < 0, 2) > 0
    count = np.bincount(ids, weights=active.astype(np.float64), minlength=len(p))
    delta = np.stack([-wi[:, None] * n, wj[:, None] * n], axis=1).reshape(-1, 3)
    total = np.stack([np.bincount(ids, weights=delta[:, k], minlength=len(p)) for k in range(3)], axis=1)
    return p + omega * total / np.maximum(count, 1.0)[:, None]


def _pin_pass(p, w, ids, goal, alpha_tilde):
    """Compliant zero-length springs pulling ``p[ids]`` towards fixed ``goal`` positions."""
    wi = w[ids]
    factor = wi / (wi + alpha_tilde) if alpha_tilde > 0 else (wi > 0).astype(np.float64)
    p[ids] += factor[:, None] * (goal - p[ids])
    return p


def _body_pass(p, previous, contacts: _Contacts, margin: float, friction: float):
    """Keep contact vertices outside their tangent planes; Coulomb friction on the tangential motion."""
    ids = contacts.body_ids
    if len(ids) == 0:
        return p
    n = contacts.body_normal
    q = p[ids]
    depth = np.maximum(margin - np.einsum("ij,ij->i", q - contacts.body_point, n), 0.0)
    q = q + depth[:, None] * n
    # friction: the tangential displacement over the substep is removed up to μ × the normal correction
    move = q - previous[ids]
    tangent = move - np.einsum("ij,ij->i", move, n)[:, None] * n
    length = np.sqrt(np.einsum("ij,ij->i", tangent, tangent))
    scale = np.minimum(friction * depth / np.where(length > 0, length, 1.0), 1.0)
    p[ids] = q - scale[:, None] * tangent
    return p


def _solve_fast(p, previous, system: ClothSystem, contacts: _Contacts, settings: SimSettings, h: float, t: float,
                attach_ids, attach_pos):
    w, h2 = system.inv_mass, h * h
    p = p.copy()
    for _ in range(settings.iterations):
        p = _distance_pass(p, w, system.edges, system.rest_length, system.stretch_alpha / h2, system.stretch_colours)
        p = _area_pass(p, w, system.area_triangles, system.area_rest, system.area_alpha / h2, system.area_colours)
        p = _bend_pass(p, system, h)
        if len(system.seams):
            alpha = settings.seam_compliance / max(_ramp(t + h, settings.seam_ramp_time), 1e-9) / h2
            p = _distance_pass(p, w, system.seams, np.zeros(len(system.seams)), np.full(len(system.seams), alpha),
                               system.seam_colours, max_step=settings.seam_max_speed * h)
        if len(attach_ids):
            p = _pin_pass(p, w, attach_ids, attach_pos, settings.attachment_compliance / h2)
        if len(contacts.self_pairs):
            p = _self_pass(p, w, contacts.self_pairs, system.self_distance, settings.relaxation)
        p = _body_pass(p, previous, contacts, _margin(system, settings), system.fabric.friction)
    return p


def step(state: ClothState, system: ClothSystem, collider: BodyCollider | None = None,
         settings: SimSettings = SimSettings(), *, targets: dict | None = None) -> ClothState:
    """Advance the cloth by ``settings.dt`` (vectorised).

    Args:
        state: positions, velocities and time (not modified).
        system: the cloth's constraints.
        collider: the body, or ``None``.
        settings: the simulation settings.
        targets: attachment name → ``(k, 3)`` positions to pull towards (default: where they started).

    Returns:
        The new :class:`ClothState`.
    """
    return _advance(state, system, collider, settings, targets, _solve_fast, close_pairs)


# ---------------------------------------------------------------------------------------------------------------
# the reference solve: one Python loop per constraint, in colour order, the same maths


def _reference_distance(p, w, pairs, rest, alpha_tilde, max_step=None):
    for c_id, (i, j) in enumerate(pairs):
        d = p[j] - p[i]
        length = float(np.sqrt(d @ d))
        wsum = w[i] + w[j]
        denom = wsum + alpha_tilde[c_id]
        dlam = -(length - rest[c_id]) / denom if denom > 0 else 0.0
        if max_step is not None:
            dlam = float(np.clip(dlam * wsum, -max_step, max_step)) / (wsum if wsum > 0 else 1.0)
        n = d / length if length > 1e-12 else d
        p[i] = p[i] - w[i] * dlam * n
        p[j] = p[j] + w[j] * dlam * n
    return p


def _reference_area(p, w, triangles, rest_area, alpha_tilde):
    for t_id, ids in enumerate(triangles):
        a, b, c = p[ids[0]], p[ids[1]], p[ids[2]]
        cross = np.cross(b - a, c - a)
        twice = float(np.sqrt(cross @ cross))
        nrm = cross / twice if twice > 1e-300 else cross
        grads = [0.5 * np.cross(nrm, c - b), 0.5 * np.cross(nrm, a - c), 0.5 * np.cross(nrm, b - a)]
        denom = sum(w[v] * (g @ g) for v, g in zip(ids, grads, strict=True)) + alpha_tilde[t_id]
        dlam = -(0.5 * twice - rest_area[t_id]) / denom if denom > 0 else 0.0
        for v, g in zip(ids, grads, strict=True):
            p[v] = p[v] + w[v] * dlam * g
    return p


def _reference_bend(p, w, vertices, k, alpha_tilde):
    total = [np.zeros(3) for _ in range(len(p))]
    count = [0.0] * len(p)
    for b_id, ids in enumerate(vertices):
        c = sum(k[b_id, m] * p[v] for m, v in enumerate(ids))
        denom = sum(w[v] * k[b_id, m] ** 2 for m, v in enumerate(ids)) + alpha_tilde[b_id]
        dlam = -c / denom if denom > 0 else 0.0 * c
        for m, v in enumerate(ids):
            total[v] = total[v] + w[v] * k[b_id, m] * dlam
            count[v] += 1.0 if w[v] > 0 else 0.0
    return np.array([p[v] + total[v] / max(count[v], 1.0) for v in range(len(p))]).reshape(p.shape)


def _reference_self(p, w, pairs, distance, omega):
    total = [np.zeros(3) for _ in range(len(p))]
    count = [0.0] * len(p)
    for i, j in pairs:
        d = p[j] - p[i]
        length = float(np.sqrt(d @ d))
        c = min(length - distance, 0.0)
        wsum = w[i] + w[j]
        dlam = -c / wsum if wsum > 0 else 0.0
        n = d / length if length > 1e-12 else d
        for v, sign in ((i, -1.0), (j, 1.0)):
            total[v] = total[v] + sign * w[v] * dlam * n
            count[v] += 1.0 if (c < 0 and w[v] > 0) else 0.0
    return np.array([p[v] + omega * total[v] / max(count[v], 1.0) for v in range(len(p))]).reshape(p.shape)


def _reference_body(p, previous, contacts: _Contacts, margin, friction):
    for c_id, v in enumerate(contacts.body_ids):
        n, point = contacts.body_normal[c_id], contacts.body_point[c_id]
        depth = max(margin - (p[v] - point) @ n, 0.0)
        q = p[v] + depth * n
        move = q - previous[v]
        tangent = move - (move @ n) * n
        length = float(np.sqrt(tangent @ tangent))
        p[v] = q - min(friction * depth / (length if length > 0 else 1.0), 1.0) * tangent
    return p


def _solve_reference(p, previous, system: ClothSystem, contacts: _Contacts, settings: SimSettings, h: float,
                     t: float, attach_ids, attach_pos):
    w, h2 = system.inv_mass, h * h
    p = p.copy()
    for _ in range(settings.iterations):
        p = _reference_distance(p, w, system.edges, system.rest_length, system.stretch_alpha / h2)
        p = _reference_area(p, w, system.area_triangles, system.area_rest, system.area_alpha / h2)
        p = _reference_bend(p, w, system.bend_vertices, system.bend_k, system.bend_alpha / h2)
        if len(system.seams):
            alpha = settings.seam_compliance / max(_ramp(t + h, settings.seam_ramp_time), 1e-9) / h2
            p = _reference_distance(p, w, system.seams, np.zeros(len(system.seams)),
                                    np.full(len(system.seams), alpha), max_step=settings.seam_max_speed * h)
        alpha_tilde = settings.attachment_compliance / h2
        for v, goal in zip(attach_ids, attach_pos, strict=True):
            factor = w[v] / (w[v] + alpha_tilde) if alpha_tilde > 0 else float(w[v] > 0)
            p[v] = p[v] + factor * (goal - p[v])
        if len(contacts.self_pairs):
            p = _reference_self(p, w, contacts.self_pairs, system.self_distance, settings.relaxation)
        p = _reference_body(p, previous, contacts, _margin(system, settings), system.fabric.friction)
    return p


def step_reference(state: ClothState, system: ClothSystem, collider: BodyCollider | None = None,
                   settings: SimSettings = SimSettings(), *, targets: dict | None = None) -> ClothState:
    """:func:`step` written with one Python loop per constraint and brute-force pair search (small meshes only)."""
    return _advance(state, system, collider, settings, targets, _solve_reference, _brute_pairs)

# ---------------------------------------------------------------------------------------------------------------
# runs


def _energy(state: ClothState, system: ClothSystem, gravity: np.ndarray) -> float:
    kinetic = 0.5 * np.sum(system.mass * np.einsum("ij,ij->i", state.v, state.v))
    potential = -np.sum(system.mass * (state.x @ gravity))
    return float(kinetic + potential + system.elastic_energy(state.x))


def simulate(cloth: ClothMesh, fabric: Fabric, body: BodyCollider | None = None,
             settings: SimSettings = SimSettings(), *, pins: np.ndarray | None = None, targets: dict | None = None,
             callback: Callable[[int, ClothState], None] | None = None, system: ClothSystem | None = None,
             velocities: np.ndarray | None = None) -> SimResult:
    """Simulate ``cloth`` from ``cloth.points`` until it comes to rest or ``settings.max_steps``.

    Args:
        cloth: the cloth mesh (sewn along ``cloth.seams``, held by ``cloth.attachments`` at first).
        fabric: its fabric.
        body: the body to collide with, or ``None``.
        settings: the simulation settings.
        pins: vertex ids held fixed.
        targets: attachment name → ``(k, 3)`` metres, where the attachment pulls (default: where it started).
        callback: called as ``callback(step_index, state)`` after every step (progress, frames).
        system: a prebuilt :class:`ClothSystem` of the same cloth (skips building it).
        velocities: ``(V, 3)`` m/s start velocities (default zero).

    Returns:
        :class:`SimResult`.
    """
    started = time.perf_counter()
    if system is None:
        system = ClothSystem(cloth, fabric, pins, self_distance=settings.self_distance)
    x = np.asarray(cloth.points, dtype=np.float64).copy()
    v = np.zeros_like(x) if velocities is None else np.asarray(velocities, dtype=np.float64).copy()
    if v.shape != x.shape:
        raise ShapeError(f"velocities must have shape {x.shape}, got {v.shape}")
    state = ClothState(x, v * system.free[:, None], 0.0)
    gravity = np.asarray(settings.gravity, dtype=np.float64)
    settle = max(settings.attachment_release_time if system.attachments else 0.0,
                 settings.seam_ramp_time if len(system.seams) else 0.0, settings.gravity_ramp_time)
    speeds, energies, quiet, converged = [], [], 0, False
    for index in range(settings.max_steps):
        state = step(state, system, body, settings, targets=targets)
        if not np.all(np.isfinite(state.x)):
            from ..errors import RunFailedError

            raise RunFailedError(f"the cloth simulation diverged at step {index} (non-finite positions); "
                                 f"try more substeps than {settings.substeps} or a smaller dt than {settings.dt}")
        speed = float(np.sqrt(np.einsum("ij,ij->i", state.v, state.v)).max()) if len(state.v) else 0.0
        speeds.append(speed)
        if settings.track_energy:
            energies.append(_energy(state, system, gravity))
        if callback is not None:
            callback(index, state)
        quiet = quiet + 1 if (speed < settings.stop_speed and state.t >= settle) else 0
        if quiet >= settings.stop_steps:
            converged = True
            break
    penetrations = 0
    if body is not None:
        distance, _, _ = body.signed_distance(state.x)
        penetrations = int(np.sum(distance < -_margin(system, settings)))
    seconds = time.perf_counter() - started
    log.info("cloth of %d vertices: %d steps in %.2f s, converged=%s, max speed %.3g m/s, %d penetrations",
             system.n, len(speeds), seconds, converged, speeds[-1] if speeds else 0.0, penetrations)
    return SimResult(state.x, len(speeds), seconds, converged, np.asarray(speeds), np.asarray(energies),
                     penetrations, velocities=state.v)


#: Settings of :func:`relax`: no ramps, strong damping, fewer substeps (the cloth starts near its rest).
RELAX_SETTINGS = SimSettings(substeps=4, damping=20.0, attachment_release_time=0.0, seam_ramp_time=0.0,
                             track_energy=False,
                             gravity_ramp_time=0.0, stop_steps=3)


def relax(points: np.ndarray, cloth: ClothMesh, fabric: Fabric, body: BodyCollider | None, steps: int = 20, *,
          settings: SimSettings | None = None, pins: np.ndarray | None = None,
          system: ClothSystem | None = None) -> SimResult:
    """Settle cloth that starts at ``points`` (e.g. a garment transferred onto a new body) for a few steps.

    No ramps, strong damping, collisions on; stops early when the cloth is at rest.

    Args:
        points: ``(V, 3) float64`` metres, the start positions (``cloth.points`` is ignored).
        cloth: the cloth mesh (its rest shape, seams).
        fabric: its fabric.
        body: the body, or ``None``.
        steps: steps at most.
        settings: overrides :data:`RELAX_SETTINGS` (its ``max_steps`` is replaced by ``steps``).
        pins: vertex ids held fixed.
        system: a prebuilt :class:`ClothSystem` of the cloth.

    Returns:
        :class:`SimResult`.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape != np.shape(cloth.points):
        raise ShapeError(f"points must have the cloth's shape {np.shape(cloth.points)}, got {points.shape}")
    if not steps > 0:
        raise InputError(f"steps must be > 0, got {steps!r}")
    settings = replace(settings or RELAX_SETTINGS, max_steps=int(steps))
    moved = replace(cloth, points=points, attachments={})
    if system is None:
        system = ClothSystem(moved, fabric, pins, self_distance=settings.self_distance)
    return simulate(moved, fabric, body, settings, pins=pins, system=system)
