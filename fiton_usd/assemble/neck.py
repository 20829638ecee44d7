"""Neck loops for models that do not store one: a plane cut through the neck.

The open models store their neck loop (an edge loop of the quad mesh). Official
SMPL-family bodies do not, so :func:`plane_cut` cuts the mesh with the plane
half-way between the neck and head joints, perpendicular to the neck: every
triangle crossing it is split, the new vertices (on the crossed edges) form
the loop, and each remembers its edge and parameter so weights and UVs can be
interpolated onto it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import InputError
from ..models._topology import boundary_loops

log = logging.getLogger(__name__)

__all__ = ["PlaneCut", "plane_cut", "interpolate_at_cut"]


@dataclass(frozen=True)
class PlaneCut:
    """The part of a mesh below a plane.

    Attributes:
        points: ``(V', 3)``: the original points, then one per crossed edge.
        triangles: ``(F', 3)`` the kept triangles (the component of the seed).
        loop: the new vertices around the cut, in boundary order.
        edges: ``(V' - V, 2)`` the original edge each new vertex lies on, and
            ``t`` ``(V' - V,)`` its position along it (0 at the first end).
    """

    points: np.ndarray
    triangles: np.ndarray
    loop: np.ndarray
    edges: np.ndarray
    t: np.ndarray


def plane_cut(points: np.ndarray, triangles: np.ndarray, origin: np.ndarray, normal: np.ndarray,
              seed_vertex: int) -> PlaneCut:
    """Cut ``triangles`` with the plane (``origin``, ``normal``); keep the seed's side and component.

    Raises:
        InputError: the plane does not cut the mesh around the seed's part.
    """
    points = np.asarray(points, dtype=np.float64)
    normal = np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal)
    d = (points - origin) @ normal
    d = np.where(np.abs(d) < 1e-9, -1e-9, d)  # nothing lies exactly on the plane
    above = d > 0
    new_of: dict[tuple[int, int], int] = {}
    new_points, new_edges, new_t = [], [], []

    def cross(a: int, b: int) -> int:
        key = (a, b) if a < b else (b, a)
        if key not in new_of:
            t = d[key[0]] / (d[key[0]] - d[key[1]])
            new_of[key] = len(points) + len(new_points)
            new_points.append(points[key[0]] + t * (points[key[1]] - points[key[0]]))
            new_edges.append(key)
            new_t.append(t)
        return new_of[key]

    kept = []
    for tri in np.asarray(triangles).tolist():
        flags = [bool(above[v]) for v in tri]
        n_above = sum(flags)
        if n_above == 0:
            kept.append(tri)
            continue
        if n_above == 3:
            continue
        # rotate so the vertex alone on its side comes first (keeps the winding)
        odd = flags.index(True) if n_above == 1 else flags.index(False)
        a, b, c = tri[odd:] + tri[:odd]
        ab, ac = cross(a, b), cross(a, c)
        if n_above == 2:  # a is below
            kept.append([a, ab, ac])
        else:  # a is above: the quad b, c, ac, ab stays
            kept += [[ab, b, c], [ab, c, ac]]
    if not new_points:
        raise InputError("the neck plane does not cut the mesh; check the model's neck and head joints")
    all_points = np.vstack([points, np.array(new_points)])
    kept = np.array(kept, dtype=np.int64)
    # keep the seed's connected part only (a hand raised above the plane is another part)
    n = len(all_points)
    e = np.concatenate([kept[:, [0, 1]], kept[:, [1, 2]], kept[:, [2, 0]]])
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    kept = kept[label[kept[:, 0]] == label[seed_vertex]]
    first_new = len(points)
    loops = [lp for lp in boundary_loops(kept) if (lp >= first_new).all()]
    if not loops:
        raise InputError("the neck plane does not cut around the neck (no closed loop of cut vertices)")
    loop = min(loops, key=lambda lp: np.linalg.norm(all_points[lp].mean(axis=0) - origin))
    return PlaneCut(all_points, kept, loop, np.array(new_edges), np.array(new_t))


def interpolate_at_cut(values: np.ndarray, cut: PlaneCut) -> np.ndarray:
    """``values (V, ...)`` per original vertex, extended to the cut's new vertices by lerp."""
    a, b = cut.edges[:, 0], cut.edges[:, 1]
    t = cut.t.reshape(-1, *([1] * (values.ndim - 1)))
    return np.concatenate([values, values[a] * (1 - t) + values[b] * t])
