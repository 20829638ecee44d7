"""Topology helpers: triangulation, boundary loops, edge loops, cutting along a loop."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fiton_usd.models import rodrigues
from fiton_usd.models._topology import (
    boundary_loops,
    faces_on_side_of_loop,
    quads_to_triangles,
    walk_edge_loop,
)


def cylinder(rings: int, around: int) -> np.ndarray:
    """Quads of an open cylinder: ``rings`` vertex rings of ``around`` vertices each."""
    quads = []
    for r in range(rings - 1):
        for i in range(around):
            a, b = r * around + i, r * around + (i + 1) % around
            quads.append([a, b, b + around, a + around])
    return np.array(quads)


def test_quads_split_into_two_triangles_keeping_the_winding():
    tris = quads_to_triangles(np.array([[0, 1, 2, 3]]))
    np.testing.assert_array_equal(tris, [[0, 1, 2], [0, 2, 3]])


@given(st.integers(2, 6), st.integers(3, 12))
def test_open_cylinder_has_two_boundary_loops_of_ring_size(rings, around):
    loops = boundary_loops(cylinder(rings, around))
    assert sorted(len(loop) for loop in loops) == [around, around]
    assert {frozenset(loop.tolist()) for loop in loops} == {
        frozenset(range(around)), frozenset(range((rings - 1) * around, rings * around))
    }


def test_closed_surface_has_no_boundary():
    cube = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    assert boundary_loops(cube) == []


def test_edge_loop_walks_once_around_a_cylinder_ring():
    quads = cylinder(5, 8)
    loop = walk_edge_loop(quads, 16, 17)  # ring 2
    assert loop == list(range(16, 24))


def test_cutting_along_a_loop_keeps_one_side():
    quads = cylinder(6, 8)
    mask = faces_on_side_of_loop(quads, np.arange(24, 32), seed_vertex=47)
    kept = quads[mask]
    assert kept.min() >= 24 and len(kept) == 2 * 8


@settings(max_examples=50)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_rodrigues_gives_rotations(v):
    r = rodrigues(np.array(v))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(r) - 1) < 1e-12
    np.testing.assert_allclose(r @ np.array(v), np.array(v), atol=1e-12)  # the axis is fixed
