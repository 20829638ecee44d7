"""Draping patterns and fitting garments to bodies of other shapes (garments.build, garments.fit)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fiton_usd.errors import InputError
from fiton_usd.garments import Garment
from fiton_usd.garments.body import body_of_shape, template_body
from fiton_usd.garments.build import build_garment, drape_pattern
from fiton_usd.garments.collision import BodyCollider, push_out
from fiton_usd.garments.fit import (
    COLLISION_CLEARANCE,
    INSIDE_DEPTH,
    bind_to_surface,
    carry_binding,
    fit_garment,
    fit_scale_translation,
    regression_transform,
    ridge_regression,
    train_correction,
    transfer_to_body,
)
from fiton_usd.garments.pattern import load_pattern
from fiton_usd.usd.garment import catalog_dir

#: A coarse mesh keeps the drapes of these tests to seconds; the figures hold at any resolution.
COARSE_CM = 3.0
SHORTS = catalog_dir() / "shorts" / "shorts.pattern.json"
#: Two seeded bodies well away from the template (first shape coefficients, in σ).
SHAPES = (np.array([1.2, -0.8, 0.6, 0.0, 0.5]), np.array([-1.0, 0.9, -0.5, 0.4, 0.0]))


@pytest.fixture(scope="module")
def shorts() -> Garment:
    return build_garment(SHORTS, resolution_cm=COARSE_CM)


def test_draped_shorts_sit_on_the_hips_outside_the_body(shorts):
    body = template_body()
    distance = BodyCollider(body.points, body.triangles).signed_distance(shorts.mesh.points)[0]
    assert np.mean(distance < -INSIDE_DEPTH) <= 0.005
    waist = np.unique(shorts.mesh.attachments["waist"])
    assert 0.9 < shorts.mesh.points[waist, 1].mean() < 1.1  # the waistband stays at the waist
    assert shorts.mesh.points[:, 1].min() > 0.4  # the legs end above the knees, not on the floor
    assert len(shorts.mesh.seams) == 0  # welded


def test_drape_is_deterministic(shorts):
    again, _ = drape_pattern(load_pattern(SHORTS), template_body(), resolution_cm=COARSE_CM)
    np.testing.assert_array_equal(again.points, shorts.mesh.points)


def test_surface_binding_carried_to_the_same_body_is_the_identity(shorts):
    body = template_body()
    binding = bind_to_surface(shorts.mesh.points, body.points, body.triangles)
    np.testing.assert_allclose(carry_binding(binding, body.points, body.triangles), shorts.mesh.points, atol=1e-9)


def test_scale_and_translation_of_a_known_transform_are_recovered():
    rng = np.random.default_rng(3)
    source = rng.normal(size=(200, 3))
    centre = np.array([0.1, 1.0, 0.0])
    truth = np.array([1.1, 0.95, 1.05, 0.02, -0.03, 0.01])
    target = truth[:3] * (source - centre) + centre + truth[3:]
    np.testing.assert_allclose(fit_scale_translation(source, target, centre), truth, atol=1e-12)
    regression = {"shape_dims": 2, "coef": [truth.tolist(), [0.0] * 6, [0.0] * 6], "centre": centre.tolist()}
    np.testing.assert_allclose(regression_transform(regression, np.array([5.0, -5.0])), truth)


#: Median per-vertex error (mm) the surface fit without a learned correction keeps to on these two
#: bodies, 32–38 cm taller or shorter than the template (far outside one size's wearers). Issue 6's
#: 10 mm is met with the correction: the slow test below and tools/eval_garments.py.
SURFACE_MEDIAN_MM = 15.0


@pytest.mark.parametrize("shape", SHAPES, ids=["larger", "smaller"])
def test_surface_fit_follows_the_drape_on_other_bodies(shorts, shape):
    body = body_of_shape(shape)
    reference = fit_garment(shorts, body, method="drape")
    fitted = fit_garment(shorts, body, method="surface", fallback=False)
    error_mm = np.linalg.norm(fitted.points - reference.points, axis=1) * 1000
    unfitted_mm = np.linalg.norm(shorts.mesh.points - reference.points, axis=1) * 1000
    assert np.median(error_mm) <= SURFACE_MEDIAN_MM
    assert np.median(error_mm) < 0.5 * np.median(unfitted_mm)  # far better than not fitting at all
    assert fitted.figures["inside_share"] <= 0.005


def test_fitted_weights_are_normalised_and_follow_the_legs(shorts):
    fitted = fit_garment(shorts, body_of_shape(SHAPES[0]), method="surface", fallback=False)
    np.testing.assert_allclose(fitted.joint_weights.sum(axis=1), 1.0, atol=1e-5)
    assert fitted.joint_weights.min() >= 0
    names = [fitted.joint_names[j] for j in fitted.joint_indices[:, 0]]
    low = fitted.points[:, 1] < 0.7
    assert {n for n, is_low in zip(names, low, strict=True) if is_low} <= {"thigh_l", "thigh_r", "calf_l", "calf_r"}


def test_bad_fitting_requests_are_refused_with_the_fix(shorts):
    body = template_body()
    with pytest.raises(InputError, match="choose one of surface, regression, drape"):
        fit_garment(shorts, body, method="bogus")
    with pytest.raises(InputError, match="no trained regression"):
        fit_garment(shorts, body, method="regression")
    imported = Garment(info=shorts.info, fabric=shorts.fabric, mesh=shorts.mesh, pattern=None)
    with pytest.raises(InputError, match="cannot be draped"):
        fit_garment(imported, body, method="drape")


def test_an_avatar_skin_in_another_vertex_order_gets_the_same_fit(shorts):
    body = body_of_shape(SHAPES[0])
    order = np.random.default_rng(5).permutation(len(body.points))
    inverse = np.argsort(order)
    shuffled = replace(body, points=body.points[order], triangles=inverse[body.triangles],
                       joint_indices=body.joint_indices[order], joint_weights=body.joint_weights[order])
    a = fit_garment(shorts, body, method="surface", fallback=False)
    b = fit_garment(shorts, shuffled, method="surface", fallback=False)
    np.testing.assert_allclose(b.points, a.points, atol=1e-4)


def test_a_correction_learned_from_drapes_off_the_transfer_by_a_linear_field_is_recovered(shorts):
    rng = np.random.default_rng(11)
    g = len(shorts.mesh.points)
    mean, slope = 0.004 * rng.standard_normal((g, 3)), 0.002 * rng.standard_normal((2, g, 3))
    shapes = np.clip(rng.standard_normal((8, 2)), -1.5, 1.5)
    drapes = [transfer_to_body(shorts, body_of_shape(s))[0] + mean + np.tensordot(s, slope, axes=1) for s in shapes]
    correction = train_correction(shorts, shapes, drapes, ridge=(10.0, 1e-12))
    assert correction.ridge == 1e-12  # cross-validation prefers no shrinking on exact data
    np.testing.assert_allclose(correction.coef[0], mean, atol=1e-6)
    np.testing.assert_allclose(correction.coef[1:], slope, atol=1e-6)
    assert correction.train_error_mm < 1e-3 and correction.bodies == 8
    # cross-validated on folds it was not trained on: exact data, so hardly any relax is best
    assert correction.relax_steps <= 2 and correction.validation_error_mm < 1.0
    # the surface fit adds it to its transfer (without a relax, only pushed out of the body)
    shape = np.array([0.7, -0.4])
    body = body_of_shape(shape)
    corrected = fit_garment(replace(shorts, correction=correction), body, relax_steps=0, check=False)
    expected = transfer_to_body(shorts, body)[0] + mean + np.tensordot(shape, slope, axes=1)
    expected = push_out(expected, BodyCollider(body.points, body.triangles),
                        shorts.fabric.thickness + COLLISION_CLEARANCE)
    np.testing.assert_allclose(corrected.points, expected, atol=1e-5)
    assert corrected.figures["inside_share"] == 0.0
    # beyond the trained range the model is held at its edge, not extrapolated
    edge = np.abs(shapes).max(axis=0)
    np.testing.assert_allclose(correction.shape_limit, edge)
    np.testing.assert_allclose(correction.offset(np.array([9.0, 0.0])), correction.offset(np.array([edge[0], 0.0])))


def test_a_correction_takes_the_stature_square_when_the_drapes_bend_with_stature(shorts):
    rng = np.random.default_rng(12)
    bend = 0.01 * rng.standard_normal((len(shorts.mesh.points), 3))
    shapes = np.clip(rng.standard_normal((8, 2)), -1.5, 1.5)
    drapes = [transfer_to_body(shorts, body_of_shape(s))[0] + s[0] ** 2 * bend for s in shapes]
    correction = train_correction(shorts, shapes, drapes, ridge=1e-12, relax_choices=(0,))
    assert correction.stature_squared and correction.shape_dims == 2
    np.testing.assert_allclose(correction.offset(np.array([0.8, 0.3])), 0.64 * bend, atol=1e-5)


def test_a_correction_needs_more_drapes_than_coefficients(shorts):
    from fiton_usd.errors import ShapeError

    with pytest.raises(ShapeError, match="N >= K"):
        train_correction(shorts, np.zeros((3, 2)), [shorts.mesh.points] * 3)
    with pytest.raises(ShapeError, match="N >= K"):
        train_correction(shorts, np.zeros((5, 2)), [shorts.mesh.points] * 5)  # 4 folds leave 3 to train on
    with pytest.raises(ShapeError, match="must have shape"):
        train_correction(shorts, np.zeros((8, 2)), [shorts.mesh.points[:-1]] * 8)


def test_wearers_of_one_size_spread_in_stature_like_adults():
    from fiton_usd.garments.body import SHAPE_LIMIT, sample_wearer_shapes

    shapes = sample_wearer_shapes(np.random.default_rng(0), 40)
    assert shapes.shape == (40, 10) and np.abs(shapes).max() <= SHAPE_LIMIT
    heights = [np.ptp(body_of_shape(s).points[:, 1]) for s in shapes[:12]]
    assert 0.04 < np.std(heights) < 0.16  # metres: adults' stature spreads about 10 cm
    assert 0.6 < np.std(shapes[:, 1:]) < 1.4  # the other coefficients: the whole shape space
    np.testing.assert_array_equal(sample_wearer_shapes(np.random.default_rng(0), 40), shapes)


@pytest.mark.slow
def test_surface_fit_with_a_learned_correction_is_within_10_mm_of_the_drape(shorts):
    """Issue 6's figure on a small seeded set: a correction from 8 coarse drapes, 2 held-out wearers."""
    from fiton_usd.garments.body import sample_wearer_shapes

    pattern = load_pattern(SHORTS)
    train = sample_wearer_shapes(np.random.default_rng(7), 8, dims=4)
    drapes = [drape_pattern(pattern, body_of_shape(s), resolution_cm=COARSE_CM)[0].points for s in train]
    garment = replace(shorts, correction=train_correction(shorts, train, drapes))
    for shape in sample_wearer_shapes(np.random.default_rng(2027), 2, dims=4):
        body = body_of_shape(shape)
        reference = fit_garment(garment, body, method="drape").points
        error_mm = np.linalg.norm(fit_garment(garment, body, fallback=False).points - reference, axis=1) * 1000
        plain_mm = np.linalg.norm(fit_garment(shorts, body, fallback=False).points - reference, axis=1) * 1000
        assert np.median(error_mm) <= 10.0
        assert np.median(error_mm) < np.median(plain_mm)  # the correction is what gets it there


def test_ridge_regression_shrinks_the_slopes_but_not_the_mean():
    rng = np.random.default_rng(4)
    x = np.hstack([np.ones((30, 1)), rng.normal(0, [0.3, 2.0], (30, 2))])
    truth = np.array([[0.5, -1.0], [2.0, 0.0], [-0.7, 3.0]])
    y = x @ truth
    np.testing.assert_allclose(ridge_regression(x, y, 1e-12), truth, atol=1e-8)
    shrunk = ridge_regression(x, y, 1e6)
    assert np.abs(shrunk[1:]).max() < 1e-3  # every slope, whatever its feature's spread
    np.testing.assert_allclose(shrunk[0], y.mean(axis=0) - x[:, 1:].mean(axis=0) @ shrunk[1:], atol=1e-6)
