"""Checks of fitted garments: torn edges, self-intersections, the trained range and the drape fallback."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.garments.body import body_of_shape, template_body
from fiton_usd.garments.fit import fit_garment
from fiton_usd.garments.quality import (
    TEAR_STRETCH,
    check_fit,
    check_range,
    self_intersections,
    self_intersections_reference,
    trained_shape_limit,
)
from fiton_usd.usd.garment import get_garment

#: The body of issue 14: 2.05 m, the size-M trousers tore at the shins.
TALL = np.array([1.0, -0.5, 0.3])
#: A wearer of size M near the template (σ units), well inside every garment's trained range.
WEARER = np.array([0.2, 0.3, -0.2])


@pytest.fixture(scope="module")
def shorts():
    return get_garment("shorts")[0]


@pytest.fixture(scope="module")
def tshirt():
    return get_garment("tshirt")[0]


def _check(garment, points):
    mesh = garment.mesh
    return check_fit(points, mesh.triangles, mesh.rest_xy, reference=mesh.points)


def _fold_front_through_back(garment) -> np.ndarray:
    """The garment with its front half mirrored behind its back (a fold-through, no edge torn)."""
    points = np.array(garment.mesh.points, dtype=np.float64)
    centre = np.median(points[:, 2])
    front = points[:, 2] > centre + 0.02
    points[front, 2] = 2 * (centre - 0.03) - points[front, 2]
    return points


def test_the_template_drape_passes_its_own_checks(shorts):
    check = _check(shorts, shorts.mesh.points)
    assert check.passed and check.torn_edges == 0 and check.tear_max == 0.0
    assert check.self_intersections == check.reference_intersections


def test_a_planted_tear_is_found_and_named(shorts):
    points = np.array(shorts.mesh.points, dtype=np.float64)
    leg = (points[:, 0] > 0.05) & (points[:, 1] < 0.6) & (points[:, 2] > 0)  # a flap of the left leg's front
    points[leg] += [0.0, -0.06, 0.04]
    check = _check(shorts, points)
    assert not check.passed
    assert check.torn_edges > 10 and check.tear_max > TEAR_STRETCH
    assert "torn edges" in check.problems()[0]


def test_a_planted_fold_through_is_found(shorts):
    points = _fold_front_through_back(shorts)
    check = _check(shorts, points)
    assert check.self_intersections > check.intersections_allowed
    assert not check.passed and any("folded through" in p for p in check.problems())


def test_fast_and_reference_self_intersections_agree_on_a_fold(shorts):
    points = _fold_front_through_back(shorts)
    tri = shorts.mesh.triangles
    centre = points[tri].mean(axis=1)
    part = tri[(centre[:, 0] > 0.1) & (centre[:, 1] > 0.75) & (centre[:, 1] < 0.95)]  # one hip, 540 triangles
    fast, fast_pairs = self_intersections(points, part, return_pairs=True)
    slow, slow_pairs = self_intersections_reference(points, part, return_pairs=True)
    assert fast == slow > 0
    np.testing.assert_array_equal(fast_pairs, slow_pairs)


def test_triangles_that_share_a_vertex_never_count_as_crossing():
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.2, 0.2, 0.5]], dtype=np.float64)
    piercing = np.array([[0, 1, 2], [1, 3, 4]])  # shares vertex 1, and its edge 3–4 pierces the first
    assert self_intersections(points, piercing) == 0
    points = np.vstack([points, [[0.9, 0.9, 0.2]]])
    crossing = np.array([[0, 1, 2], [3, 4, 5]])
    assert self_intersections(points, crossing) == self_intersections_reference(points, crossing) == 1
    points[3:, 0] += 2.0  # the second triangle moved clear of the first
    assert self_intersections(points, crossing) == self_intersections_reference(points, crossing) == 0


def test_a_tall_body_is_named_outside_the_trained_stature():
    body = body_of_shape(TALL)
    from fiton_usd.garments.quality import body_measures

    trousers = get_garment("trousers")[0]
    measures = body_measures(body.points, body.triangles, body.joint_names, body.rest_joints)
    found = check_range("trousers", "bottom", trousers.correction.shape_limit, body.shape, measures)
    assert not found.in_range
    assert found.outside[0].startswith("stature 2.05 m is outside the 1.5")
    low, high = found.ranges["stature"]
    assert 1.5 < low < 1.6 and 1.88 < high < 1.95  # the wearers of one size: ±2 SD of 10 cm about 1.73 m
    template = template_body()
    same = check_range("trousers", "bottom", trousers.correction.shape_limit, template.shape,
                       body_measures(template.points, template.triangles, template.joint_names,
                                     template.rest_joints))
    assert same.in_range and same.outside == []


def test_the_correction_is_not_evaluated_beyond_the_wearers_range():
    limit = trained_shape_limit(np.array([0.98, 1.99, 1.72]), 3)
    np.testing.assert_allclose(limit, [0.6, 1.99, 1.72])  # β₀: 2 SD of 0.3, not the one short outlier


def test_a_fit_in_range_passes_its_checks_without_a_warning(tshirt):
    fitted = fit_garment(tshirt, body_of_shape(WEARER))
    figures = fitted.figures
    assert fitted.method == "surface" and figures["fallback"] is None
    assert figures["in_range"] and figures["checks_passed"] and figures["warnings"] == []
    assert figures["torn_edges"] == 0 and figures["checks"]["tear_max"] < TEAR_STRETCH
    assert figures["check_seconds"] < 0.5


def test_a_body_out_of_range_without_fallback_is_warned_about_by_its_measure(tshirt, caplog):
    with caplog.at_level("WARNING"):
        fitted = fit_garment(tshirt, body_of_shape(TALL), fallback=False)
    assert fitted.method == "surface" and fitted.figures["in_range"] is False
    assert "stature 2.05 m" in fitted.figures["warnings"][0]
    assert "stature 2.05 m" in caplog.text


@pytest.mark.slow
def test_the_tall_bodys_trousers_are_draped_whole_with_a_warning(caplog):
    trousers = get_garment("trousers")[0]
    with caplog.at_level("WARNING"):
        fitted = fit_garment(trousers, body_of_shape(TALL))
    figures = fitted.figures
    assert fitted.method == "drape" and figures["fallback"]["method"] == "drape"
    assert "stature 2.05 m" in figures["warnings"][0] and "draped instead" in figures["warnings"][0]
    assert figures["torn_edges"] == 0 and figures["checks_passed"]
    assert figures["checks"]["tear_max"] < TEAR_STRETCH
    assert figures["self_intersections"] <= figures["checks"]["reference_intersections"]
    assert "draped instead" in caplog.text
