"""Head alignment: both methods against known truth on a small seeded set (the benchmark's setup)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fiton_usd.assemble.align import align_procrustes, order_loop, resample_loop

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import bench_alignment  # noqa: E402


@pytest.fixture(scope="module")
def with_scale():
    return bench_alignment.run(n=8, seed=3, with_scale=True, methods=("procrustes",))


@pytest.fixture(scope="module")
def without_scale():
    return bench_alignment.run(n=6, seed=3, with_scale=False)


def test_procrustes_recovers_rotation_translation_and_scale(with_scale):
    r = with_scale["procrustes"]
    assert max(r["rot_deg"]) <= 0.1
    assert max(r["trans_mm"]) <= 0.5
    assert max(r["gap_mm"]) <= 0.5


def test_paper_method_converges_on_rigid_cases_with_gaussian_weighting(without_scale):
    r = without_scale["paper (gaussian)"]
    assert np.median(r["rot_deg"]) <= 0.5
    assert np.median(r["gap_mm"]) <= 1.0
    assert np.mean(r["converged"]) >= 0.75


def test_paper_method_as_printed_does_not_converge(without_scale):
    # documented: exp(+u) with the variance as sigma weights the outliers and wanders off
    assert np.median(without_scale["paper (printed)"]["rot_deg"]) > 10


def test_procrustes_is_much_faster_than_the_paper_method(without_scale):
    fast = np.median(without_scale["procrustes"]["ms"])
    slow = np.median(without_scale["paper (gaussian)"]["ms"])
    assert slow > 20 * fast  # the benchmark reports the ratio (>= 100x there); this guards the order


def test_loops_are_ordered_from_the_front_midline_towards_plus_x(open_head):
    t = open_head.template.astype(np.float64)
    loop = order_loop(np.roll(open_head.neck_loop[::-1], 7), t)
    assert abs(t[loop[0], 0]) < 1e-4 and t[loop[0], 2] > t[loop, 2].mean()
    assert t[loop[1], 0] > 0
    np.testing.assert_array_equal(loop, order_loop(open_head.neck_loop, t))


def test_resampling_spaces_points_evenly_by_arc_length():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    pts = resample_loop(square, 8)
    steps = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.5)


def test_procrustes_on_a_synthetic_ring_with_a_known_similarity():
    angle = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.stack([0.06 * np.sin(angle), 1.5 + 0.01 * np.cos(3 * angle), 0.05 * np.cos(angle)], axis=1)
    r = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()
    moved = 1.07 * ring @ r.T + [0.01, -0.02, 0.03]
    fit = align_procrustes(moved, ring)
    np.testing.assert_allclose(fit.apply(moved), ring, atol=1e-6)
    assert abs(fit.scale - 1 / 1.07) < 1e-6
