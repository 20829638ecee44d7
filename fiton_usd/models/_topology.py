"""Mesh topology helpers over face arrays: edges, edge loops, boundary loops, triangulation."""

from __future__ import annotations

import logging
from collections import defaultdict

import numpy as np

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = [
    "quads_to_triangles",
    "face_edges",
    "edge_faces",
    "walk_edge_loop",
    "boundary_loops",
    "faces_on_side_of_loop",
]


def quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    """Split quads ``(F, 4) int`` along the 0–2 diagonal into ``(2F, 3) int`` triangles.

    Triangle ``2i`` is ``(q0, q1, q2)`` and ``2i + 1`` is ``(q0, q2, q3)``, so both keep
    the quad's winding.
    """
    quads = np.asarray(quads)
    if quads.ndim != 2 or quads.shape[1] != 4:
        raise InputError(f"quads must have shape (F, 4), got {quads.shape}")
    tris = np.empty((len(quads) * 2, 3), dtype=quads.dtype)
    tris[0::2] = quads[:, [0, 1, 2]]
    tris[1::2] = quads[:, [0, 2, 3]]
    return tris


def face_edges(faces: np.ndarray) -> np.ndarray:
    """Directed edges ``(F * k, 2) int`` of polygon faces ``(F, k)`` in winding order."""
    faces = np.asarray(faces)
    return np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)


def edge_faces(faces: np.ndarray) -> dict[tuple[int, int], list[int]]:
    """Map each undirected edge ``(min, max)`` to the faces that use it."""
    faces = np.asarray(faces)
    k = faces.shape[1]
    result: dict[tuple[int, int], list[int]] = defaultdict(list)
    for f, face in enumerate(faces.tolist()):
        for i in range(k):
            a, b = face[i], face[(i + 1) % k]
            result[(a, b) if a < b else (b, a)].append(f)
    return result


def walk_edge_loop(quads: np.ndarray, start: int, second: int, *, max_steps: int = 10_000) -> list[int]:
    """Follow the quad edge loop that runs through edge ``start → second``.

    At every vertex the loop continues along the edge that shares no face with the
    edge it came in on (the "opposite" edge of a valence-4 vertex), as modelling
    tools select edge loops.

    Returns:
        The loop's vertex ids in walking order, starting at ``start``; closed (the
        last vertex is adjacent to the first).

    Raises:
        InputError: the loop reaches a vertex that is not of valence 4 or a
            boundary before closing.
    """
    faces_of_edge = edge_faces(quads)
    neighbours: dict[int, set[int]] = defaultdict(set)
    for a, b in faces_of_edge:
        neighbours[a].add(b)
        neighbours[b].add(a)

    def key(a: int, b: int) -> tuple[int, int]:
        return (a, b) if a < b else (b, a)

    loop = [start]
    prev, cur = start, second
    for _ in range(max_steps):
        if cur == start:
            return loop
        loop.append(cur)
        incoming = set(faces_of_edge[key(prev, cur)])
        candidates = [
            n for n in neighbours[cur]
            if n != prev and not incoming.intersection(faces_of_edge[key(cur, n)])
        ]
        if len(neighbours[cur]) != 4 or len(candidates) != 1:
            raise InputError(
                f"edge loop through vertices {start}->{second} stops at vertex {cur} "
                f"(valence {len(neighbours[cur])}); choose a loop on a regular quad strip"
            )
        prev, cur = cur, candidates[0]
    raise InputError(f"edge loop through {start}->{second} did not close in {max_steps} steps")


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Ordered boundary loops of a polygon mesh ``(F, k) int``.

    Each loop follows the winding of its faces (a boundary edge ``a → b`` of a face
    becomes a step ``a → b``), so loops of consistently oriented meshes are
    consistently oriented. Returns ``[]`` for a closed mesh.

    Raises:
        InputError: a boundary vertex has more than one outgoing boundary edge
            (the boundary is not a set of simple loops).
    """
    directed = face_edges(faces)
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.ravel()] == 1]
    successor: dict[int, int] = {}
    for a, b in boundary.tolist():
        if a in successor:
            raise InputError(f"boundary vertex {a} has two outgoing boundary edges (non-manifold)")
        successor[a] = b
    loops = []
    while successor:
        first = next(iter(successor))
        loop = [first]
        cur = successor.pop(first)
        while cur != first:
            loop.append(cur)
            cur = successor.pop(cur)
        loops.append(np.asarray(loop, dtype=np.int64))
    return loops


def faces_on_side_of_loop(faces: np.ndarray, loop: np.ndarray, seed_vertex: int) -> np.ndarray:
    """Faces reachable from ``seed_vertex`` without crossing an edge of the closed ``loop``.

    Returns:
        ``(F,) bool`` mask of the faces on the seed's side.
    """
    faces = np.asarray(faces)
    loop = [int(v) for v in loop]
    cut = {tuple(sorted((loop[i], loop[(i + 1) % len(loop)]))) for i in range(len(loop))}
    faces_of_edge = edge_faces(faces)
    k = faces.shape[1]
    mask = np.zeros(len(faces), dtype=bool)
    start = np.flatnonzero((faces == seed_vertex).any(axis=1))
    if len(start) == 0:
        raise InputError(f"seed vertex {seed_vertex} is used by no face")
    stack = [int(start[0])]
    mask[stack[0]] = True
    while stack:
        f = stack.pop()
        face = faces[f]
        for i in range(k):
            e = tuple(sorted((int(face[i]), int(face[(i + 1) % k]))))
            if e in cut:
                continue
            for g in faces_of_edge[e]:
                if not mask[g]:
                    mask[g] = True
                    stack.append(g)
    return mask
