"""The open body model: template, weights, joints, shape space and phenotypes."""

from __future__ import annotations

import numpy as np

from fiton_usd import geometry
from fiton_usd.constants import SYMMETRY_TOLERANCE, WEIGHT_SUM_TOLERANCE
from fiton_usd.models import lbs_reference
from fiton_usd.models.phenotype import sample_adult_phenotypes

FLIP_X = np.array([-1.0, 1.0, 1.0])


def test_template_is_mirror_symmetric_within_1mm(open_body):
    t = open_body.template.astype(np.float64)
    err = np.linalg.norm(t[open_body.mirror] * FLIP_X - t, axis=1)
    assert err.max() <= SYMMETRY_TOLERANCE


def test_template_stands_on_the_ground_facing_plus_z(open_body):
    t = open_body.template
    assert abs(t[:, 1].min()) < 2e-3
    nose_tip = t[np.argmax(np.where(np.abs(t[:, 0]) < 0.01, t[:, 2], -np.inf))]
    assert nose_tip[1] > 1.45 and nose_tip[2] > 0.05


def test_skin_weight_rows_sum_to_one_with_at_most_8_influences(open_body):
    w = open_body.skin_weights
    assert w.shape == (open_body.num_vertices, open_body.num_joints)
    assert np.all(w >= 0)
    assert np.abs(w.sum(axis=1) - 1).max() <= WEIGHT_SUM_TOLERANCE
    assert (w > 0).sum(axis=1).max() <= 8
    idx, weights = open_body.skin_influences()
    assert idx.shape == weights.shape and idx.shape[1] <= 8
    assert np.abs(weights.sum(axis=1) - 1).max() <= WEIGHT_SUM_TOLERANCE


def test_zero_shape_and_pose_reproduce_the_template(open_body):
    out = open_body.forward(dtype=np.float64)
    assert np.abs(out.vertices - open_body.template).max() < 1e-6
    out = open_body.forward(shape=np.zeros(open_body.num_shape), pose=np.zeros((53, 3)))
    assert np.abs(out.vertices - open_body.template).max() < 1e-6
    np.testing.assert_allclose(out.joints, open_body.joint_template, atol=1e-6)


def test_every_joint_but_the_ground_root_lies_inside_the_body(open_body):
    joints = open_body.joint_template
    names = list(open_body.joint_names)
    wn = geometry.winding_number(joints, open_body.template, open_body.faces)
    inside = {n: w for n, w in zip(names, wn, strict=True) if n != "Root"}
    outside = {n: round(w, 3) for n, w in inside.items() if w < 0.5}
    assert not outside, f"joints outside the body: {outside}"
    # MakeHuman's game-engine root sits on the floor between the feet (root motion).
    root = joints[names.index("Root")]
    assert abs(root[1]) < 0.01 and abs(root[0]) < 1e-6


def test_joint_regressor_reproduces_mpfb2_rig_positions_of_the_default_human(open_body):
    # MakeHuman's default human (every macro at 0.5), evaluated directly from the targets
    points = open_body.evaluate_phenotype({}, include_helpers=True)
    joints = open_body.data.joint_regressor @ points
    expected = open_body.data.extras["mpfb2_default_joints"]
    assert np.abs(joints - expected).max() < 1e-5  # metres: the rig strategies, exactly


def test_joints_follow_the_shape(open_body):
    tall = open_body.phenotype_to_shape({"height": 1.0})
    short = open_body.phenotype_to_shape({"height": 0.0})
    head = list(open_body.joint_names).index("head")
    j_tall = open_body.forward(shape=tall).joints[head]
    j_short = open_body.forward(shape=short).joints[head]
    assert j_tall[1] - j_short[1] > 0.15
    # the joints stay where MakeHuman's rig strategies put them: the regressor of the points
    out = open_body.forward(shape=tall, dtype=np.float64)
    d = open_body.data
    points = d.template + (d.shapedirs @ tall)
    np.testing.assert_allclose(out.joints, d.joint_regressor @ points, atol=1e-9)


def _measurements(model, shape):
    """Height and chest, waist and hip girths (metres) of a shape in the rest pose."""
    out = model.forward(shape=shape, dtype=np.float64)
    names = list(model.joint_names)
    girths = [geometry.girth(out.vertices, model.faces, out.joints[names.index(j), 1])
              for j in ("spine_03", "spine_01", "pelvis")]
    return np.array([geometry.height(out.vertices), *girths])


def test_each_leading_shape_component_changes_height_or_girth(open_body):
    base = _measurements(open_body, np.zeros(open_body.num_shape))
    for k in range(6):
        for sign in (-1.0, 1.0):
            beta = np.zeros(open_body.num_shape)
            beta[k] = sign
            change = np.abs(_measurements(open_body, beta) - base).max()
            assert change > 0.005, f"component {k} at {sign:+}σ changes height/girths by {change:.4f} m"


def test_every_shape_component_moves_the_body_measurably(open_body):
    dirs = open_body.data.shapedirs[: open_body.num_vertices]  # (V, 3, K), metres per σ
    largest = np.linalg.norm(dirs, axis=1).max(axis=0)
    assert largest.min() > 0.0005, f"weakest component moves a vertex {largest.min() * 1000:.2f} mm"


def test_plus_minus_one_sigma_stays_human(open_body):
    for k in range(open_body.num_shape):
        for sign in (-1.0, 1.0):
            beta = np.zeros(open_body.num_shape)
            beta[k] = sign
            height, chest, waist, hip = _measurements(open_body, beta)
            where = f"component {k} at {sign:+}σ"
            assert 1.35 < height < 2.10, f"{where}: height {height:.3f} m"
            assert 0.60 < chest < 1.40, f"{where}: chest {chest:.3f} m"
            assert 0.55 < waist < 1.30, f"{where}: waist {waist:.3f} m"
            assert 0.75 < hip < 1.40, f"{where}: hip {hip:.3f} m"


def test_vectorised_skinning_matches_the_per_vertex_reference(open_body):
    rng = np.random.default_rng(7)
    shape = rng.normal(size=open_body.num_shape)
    pose = rng.normal(scale=0.4, size=(open_body.num_joints, 3))
    translation = rng.normal(size=3)
    fast = open_body.forward(shape, pose, translation, dtype=np.float64)
    d = open_body.data
    ref_v, ref_j = lbs_reference(
        shape, pose,
        template=d.template.astype(np.float64),
        shapedirs=d.shapedirs.reshape(-1, open_body.num_shape).T.astype(np.float64),
        joint_regressor=d.joint_regressor.toarray(),
        parents=d.parents,
        skin_weights=d.skin_weights.toarray()[: open_body.num_vertices],
        translation=translation,
    )
    assert np.abs(fast.vertices - ref_v).max() < 1e-6
    assert np.abs(fast.joints - ref_j).max() < 1e-6
    single = open_body.forward(shape, pose, translation)  # float32 path
    assert np.abs(single.vertices - ref_v).max() < 1e-4


def test_batch_axes_broadcast_and_match_single_calls(open_body):
    rng = np.random.default_rng(3)
    shapes = rng.normal(size=(2, 3, 5))
    pose = rng.normal(scale=0.3, size=(3, 53, 3))
    out = open_body.forward(shape=shapes, pose=pose)
    assert out.vertices.shape == (2, 3, open_body.num_vertices, 3)
    assert out.joints.shape == (2, 3, 53, 3)
    one = open_body.forward(shape=shapes[1, 2], pose=pose[2])
    np.testing.assert_allclose(out.vertices[1, 2], one.vertices, atol=1e-5)


def test_dense_and_sparse_skinning_paths_agree(open_body):
    rng = np.random.default_rng(11)
    shapes = rng.normal(size=(12, 32))
    poses = rng.normal(scale=0.3, size=(12, 53, 3))
    batched = open_body.forward(shape=shapes, pose=poses)  # 12 >= 8: dense weights
    for i in (0, 7, 11):
        single = open_body.forward(shape=shapes[i], pose=poses[i])  # sparse weights
        np.testing.assert_allclose(batched.vertices[i], single.vertices, atol=2e-5)


def test_eyes_turn_rigidly_with_the_head(open_body):
    head = list(open_body.joint_names).index("head")
    pose = np.zeros((53, 3))
    pose[head] = [0.0, 0.5, 0.0]  # turn the head 29° to the left
    rest = open_body.forward(dtype=np.float64)
    turned = open_body.forward(pose=pose, dtype=np.float64)
    assert turned.eye_vertices.shape == (144, 3)
    # rigid: pairwise distances of eye vertices are preserved and they moved
    d0 = np.linalg.norm(rest.eye_vertices[:, None] - rest.eye_vertices[None], axis=-1)
    d1 = np.linalg.norm(turned.eye_vertices[:, None] - turned.eye_vertices[None], axis=-1)
    assert np.abs(d0 - d1).max() < 1e-9
    assert np.abs(turned.eye_vertices - rest.eye_vertices).max() > 0.02
    # the eyes sit in the head, in front of the head joint
    assert np.all(rest.eye_vertices[:, 2] > rest.joints[head, 2])


def test_phenotype_to_shape_to_vertices_matches_direct_phenotype_evaluation(open_body):
    rng = np.random.default_rng(2026)  # not the derivation's seed: held-out phenotypes
    ph = sample_adult_phenotypes(rng, 100)
    beta = open_body.phenotype_to_shape(ph)
    via_pca = open_body.forward(shape=beta, dtype=np.float64).vertices
    direct = open_body.evaluate_phenotype(ph)
    err = np.linalg.norm(via_pca - direct, axis=-1)
    assert np.median(err) <= 2e-3
    assert err.max() <= 10e-3


def test_phenotype_mapping_and_array_forms_agree(open_body):
    named = open_body.phenotype_to_shape({"gender": 0.2, "weight": 0.8})
    arr = np.array([0.2, 0.5, 0.5, 0.8, 0.5, 0.5, 1 / 3, 1 / 3, 1 / 3])
    np.testing.assert_allclose(named, open_body.phenotype_to_shape(arr), atol=1e-12)
    # heavier phenotype -> larger waist
    light = open_body.forward(shape=open_body.phenotype_to_shape({"weight": 0.0}), dtype=np.float64)
    heavy = open_body.forward(shape=open_body.phenotype_to_shape({"weight": 1.0}), dtype=np.float64)
    y = light.joints[list(open_body.joint_names).index("spine_01"), 1]
    girths = [geometry.girth(o.vertices, open_body.faces, y) for o in (light, heavy)]
    assert girths[1] > girths[0] + 0.1


def test_neck_loop_is_closed_simple_and_ordered(open_body):
    loop = open_body.neck_loop
    t = open_body.template
    assert len(np.unique(loop)) == len(loop) >= 16
    quads = open_body.polygons.tolist()
    edges = {tuple(sorted(e)) for q in quads for e in zip(q, q[1:] + q[:1], strict=True)}
    for a, b in zip(loop, np.roll(loop, -1), strict=True):
        assert tuple(sorted((int(a), int(b)))) in edges
    assert abs(t[loop[0], 0]) < 1e-4 and t[loop[0], 2] > t[loop, 2].mean()  # front midline
    assert t[loop[1], 0] > 0  # walks towards +x
    assert np.ptp(t[loop, 1]) < 0.06
