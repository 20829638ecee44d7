"""Visibility by ray casting: which points a camera sees past a mesh (Mitsuba shadow rays)."""

from __future__ import annotations

import numpy as np

from ._mitsuba import load_mitsuba, set_buffer

__all__ = ["visible_from_camera", "OCCLUSION_TOLERANCE_M"]

#: A point is seen when nothing lies on the camera ray more than this in front of it.
OCCLUSION_TOLERANCE_M = 2e-3


def visible_from_camera(points_cam: np.ndarray, triangles: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``(N,) bool``: is each of ``targets (N, 3)`` seen from the camera at the origin past the mesh?

    Casts one shadow ray per target from the camera centre (OpenCV frame: the
    origin) through Mitsuba, over the mesh ``points_cam (V, 3)``,
    ``triangles (F, 3)``; a target is hidden when the ray meets the mesh more
    than :data:`OCCLUSION_TOLERANCE_M` before it.
    """
    mi = load_mitsuba()
    mesh = mi.Mesh("occluder", len(points_cam), len(triangles))
    params = mi.traverse(mesh)
    set_buffer(params, "vertex_positions", np.asarray(points_cam, np.float32).ravel())
    set_buffer(params, "faces", np.asarray(triangles, np.uint32).ravel())
    params.update()
    scene = mi.load_dict({"type": "scene", "occluder": mesh})
    targets = np.asarray(targets, dtype=np.float64)
    dist = np.linalg.norm(targets, axis=1)
    direction = targets / np.maximum(dist, 1e-12)[:, None]
    reach = np.maximum(dist - OCCLUSION_TOLERANCE_M, 0.0)
    if mi.variant().startswith("scalar"):
        hidden = []
        for d, t in zip(direction, reach, strict=True):
            ray = mi.Ray3f(mi.Point3f(0.0), mi.Vector3f(*map(float, d)))
            ray.maxt = float(t)
            hidden.append(bool(scene.ray_test(ray)))
        return ~np.asarray(hidden, dtype=bool)
    zeros = mi.Float(np.zeros(len(targets), np.float32))
    ray = mi.Ray3f(mi.Point3f(zeros, zeros, zeros), mi.Vector3f(*(mi.Float(direction[:, i].astype(np.float32))
                                                                    for i in range(3))))
    ray.maxt = mi.Float(reach.astype(np.float32))
    return ~np.asarray(scene.ray_test(ray), dtype=bool)
