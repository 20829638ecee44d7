"""The open head model: the cut, identity and expression spaces, joints and symmetry."""

from __future__ import annotations

import numpy as np

from fiton_usd.constants import SYMMETRY_TOLERANCE
from fiton_usd.models._topology import boundary_loops

ARKIT_52 = {
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "eyeBlinkLeft", "eyeBlinkRight",
    "eyeLookDownLeft", "eyeLookDownRight", "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft",
    "eyeLookOutRight", "eyeLookUpLeft", "eyeLookUpRight", "eyeSquintLeft", "eyeSquintRight",
    "eyeWideLeft", "eyeWideRight", "jawForward", "jawLeft", "jawOpen", "jawRight", "mouthClose",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft", "mouthFrownRight", "mouthFunnel",
    "mouthLeft", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPressLeft", "mouthPressRight",
    "mouthPucker", "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower",
    "mouthShrugUpper", "mouthSmileLeft", "mouthSmileRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthUpperUpLeft", "mouthUpperUpRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
}
FLIP_X = np.array([-1.0, 1.0, 1.0])


def test_head_has_one_boundary_loop_and_it_is_the_neck_loop(open_head):
    loops = boundary_loops(open_head.polygons)
    assert len(loops) == 1
    assert set(loops[0].tolist()) == set(open_head.neck_loop.tolist())


def test_head_vertices_map_onto_the_body_they_were_cut_from(open_body, open_head):
    ids = open_head.body_vertex_ids
    assert len(ids) == open_head.num_vertices and len(np.unique(ids)) == len(ids)
    np.testing.assert_array_equal(ids[open_head.neck_loop], open_body.neck_loop)
    # same topology: every head quad is a body quad
    body_quads = {tuple(sorted(q)) for q in open_body.polygons.tolist()}
    assert all(tuple(sorted(ids[q])) in body_quads for q in open_head.polygons)
    # identity zero is the open body's own mean head
    gap = np.linalg.norm(open_head.template - open_body.template[ids], axis=1)
    assert gap.max() < 1e-5


def test_head_template_is_mirror_symmetric(open_head):
    t = open_head.template.astype(np.float64)
    assert np.abs(t[open_head.mirror] * FLIP_X - t).max() <= SYMMETRY_TOLERANCE


def test_head_spaces_have_the_promised_sizes(open_head):
    assert open_head.num_identity >= 32
    assert open_head.num_expression == 52
    assert set(open_head.expression_names) == ARKIT_52
    assert open_head.joint_names == ("neck", "head", "jaw", "eye_l", "eye_r")
    ratio = open_head.data.extras["identity_explained_variance"]
    assert np.all(np.diff(ratio) <= 0) and 0.99 < ratio.sum() <= 1.0


def test_jaw_open_lowers_the_chin_and_leaves_the_skull(open_head):
    names = list(open_head.expression_names)
    e = np.zeros(52)
    e[names.index("jawOpen")] = 1.0
    rest = open_head.forward(dtype=np.float64).vertices
    open_ = open_head.forward(expression=e, dtype=np.float64).vertices
    moved = open_ - rest
    assert moved[:, 1].min() < -0.01  # something (the chin) drops by a centimetre
    lowest = np.argmin(moved[:, 1])
    assert rest[lowest, 1] < rest[:, 1].min() + 0.12 and rest[lowest, 2] > 0.05  # front, low
    top = np.argmax(rest[:, 1])
    assert np.linalg.norm(moved[top]) < 1e-6


def test_blink_left_moves_mainly_the_left_eyelids(open_head):
    names = list(open_head.expression_names)
    e = np.zeros(52)
    e[names.index("eyeBlinkLeft")] = 1.0
    rest = open_head.forward(dtype=np.float64).vertices
    moved = np.linalg.norm(open_head.forward(expression=e, dtype=np.float64).vertices - rest, axis=1)
    assert moved.max() > 0.003
    left = moved[rest[:, 0] > 0.01].sum()  # +x is the character's left
    right = moved[rest[:, 0] < -0.01].sum()
    assert left > 8 * right


def test_eye_joint_rotation_turns_only_that_eye(open_head):
    pose = np.zeros((5, 3))
    pose[3] = [0.0, 0.4, 0.0]
    rest = open_head.forward(dtype=np.float64)
    look = open_head.forward(pose=pose, dtype=np.float64)
    half = len(rest.eye_vertices) // 2
    assert np.abs(look.eye_vertices[:half] - rest.eye_vertices[:half]).max() > 0.002
    assert np.abs(look.eye_vertices[half:] - rest.eye_vertices[half:]).max() < 1e-12
    assert np.abs(look.vertices - rest.vertices).max() < 1e-3  # eyelids barely follow


def test_identity_components_change_the_face(open_head):
    rest = open_head.forward(dtype=np.float64).vertices
    for k in range(4):
        beta = np.zeros(open_head.num_identity)
        beta[k] = 1.0
        moved = np.linalg.norm(open_head.forward(shape=beta, dtype=np.float64).vertices - rest, axis=1)
        assert moved.max() > 0.002


def test_head_eyes_and_joints_sit_where_the_body_has_them(open_body, open_head):
    body = open_body.forward(dtype=np.float64)
    head = open_head.forward(dtype=np.float64)
    assert np.abs(head.eye_vertices - body.eye_vertices).max() < 1e-5
    names = list(open_body.joint_names)
    assert np.linalg.norm(head.joints[1] - body.joints[names.index("head")]) < 1e-5
    assert np.linalg.norm(head.joints[0] - body.joints[names.index("neck_01")]) < 1e-5
