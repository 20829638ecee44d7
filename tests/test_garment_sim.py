"""The XPBD cloth simulator and the body collider, on small meshes made here."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.errors import InputError, ShapeError
from fiton_usd.garments import ClothMesh, Fabric
from fiton_usd.garments.collision import BodyCollider, closest_points_on_triangles, push_out
from fiton_usd.garments.sim import (
    ClothState,
    ClothSystem,
    SimSettings,
    _brute_pairs,
    close_pairs,
    relax,
    simulate,
    step,
    step_reference,
)
from fiton_usd.geometry import winding_number

FABRIC = Fabric()


def grid_panel(n: int, size: float, *, y: float = 1.0, centre=(0.0, 0.0), first_vertex: int = 0):
    """A flat ``n × n`` vertex square panel in the xz-plane at height ``y``: points, triangles, rest_xy."""
    u = np.linspace(0.0, size, n)
    gx, gz = np.meshgrid(u, u, indexing="ij")
    points = np.stack([gx.ravel() - size / 2 + centre[0], np.full(n * n, y), gz.ravel() - size / 2 + centre[1]], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, d, b], 1), np.stack([b, d, c], 1)])
    rest_xy = np.stack([gx.ravel(), gz.ravel()], 1)[triangles]
    return points, triangles + first_vertex, rest_xy


def square_cloth(n: int = 9, size: float = 0.4, *, y: float = 1.0) -> ClothMesh:
    points, triangles, rest_xy = grid_panel(n, size, y=y)
    return ClothMesh(points=points, triangles=triangles, rest_xy=rest_xy,
                     face_panel=np.zeros(len(triangles), dtype=np.int64), panel_names=("square",))


def sphere(radius: float = 0.2, centre=(0.0, 0.0, 0.0)) -> BodyCollider:
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    return BodyCollider(np.asarray(mesh.vertices) + centre, np.asarray(mesh.faces))


@pytest.fixture(scope="module")
def body():
    from fiton_usd.models import load

    model = load("open-body")
    return np.asarray(model.forward(shape=None).vertices, dtype=np.float64), np.asarray(model.faces)


def test_closest_point_on_a_triangle_matches_a_dense_sampling():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 3))
    u, v = np.meshgrid(np.linspace(0, 1, 301), np.linspace(0, 1, 301))
    keep = u + v <= 1
    samples = a + u[keep, None] * (b - a) + v[keep, None] * (c - a)
    for p in rng.normal(scale=2.0, size=(20, 3)):
        closest, bary = closest_points_on_triangles(p, a, b, c)
        assert np.linalg.norm(p - closest) <= np.linalg.norm(samples - p, axis=1).min() + 1e-12
        assert np.allclose(bary @ np.stack([a, b, c]), closest) and np.all(bary >= -1e-12)


def test_body_signed_distance_matches_exact_closest_points_and_winding_number_on_the_open_body(body):
    vertices, faces = body
    collider = BodyCollider(vertices, faces)
    rng = np.random.default_rng(1)
    queries = vertices[rng.integers(0, len(vertices), 200)] + rng.normal(scale=0.02, size=(200, 3))
    distance, normal, closest = collider.signed_distance(queries)
    tri = vertices[faces]
    exact = np.array([np.linalg.norm(closest_points_on_triangles(q, tri[:, 0], tri[:, 1], tri[:, 2])[0] - q,
                                     axis=1).min() for q in queries])
    error = np.abs(np.abs(distance) - exact)
    assert np.median(error) < 1e-9 and error.max() < 1e-3
    assert np.allclose(np.linalg.norm(normal, axis=1), 1.0)
    assert np.allclose(queries - closest, distance[:, None] * normal, atol=1e-9)
    inside = winding_number(queries, vertices, faces) > 0.5
    clear = np.abs(distance) > 0.005
    assert inside.sum() > 20 and (~inside).sum() > 20
    assert np.mean(inside[clear] == (distance[clear] < 0)) >= 0.98


def test_body_collider_update_follows_a_moved_body_and_push_out_clears_the_margin():
    collider = sphere(0.2)
    points = np.array([[0.0, 0.1, 0.0], [0.0, 0.3, 0.0], [0.0, 0.199, 0.0]])
    distance, normal, _ = collider.signed_distance(points)
    assert distance[0] == pytest.approx(-0.1, abs=0.003) and distance[1] == pytest.approx(0.1, abs=0.003)
    assert normal[0] @ [0, 1, 0] > 0.99
    pushed = push_out(points, collider, 0.01)
    assert np.all(collider.signed_distance(pushed)[0] >= 0.01 - 1e-9)
    assert np.allclose(pushed[1], points[1])
    collider.update(collider.vertices + [0.0, 0.5, 0.0])
    assert collider.signed_distance(points[:1])[0][0] == pytest.approx(0.2, abs=0.003)
    with pytest.raises(InputError):
        push_out(points, collider, -1.0)
    with pytest.raises(ShapeError):
        collider.signed_distance(np.zeros((3, 2)))


def test_bending_stencils_vanish_on_the_flat_rest_shape():
    system = ClothSystem(square_cloth(), FABRIC)
    flat = np.einsum("bk,bki->bi", system.bend_k, system.start[system.bend_vertices])
    assert len(system.bend_vertices) > 0 and np.abs(flat).max() < 1e-12
    assert np.allclose(system.bend_k.sum(axis=1), 0.0)


def test_spatial_hash_finds_the_same_pairs_as_brute_force():
    points = np.random.default_rng(2).uniform(size=(300, 3))
    assert np.array_equal(close_pairs(points, 0.08), _brute_pairs(points, 0.08))


def test_a_pinned_square_cloth_sags_comes_to_rest_and_loses_energy():
    cloth = square_cloth()
    pins = [0, 8 * 9]  # two corners along one edge
    result = simulate(cloth, FABRIC, None, SimSettings(damping=3.0, max_steps=400), pins=pins)
    assert result.converged and np.all(np.isfinite(result.points))
    assert np.allclose(result.points[pins], cloth.points[pins])
    assert result.points[:, 1].min() < cloth.points[0, 1] - 0.2  # the free edge hangs down
    assert result.energy[-1] < result.energy[0] - 0.01
    system = ClothSystem(cloth, FABRIC)
    d = result.points[system.edges[:, 1]] - result.points[system.edges[:, 0]]
    assert np.max(np.linalg.norm(d, axis=1) / system.rest_length) < 1.05  # cotton barely stretches


def test_a_cloth_dropped_on_a_sphere_stays_outside_it_beyond_the_margin():
    collider = sphere(0.15)
    cloth = square_cloth(11, 0.5, y=0.2)
    settings = SimSettings(max_steps=150, damping=3.0)
    result = simulate(cloth, FABRIC, collider, settings)
    distance, _, _ = collider.signed_distance(result.points)
    margin = FABRIC.thickness + settings.collision_margin
    assert result.penetrations == 0
    assert distance.min() > margin - 1e-3
    assert result.points[:, 1].min() < 0.0  # it draped over the sphere rather than resting on top


def two_panels_with_a_seam(gap: float = 0.1):
    """Two vertical 5 × 5 panels facing each other ``gap`` apart, sewn along their top edges."""
    p0, t0, r0 = grid_panel(5, 0.2, y=0.0)
    p1, t1, r1 = grid_panel(5, 0.2, y=0.0, first_vertex=25)
    p0 = p0[:, [0, 2, 1]] + [0.0, 1.0, -gap / 2]  # stand the panels up in the xy-plane
    p1 = p1[:, [0, 2, 1]] + [0.0, 1.0, gap / 2]
    top = np.arange(4, 25, 5)  # the highest row of each panel
    return ClothMesh(points=np.concatenate([p0, p1]), triangles=np.concatenate([t0, t1]),
                     rest_xy=np.concatenate([r0, r1]), face_panel=np.repeat([0, 1], len(t0)),
                     panel_names=("front", "back"), seams=np.stack([top, top + 25], axis=1),
                     attachments={"front_top": top})


def test_two_separate_panels_with_a_seam_get_sewn():
    cloth = two_panels_with_a_seam()
    before = np.linalg.norm(np.subtract(*cloth.points[cloth.seams.T]), axis=1)
    settings = SimSettings(max_steps=90, seam_ramp_time=0.3, attachment_release_time=0.2, self_collision=False)
    result = simulate(cloth, FABRIC, None, settings)
    after = np.linalg.norm(np.subtract(*result.points[cloth.seams.T]), axis=1)
    assert before.min() > 0.09 and after.max() < 0.005


def test_the_reference_step_equals_the_fast_step():
    cloth = two_panels_with_a_seam(gap=0.03)
    cloth.points[:25] += np.random.default_rng(3).normal(scale=0.004, size=(25, 3))
    system = ClothSystem(cloth, FABRIC, pins=[0], self_distance=0.03)
    collider = sphere(0.1, centre=(0.0, 0.93, 0.0))
    velocity = np.random.default_rng(4).normal(scale=0.1, size=cloth.points.shape)
    state = ClothState(cloth.points.copy(), velocity, 0.1)
    settings = SimSettings(substeps=3, iterations=2)
    fast = step(state, system, collider, settings)
    reference = step_reference(state, system, collider, settings)
    assert np.abs(fast.x - reference.x).max() < 1e-10 and np.abs(fast.v - reference.v).max() < 1e-8
    assert np.abs(fast.x - state.x).max() > 1e-3  # something happened (seams, collisions, self-collision)


def two_stacked_sheets(gap: float = 0.03) -> ClothMesh:
    p0, t0, r0 = grid_panel(9, 0.3, y=0.2 + gap)
    p1, t1, r1 = grid_panel(9, 0.3, y=0.2, first_vertex=81)
    return ClothMesh(points=np.concatenate([p0, p1]), triangles=np.concatenate([t0, t1]),
                     rest_xy=np.concatenate([r0, r1]), face_panel=np.repeat([0, 1], len(t0)),
                     panel_names=("upper", "lower"))


def test_self_collision_keeps_two_stacked_sheets_apart():
    import trimesh

    box = trimesh.creation.box(extents=(0.5, 0.2, 0.5))  # top face at y = 0.1
    collider = BodyCollider(np.asarray(box.vertices), np.asarray(box.faces))
    cloth = two_stacked_sheets()
    settings = SimSettings(max_steps=60, damping=3.0, self_distance=0.015)
    result = simulate(cloth, FABRIC, collider, settings)
    gap = result.points[:81, 1] - result.points[81:, 1]
    assert result.points[81:, 1].max() < 0.11  # the lower sheet lies on the box
    assert gap.min() > 0.01
    off = simulate(cloth, FABRIC, collider, SimSettings(max_steps=60, damping=3.0, self_collision=False))
    assert (off.points[:81, 1] - off.points[81:, 1]).min() < 0.005  # without it they fall onto each other


def test_two_runs_are_identical():
    cloth = two_panels_with_a_seam()
    settings = SimSettings(max_steps=20)
    first = simulate(cloth, FABRIC, sphere(0.1, centre=(0.0, 0.8, 0.0)), settings)
    second = simulate(cloth, FABRIC, sphere(0.1, centre=(0.0, 0.8, 0.0)), settings)
    assert np.array_equal(first.points, second.points) and np.array_equal(first.energy, second.energy)


def test_relax_pushes_a_cloth_out_of_a_grown_body_without_moving_it_far():
    collider = sphere(0.15)
    cloth = square_cloth(11, 0.5, y=0.2)
    draped = simulate(cloth, FABRIC, collider, SimSettings(max_steps=100, damping=3.0)).points
    grown = sphere(0.17)
    assert np.sum(grown.signed_distance(draped)[0] < 0) > 5
    result = relax(draped, cloth, FABRIC, grown, steps=20)
    assert result.steps <= 20 and result.penetrations == 0
    assert np.median(np.linalg.norm(result.points - draped, axis=1)) < 0.05


def test_bad_settings_and_targets_are_refused_with_the_value():
    with pytest.raises(InputError, match="substeps"):
        SimSettings(substeps=0)
    cloth = two_panels_with_a_seam()
    with pytest.raises(InputError, match="collar"):
        simulate(cloth, FABRIC, None, SimSettings(max_steps=1), targets={"collar": np.zeros((5, 3))})
    with pytest.raises(ShapeError):
        ClothSystem(ClothMesh(np.zeros((3, 2)), np.zeros((1, 3), int), np.zeros((1, 3, 2)), np.zeros(1, int), ()),
                    FABRIC)
