"""The face fit recovers identity, expression and head pose from synthetic landmarks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fiton_usd.fit.body import CAMERA_FROM_WORLD
from fiton_usd.fit.face import fit_face, landmark_correspondence


@pytest.fixture(scope="module")
def scene(open_body, open_head):
    names = list(open_body.joint_names)
    head_joint = open_body.joint_template[names.index("head")]
    f = 1500.0
    camera = {"K": [[f, 0, 256], [0, f, 256], [0, 0, 1]], "R": CAMERA_FROM_WORLD, "t": [0.0, head_joint[1], 0.8]}
    return head_joint, camera


def _landmarks(open_head, identity, expression, rotation, head_joint, camera):
    tri, bary, valid = landmark_correspondence(open_head)
    out = open_head.forward(shape=identity, expression=expression, dtype=np.float64).vertices
    pts = np.einsum("lc,lcd->ld", bary, out[open_head.faces[tri]])
    world = (pts - head_joint) @ rotation.T + head_joint
    cam = world @ np.asarray(camera["R"]).T + np.asarray(camera["t"])
    k = np.asarray(camera["K"])
    uv = cam @ k.T
    return np.where(valid[:, None], uv[:, :2] / uv[:, 2:3], 0.0)


def test_the_correspondence_covers_the_face(open_head):
    tri, bary, valid = landmark_correspondence(open_head)
    assert valid.sum() >= 450 and len(valid) == 468
    np.testing.assert_allclose(bary[valid].sum(axis=1), 1.0, atol=1e-5)
    assert (bary[valid] >= -1e-6).all() and tri[valid].max() < len(open_head.faces)


def test_face_fit_recovers_expression_identity_and_a_head_turn(open_head, scene):
    head_joint, camera = scene
    rng = np.random.default_rng(3)
    identity = np.zeros(open_head.num_identity)
    identity[:6] = rng.normal(0, 1.0, 6)
    expression = np.zeros(open_head.num_expression)
    names = list(open_head.expression_names)
    expression[names.index("jawOpen")] = 0.5
    expression[names.index("mouthSmileLeft")] = 0.6
    turn = Rotation.from_euler("y", 12, degrees=True).as_matrix()
    marks = _landmarks(open_head, identity, expression, turn, head_joint, camera)
    fit = fit_face(open_head, marks, camera, np.eye(3), head_joint, head_joint)
    assert np.median(fit.residual_px) < 1.0
    assert abs(fit.expression[names.index("jawOpen")] - 0.5) < 0.15
    assert fit.expression[names.index("mouthSmileLeft")] > 0.3
    assert abs(np.degrees(np.linalg.norm(fit.rotation)) - 12) < 3
    assert np.corrcoef(fit.identity[:6], identity[:6])[0, 1] > 0.8
