"""Plane cuts through the neck, for bodies that store no neck loop."""

from __future__ import annotations

import numpy as np

from fiton_usd.assemble.neck import interpolate_at_cut, plane_cut
from fiton_usd.models._topology import boundary_loops


def _neck_plane(model):
    names = list(model.joint_names)
    joints = model.joint_template
    neck, head = joints[names.index("neck_01")], joints[names.index("head")]
    return 0.5 * (neck + head), head - neck


def test_plane_cut_leaves_one_closed_loop_on_the_plane(open_body):
    origin, normal = _neck_plane(open_body)
    foot = int(np.argmin(open_body.template[:, 1]))
    cut = plane_cut(open_body.template, open_body.faces, origin, normal, foot)
    loops = boundary_loops(cut.triangles)
    assert len(loops) == 1 and set(loops[0].tolist()) == set(cut.loop.tolist())
    on_plane = (cut.points[cut.loop] - origin) @ (normal / np.linalg.norm(normal))
    assert np.abs(on_plane).max() < 1e-9
    below = (cut.points[np.unique(cut.triangles)] - origin) @ normal
    assert below.max() <= 1e-9
    assert 30 < len(cut.loop) < 200


def test_values_are_interpolated_onto_the_cut(open_body):
    origin, normal = _neck_plane(open_body)
    foot = int(np.argmin(open_body.template[:, 1]))
    cut = plane_cut(open_body.template, open_body.faces, origin, normal, foot)
    np.testing.assert_allclose(interpolate_at_cut(open_body.template.astype(np.float64), cut), cut.points,
                               atol=1e-6)
    w = interpolate_at_cut(open_body.skin_weights.astype(np.float64), cut)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
