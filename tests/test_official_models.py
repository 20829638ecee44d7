"""Official layouts (SMPL, SMPL-X, FLAME) through ``load``, with synthetic files."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd import models
from fiton_usd.errors import ModelError, ModelFormatError, ShapeError


def _reference(model, shape, pose, posedirs_layout):
    d = model.data
    extra = [] if d.expression_dirs is None else [d.expression_dirs]
    dirs = np.concatenate([d.shapedirs, *extra], axis=2)
    return models.lbs_reference(
        shape, pose,
        template=d.template,
        shapedirs=dirs.reshape(-1, dirs.shape[2]).T,
        joint_regressor=d.joint_regressor.toarray(),
        parents=d.parents,
        skin_weights=d.skin_weights.toarray(),
        posedirs=posedirs_layout,
    )


def test_synthetic_smpl_pickle_round_trips_through_load(smpl_file):
    path, payload = smpl_file
    model = models.load(path)
    assert isinstance(model, models.BodyModel) and model.family == "smpl"
    np.testing.assert_array_equal(model.template, payload["v_template"].astype(np.float32))
    np.testing.assert_array_equal(model.data.shapedirs, payload["shapedirs"])
    np.testing.assert_allclose(model.skin_weights, payload["weights"], atol=1e-6)
    np.testing.assert_array_equal(model.faces, payload["f"])
    np.testing.assert_allclose(model.data.joint_regressor.toarray(), payload["J_regressor"].toarray())
    assert model.parents[0] == -1 and list(model.parents[1:4]) == [0, 0, 0]
    assert model.num_shape == 10 and model.num_expression == 0
    assert model.joint_names[0] == "pelvis" and len(model.joint_names) == 24


def test_smpl_pose_correctives_are_applied(smpl_file):
    path, payload = smpl_file
    model = models.load(path)
    rng = np.random.default_rng(5)
    shape, pose = rng.normal(size=10), rng.normal(scale=0.5, size=(24, 3))
    out = model.forward(shape, pose, dtype=np.float64)
    posedirs = payload["posedirs"].reshape(-1, 207).T
    ref_v, ref_j = _reference(model, shape, pose, posedirs)
    assert np.abs(out.vertices - ref_v).max() < 1e-9
    assert np.abs(out.joints - ref_j).max() < 1e-9
    without, _ = _reference(model, shape, pose, None)
    assert np.abs(out.vertices - without).max() > 1e-3  # the correctives did something


def test_synthetic_flame_pickle_splits_identity_and_expression(flame_file):
    path, payload = flame_file
    model = models.load(path)
    assert isinstance(model, models.HeadModel) and model.family == "flame"
    assert model.num_shape == 300 and model.num_expression == 100
    np.testing.assert_array_equal(model.data.expression_dirs, payload["shapedirs"][:, :, 300:])
    rng = np.random.default_rng(1)
    expr = rng.normal(size=100)
    out = model.forward(expression=expr, dtype=np.float64)
    expected = payload["v_template"] + payload["shapedirs"][:, :, 300:] @ expr
    np.testing.assert_allclose(out.vertices, expected, atol=1e-9)


def test_synthetic_smplx_npz_loads_with_55_joints(smplx_file):
    path, payload = smplx_file
    model = models.load(path)
    assert model.family == "smplx" and model.num_joints == 55
    assert model.num_shape == 10 and model.num_expression == 10
    out = model.forward(pose=np.zeros((2, 55, 3)))
    assert out.vertices.shape == (2, 80, 3)


def test_unknown_model_name_lists_the_available_ones():
    with pytest.raises(ModelError, match="available: open-body, open-head"):
        models.load("smpl-neutral")


def test_a_file_that_is_not_a_model_names_the_missing_keys(tmp_path):
    path = tmp_path / "not_a_model.npz"
    np.savez(path, v_template=np.zeros((4, 3)), faces=np.zeros((2, 3)))
    with pytest.raises(ModelFormatError, match=r"missing keys \['shapedirs', 'J_regressor'"):
        models.load(path)


def test_a_corrupt_npz_is_a_format_error(tmp_path):
    path = tmp_path / "broken.npz"
    path.write_bytes(b"this is not a zip file")
    with pytest.raises(ModelFormatError, match="broken.npz"):
        models.load(path)


def test_wrong_array_shapes_in_a_file_quote_expected_and_given(tmp_path, smplx_file):
    _, payload = smplx_file
    payload = dict(payload, weights=payload["weights"][:, :50])
    path = tmp_path / "bad_weights.npz"
    np.savez(path, **payload)
    with pytest.raises(ModelFormatError, match=r"weights must have shape \(80, 55\), got \(80, 50\)"):
        models.load(path)


def test_wrong_argument_shapes_quote_expected_and_given(open_body):
    with pytest.raises(ShapeError, match=r"pose must have shape \(\.\.\., 53, 3\).*got \(52, 3\)"):
        open_body.forward(pose=np.zeros((52, 3)))
    with pytest.raises(ShapeError, match=r"shape must have shape \(\.\.\., k\) with k <= 32.*\(40,\)"):
        open_body.forward(shape=np.zeros(40))
    with pytest.raises(ShapeError, match=r"translation must have shape \(\.\.\., 3\).*\(2,\)"):
        open_body.forward(translation=np.zeros(2))
    with pytest.raises(ShapeError, match="no expression space"):
        open_body.forward(expression=np.zeros(3))


def test_missing_file_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        models.load(tmp_path / "SMPL_MALE.pkl")


def test_official_joint_name_lists_have_the_layout_sizes():
    from fiton_usd.models._joint_names import FLAME_JOINTS, SMPL_JOINTS, SMPLH_JOINTS, SMPLX_JOINTS

    sizes = [len(set(names)) for names in (SMPL_JOINTS, SMPLH_JOINTS, SMPLX_JOINTS, FLAME_JOINTS)]
    assert sizes == [24, 52, 55, 5]
