"""A scalp cap: the skin under a hairstyle's roots, lifted a hair's breadth and coloured as the hair.

An avatar's strands stand for a denser head of hair than they are (AVATAR_DENSITY keeps the render
within its budget: 7,200 strands of bob01 against a person's 100,000), so the scalp's skin shows
between them: a pink crown under brown hair, in our renders and in a photo reader's eyes (the
crown's colour read off a synthetic photo was the skin's and the hair's mixed, ΔE2000 18 from the
hair's). Real-time hair does what a person's dense roots do with a cap: the skin's triangles where the
roots are, :data:`CAP_LIFT_M` outside the skin (under every strand's first point after its root),
skinned with the skin's own weights, in the hair's albedo. A plain mesh: every USD client draws it.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError
from ._types import HairCap

__all__ = ["HairCap", "scalp_cap", "CAP_LIFT_M", "CAP_REACH_M"]

#: The cap lies this far outside the skin: in front of it for any renderer's depth test and
#: shadow-ray offset (Mitsuba's is relative, ~1e-4 of the scene), well inside the strands'
#: 1.5 mm clearance (HAIR_CLEARANCE_M).
CAP_LIFT_M = 3.0e-4
#: A skin triangle joins the cap when a root lies on it or its centre is within this of a root: about
#: two root spacings at the avatar density (7,200 roots over ~300 cm²: 2 mm apart), so the cap ends
#: at the hairline.
CAP_REACH_M = 4.0e-3


def scalp_cap(roots: np.ndarray, points: np.ndarray, triangles: np.ndarray, joint_indices: np.ndarray,
              joint_weights: np.ndarray, *, reach: float = CAP_REACH_M, lift: float = CAP_LIFT_M) -> HairCap | None:
    """The cap under ``roots (S, 3)`` on the skin ``points (V, 3)``, ``triangles (F, 3)`` with its weights ``(V, K)``.

    Returns None when no skin triangle is within ``reach`` of a root.
    """
    from scipy.spatial import cKDTree

    from .strands import _vertex_normals

    vertices = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64)
    roots = np.asarray(roots, dtype=np.float64)
    if roots.ndim != 2 or roots.shape[1] != 3 or vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ShapeError(f"roots {roots.shape} and skin points {vertices.shape} must be (n, 3)")
    if len(roots) == 0:
        return None
    from ..garments.skinning import closest_points

    centres = vertices[tris].mean(axis=1)
    near = np.isfinite(cKDTree(roots).query(centres, distance_upper_bound=reach)[0])
    # and every triangle a root lies on (a big one's centre can be farther than ``reach`` from its roots)
    on, _, distance, _ = closest_points(roots, vertices, tris, max_distance=reach)
    near[on[np.isfinite(distance)]] = True
    if not near.any():
        return None
    # close the gaps: every triangle whose corners are all cap corners joins (a gap's rim vertex would be
    # shared by two fans: a non-manifold vertex to USD's checkers)
    corner = np.zeros(len(vertices), bool)
    corner[tris[near].ravel()] = True
    near |= corner[tris].all(axis=1)
    chosen = tris[near]
    used, local = np.unique(chosen, return_inverse=True)
    normals = _vertex_normals(vertices, tris)[used]
    lifted = vertices[used] + lift * normals
    return HairCap(points=lifted.astype(np.float32), triangles=local.reshape(-1, 3).astype(np.int32),
                   joint_indices=np.asarray(joint_indices)[used].astype(np.int32),
                   joint_weights=np.asarray(joint_weights, dtype=np.float32)[used], skin_vertices=used,
                   normals=normals.astype(np.float32))
