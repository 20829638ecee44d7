"""Garment skin weights: closest points, transfer by inpainting, posing and pushing layers out of the body."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from fiton_usd.assemble.clips import T_POSE_DEG, arm_pose
from fiton_usd.constants import MIN_SKIN_WEIGHT, WEIGHT_SUM_TOLERANCE
from fiton_usd.errors import InputError, ShapeError
from fiton_usd.garments import BodySurface
from fiton_usd.garments.skinning import (
    closest_points,
    closest_points_reference,
    inpaint_weights,
    linear_blend_skin,
    match_weights,
    pose_body,
    push_out_layers,
    transfer_weights,
    vertex_normals,
)
from fiton_usd.geometry import winding_number

RING = 48  # vertices per ring of the synthetic tubes


@pytest.fixture(scope="module")
def body(open_body) -> BodySurface:
    out = open_body.forward(shape=None, dtype=np.float64)
    idx, w = open_body.skin_influences()
    return BodySurface(points=out.vertices, triangles=open_body.faces.astype(np.int64),
                       joint_names=tuple(open_body.joint_names), parents=np.asarray(open_body.parents),
                       rest_joints=out.joints, joint_indices=idx, joint_weights=w)


def _dense(idx, w, num_joints):
    rows = np.repeat(np.arange(len(idx)), idx.shape[1])
    return sp.csr_matrix((np.asarray(w, np.float64).ravel(), (rows, idx.ravel())),
                         shape=(len(idx), num_joints)).toarray()


def _tube(rings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A tube from ``rings (R, RING, 3)``: triangles between consecutive rings, wound outward."""
    r = len(rings)
    ids = np.arange(r * RING).reshape(r, RING)
    a, b = ids[:-1], np.roll(ids[:-1], -1, axis=1)
    c, d = ids[1:], np.roll(ids[1:], -1, axis=1)
    tri = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    return rings.reshape(-1, 3), tri


def _torso_extent(points: np.ndarray, y: float, angles: np.ndarray, centre_z: float) -> np.ndarray:
    """Support function of the body's section at height ``y`` (arms excluded) along each angle, metres."""
    section = points[(np.abs(points[:, 1] - y) < 0.01) & (np.abs(points[:, 0]) < 0.25)]
    d = np.stack([np.cos(angles), np.sin(angles)], 1)  # (x, z) directions
    return ((section[:, [0, 2]] - [0.0, centre_z]) @ d.T).max(axis=0)


def _around_torso(points, heights, gap) -> tuple[np.ndarray, np.ndarray]:
    """A tube around the torso, ``gap (R, RING)`` or scalar metres outside its section's convex hull."""
    angles = np.linspace(0, 2 * np.pi, RING, endpoint=False)
    centre_z = 0.02
    gap = np.broadcast_to(gap, (len(heights), RING))
    rings = []
    for y, g in zip(heights, gap, strict=True):
        r = _torso_extent(points, y, angles, centre_z) + g
        rings.append(np.stack([r * np.cos(angles), np.full(RING, y), centre_z + r * np.sin(angles)], 1))
    return _tube(np.array(rings))


def _skirt(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An A-line skirt: snug from the waist (y 1.0) to the hips (0.88), flared to a 35 cm hem at y 0.52."""
    angles = np.linspace(0, 2 * np.pi, RING, endpoint=False)
    centre_z = 0.02
    heights = np.linspace(1.0, 0.52, 25)
    hip = _torso_extent(points, 0.88, angles, centre_z) + 0.01
    rings = []
    for y in heights:
        snug = _torso_extent(points, y, angles, centre_z) + 0.01
        t = np.clip((0.88 - y) / (0.88 - 0.52), 0, 1)
        r = np.maximum(snug, (1 - t) * hip + t * 0.35) if y < 0.88 else snug
        rings.append(np.stack([r * np.cos(angles), np.full(RING, y), centre_z + r * np.sin(angles)], 1))
    pts, tri = _tube(np.array(rings))
    return pts, tri, np.arange(len(pts)) >= (len(heights) - 1) * RING


def _subdivided_patch(body: BodySurface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's chest and belly as a garment lying on the skin, split 1-to-4 (edge midpoints are on the body).

    Returns points, triangles and, per point, the two body vertices it lies between (equal for a corner).
    """
    p, f = body.points, body.triangles
    keep = np.all((p[f, 1] > 1.0) & (p[f, 1] < 1.35) & (np.abs(p[f, 0]) < 0.12) & (p[f, 2] > 0.0), axis=1)
    f = f[keep]
    used, local = np.unique(f, return_inverse=True)
    f = local.reshape(-1, 3)
    edges, inverse = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1),
                               axis=0, return_inverse=True)
    mid = len(used) + inverse.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
    a, b, c = f.T
    ab, bc, ca = mid.T
    tri = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    ends = np.concatenate([np.stack([used, used], 1), used[edges]])
    return p[ends].mean(axis=1), tri, ends


# ------------------------------------------------------------------------------------------------ closest points
def test_closest_points_matches_brute_force_on_a_small_mesh():
    rng = np.random.default_rng(0)
    # a bumpy sphere plus two big slivers, so some triangles are covered by many samples
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    verts = sphere.vertices * (1 + 0.1 * rng.standard_normal((len(sphere.vertices), 1)))
    verts = np.vstack([verts, [[2.0, 0, 0], [2.0, 1.5, 0.1], [-2, -1, 0.3]]])
    n = len(sphere.vertices)
    tris = np.vstack([sphere.faces, [[n, n + 1, n + 2], [0, n, n + 2]]])
    query = np.vstack([rng.normal(0, 0.8, (300, 3)), rng.normal(0, 3.0, (100, 3)), verts[:20]])
    tri, bary, dist, closest = closest_points(query, verts, tris)
    ref_tri, ref_bary, ref_dist, ref_closest = closest_points_reference(query, verts, tris)
    np.testing.assert_allclose(dist, ref_dist, atol=1e-12)
    np.testing.assert_allclose(closest, ref_closest, atol=1e-9)
    # the triangle may differ on a shared edge or corner; its barycentric point is the closest point
    np.testing.assert_allclose(np.einsum("nc,ncd->nd", bary, verts[tris[tri]]), closest, atol=1e-12)
    assert bary.min() >= -1e-12 and np.allclose(bary.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(query - closest, axis=1), dist, atol=1e-12)
    np.testing.assert_allclose(dist[-20:], 0.0, atol=1e-12)
    # within reach the same answer; beyond it, not found
    tri_r, _, dist_r, closest_r = closest_points(query, verts, tris, max_distance=0.3)
    near = ref_dist <= 0.3
    assert 50 < near.sum() < len(query) - 50
    np.testing.assert_allclose(dist_r[near], ref_dist[near], atol=1e-12)
    assert np.all(tri_r[~near] == -1) and np.all(np.isinf(dist_r[~near])) and np.isnan(closest_r[~near]).all()


def test_closest_points_on_the_body_match_brute_force(body):
    rng = np.random.default_rng(1)
    query = body.points[rng.integers(0, len(body.points), 60)] + rng.normal(0, 0.03, (60, 3))
    _, _, dist, closest = closest_points(query, body.points, body.triangles)
    _, _, ref_dist, ref_closest = closest_points_reference(query, body.points, body.triangles)
    np.testing.assert_allclose(dist, ref_dist, atol=1e-12)
    np.testing.assert_allclose(closest, ref_closest, atol=1e-9)


def test_closest_points_refuses_bad_shapes_and_ids():
    verts = np.eye(3)
    with pytest.raises(ShapeError, match=r"\(N, 3\)"):
        closest_points(np.zeros((4, 2)), verts, [[0, 1, 2]])
    with pytest.raises(InputError, match="vertex 3"):
        closest_points(np.zeros((4, 3)), verts, [[0, 1, 3]])
    with pytest.raises(InputError, match="empty"):
        closest_points(np.zeros((4, 3)), verts, np.zeros((0, 3), dtype=np.int64))


# ------------------------------------------------------------------------------------------------ weight transfer
def test_weights_are_normalised_and_non_negative_with_at_most_8_influences(body):
    pts, tri, _ = _skirt(body.points)
    idx, w = transfer_weights(pts, tri, body)
    assert idx.shape == w.shape == (len(pts), 8)
    assert idx.dtype == np.int32 and w.dtype == np.float32
    assert w.min() >= 0.0
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=WEIGHT_SUM_TOLERANCE)
    assert idx.min() >= 0 and idx.max() < len(body.joint_names)
    # largest first; an unused slot has weight 0 and index 0
    assert np.all(np.diff(w, axis=1) <= 0)
    assert np.all(idx[w == 0] == 0)


def test_a_garment_vertex_lying_on_the_body_gets_exactly_the_bodys_interpolated_weights(body):
    pts, tri, ends = _subdivided_patch(body)
    num_joints = len(body.joint_names)
    per_body_vertex = _dense(body.joint_indices, body.joint_weights, num_joints)
    expected = per_body_vertex[ends].mean(axis=1)  # corners: the vertex, midpoints: half and half
    expected[expected < MIN_SKIN_WEIGHT] = 0.0  # weight noise is dropped, as for the body's own weights
    expected /= expected.sum(axis=1, keepdims=True)
    _, matched = match_weights(pts, tri, body)
    assert matched.all()
    idx, w = transfer_weights(pts, tri, body)
    got = _dense(idx, w, num_joints)
    fits = (expected > 0).sum(axis=1) <= 8  # rows that need no truncation
    assert fits.mean() > 0.9 and len(pts) > 500
    np.testing.assert_allclose(got[fits], expected[fits], atol=2e-6)


def test_unmatched_hem_vertices_get_smooth_inpainted_weights(body):
    pts, tri, hem = _skirt(body.points)
    weights, matched = match_weights(pts, tri, body)
    assert matched[:RING].all() and not matched[hem].any()
    inpainted = inpaint_weights(weights, matched, pts, tri)
    # every unmatched vertex lies between its neighbours, joint by joint (the maximum principle) ...
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    adjacency = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(pts),) * 2).tocsr()
    adjacency = ((adjacency + adjacency.T) > 0).tocsr()
    for v in np.flatnonzero(~matched):
        around = inpainted[adjacency[v].indices]
        assert np.all(inpainted[v] <= around.max(axis=0) + 1e-9)
        assert np.all(inpainted[v] >= around.min(axis=0) - 1e-9)
        # ... so no vertex takes weights from a joint its neighbours do not have
        assert not np.any((inpainted[v] > 1e-12) & (around.max(axis=0) <= 1e-12))
    np.testing.assert_allclose(inpainted.sum(axis=1), 1.0, atol=1e-9)
    # The hem is at knee height: its closest points are on the knees, with calf weights;
    # inpainted from the waist and hips, the skirt's hem does not follow the calves.
    calves = [body.joint_names.index(n) for n in ("calf_l", "calf_r", "foot_l", "foot_r")]
    assert weights[np.ix_(hem, calves)].sum(axis=1).max() > 0.2
    idx, w = transfer_weights(pts, tri, body)
    final = _dense(idx, w, len(body.joint_names))
    assert final[np.ix_(hem, calves)].max() < 1e-3
    thighs = [body.joint_names.index(n) for n in ("thigh_l", "thigh_r")]
    assert final[np.ix_(hem, thighs)].sum(axis=1).min() > 0.3


def test_a_sleeve_takes_its_weights_from_the_arm_it_is_on(body):
    names = list(body.joint_names)
    shoulder, elbow = body.rest_joints[names.index("upperarm_l")], body.rest_joints[names.index("lowerarm_l")]
    axis = (elbow - shoulder) / np.linalg.norm(elbow - shoulder)
    u = np.cross(axis, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    angles = np.linspace(0, 2 * np.pi, RING, endpoint=False)
    rings = [shoulder + t * (elbow - shoulder) + 0.065 * (np.outer(np.cos(angles), u) + np.outer(np.sin(angles), v))
             for t in np.linspace(0.25, 0.9, 12)]
    pts, tri = _tube(np.array(rings))
    idx, w = transfer_weights(pts, tri[:, ::-1], body)  # wound inward: matching accepts either side
    _, matched = match_weights(pts, tri[:, ::-1], body)
    assert matched.mean() > 0.5
    arm = {names.index(n) for n in ("upperarm_l", "lowerarm_l", "clavicle_l")}
    assert set(np.unique(idx[:, 0])) <= arm


def test_transfer_refuses_bad_options(body):
    pts, tri, _ = _skirt(body.points)
    with pytest.raises(InputError, match="max_distance"):
        transfer_weights(pts, tri, body, max_distance=0.0)
    with pytest.raises(InputError, match="laplacian"):
        transfer_weights(pts, tri, body, laplacian="biharmonic")
    with pytest.raises(InputError, match="max_influences"):
        transfer_weights(pts, tri, body, max_influences=0)


# ----------------------------------------------------------------------------------------------------------- posing
def test_pose_body_matches_the_body_models_own_skinning(open_body, body):
    pose = arm_pose(body.joint_names, body.rest_joints, T_POSE_DEG)
    pose[body.joint_names.index("spine_02")] = [0.2, 0.3, -0.1]
    posed, transforms = pose_body(body, pose, translation=np.array([0.1, 0.0, -0.2]))
    expected = open_body.forward(shape=None, pose=pose, translation=[0.1, 0.0, -0.2], dtype=np.float64).vertices
    # the model skins with all its weights, the body surface with its (complete) influences
    np.testing.assert_allclose(posed, expected, atol=1e-6)
    assert transforms.shape == (len(body.joint_names), 4, 4)
    again = linear_blend_skin(body.points, body.joint_indices, body.joint_weights, transforms)
    np.testing.assert_array_equal(again, posed)


def test_a_posed_body_pushes_an_inside_point_out_to_the_margin(body):
    pose = arm_pose(body.joint_names, body.rest_joints, T_POSE_DEG)
    posed, _ = pose_body(body, pose)
    rng = np.random.default_rng(2)
    normals = vertex_normals(posed, body.triangles)
    chest = np.flatnonzero((posed[:, 1] > 1.05) & (posed[:, 1] < 1.35) & (np.abs(posed[:, 0]) < 0.12))
    picks = rng.choice(chest, 40, replace=False)
    inside = posed[picks] - 0.01 * normals[picks]
    outside = posed[picks] + 0.02 * normals[picks]
    margin = 0.003
    points = np.vstack([inside, outside])
    assert (winding_number(inside, posed, body.triangles) > 0.5).all()
    (pushed,) = push_out_layers([(points, np.zeros((0, 3), dtype=np.int64))], posed, body.triangles, margin=margin)
    np.testing.assert_array_equal(pushed[40:], outside)  # already clear: untouched
    _, _, dist, _ = closest_points(pushed[:40], posed, body.triangles)
    assert (winding_number(pushed[:40], posed, body.triangles) < 0.5).all()
    np.testing.assert_allclose(dist, margin, atol=0.3 * margin)


@pytest.mark.parametrize("flip_inner", [False, True])
def test_inner_first_layering_keeps_the_outer_layer_outside_the_inner_one(body, flip_inner):
    rng = np.random.default_rng(3)
    heights = np.linspace(1.0, 1.2, 10)  # below the armpits
    inner_pts, inner_tri = _around_torso(body.points, heights, 0.01)
    outward = vertex_normals(inner_pts, inner_tri)  # _tube winds outward
    outer_pts, outer_tri = _around_torso(body.points, heights, 0.01 + rng.uniform(-0.006, 0.006, (10, RING)))
    if flip_inner:
        inner_tri = inner_tri[:, ::-1]
    margin = 0.002
    inner_out, outer_out = push_out_layers([(inner_pts, inner_tri), (outer_pts, outer_tri)], body.points,
                                           body.triangles, margin=margin)
    np.testing.assert_array_equal(inner_out, inner_pts)  # 1 cm out of the body: left alone

    def side_of_inner(p):
        t, b, _, c = closest_points(p, inner_pts, inner_tri)
        n_at = np.einsum("nc,ncd->nd", b, outward[inner_tri[t]])
        return np.einsum("nd,nd->n", p - c, n_at / np.linalg.norm(n_at, axis=1, keepdims=True))

    assert (side_of_inner(outer_pts) < margin).mean() > 0.3  # many started inside or too close
    assert side_of_inner(outer_out).min() > margin * 0.5
    # vertices that were already clear did not move
    clear = side_of_inner(outer_pts) >= margin
    np.testing.assert_array_equal(outer_out[clear], outer_pts[clear])
