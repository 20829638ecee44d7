"""The face kept clear of head hair: strands that would fall in front of it end at the brows.

A style's strands are grown down its shell under gravity, and a fringe's strands go on past the
shell's edge: bob01's fringe fell over the eyes, nose and mouth (the likeness the face fit and
texture built, hidden). Real fringes are cut at the brows. The zone is found on the body itself,
from the catalogue's eyebrows (any body shape carries them): below the brows' top, within their
span, in front of their back edge less :data:`FACE_DEPTH_M`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["face_zone", "clear_face", "hold_outside"]

#: Hair may reach this far below the top of the brows (metres): a fringe that touches the brows.
FRINGE_BELOW_BROW_M = 0.004
#: The zone reaches this far behind the brows' back edge (the temples; the cheeks stay in front of it).
FACE_DEPTH_M = 0.02


def face_zone(brows: np.ndarray) -> tuple[float, float, float, float]:
    """``(top_y, centre_x, half_width, back_z)`` of the face zone from the eyebrows' points ``(B, 3)`` (rest pose)."""
    brows = np.asarray(brows, dtype=np.float64)
    lo, hi = brows.min(axis=0), brows.max(axis=0)
    return (float(hi[1] - FRINGE_BELOW_BROW_M), float(0.5 * (lo[0] + hi[0])), float(0.5 * (hi[0] - lo[0])),
            float(lo[2] - FACE_DEPTH_M))


def _in_zone(points: np.ndarray, zone) -> np.ndarray:
    top, cx, half, back = zone
    return (points[..., 1] < top) & (np.abs(points[..., 0] - cx) < half) & (points[..., 2] > back)


def clear_face(curves: np.ndarray, zone) -> tuple[np.ndarray, np.ndarray]:
    """Strands ``curves (S, n, 3)`` (root first) ended where they first enter the zone, resampled to ``n`` points.

    Returns:
        The curves and ``(S,) bool``: the strands that were cut.
    """
    from .strands import _resample

    curves = np.array(curves, dtype=np.float64)
    inside = _in_zone(curves, zone)
    inside[:, 0] = False  # a root is on the scalp, never in front of the face
    cut = inside.any(axis=1)
    for s in np.flatnonzero(cut):
        first = int(np.argmax(inside[s]))
        a, b = curves[s, first - 1], curves[s, first]
        # the crossing: bisect the segment for the zone's edge
        lo, hi = 0.0, 1.0
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if _in_zone(a + mid * (b - a), zone) else (mid, hi)
        path = np.concatenate([curves[s, :first], (a + lo * (b - a))[None]])
        normal = path[-1] - path[0]
        normal = normal / max(np.linalg.norm(normal), 1e-9)
        curves[s] = _resample(path, curves.shape[1], 0.004, normal)
    return curves, cut


def hold_outside(curves: np.ndarray, zone) -> np.ndarray:
    """Strands ``curves (S, n, 3)`` whose points a later push-out moved into the zone, held at their last
    point outside it (the strand ends there: repeated points are a B-spline's end)."""
    curves = np.array(curves, dtype=np.float64)
    inside = _in_zone(curves, zone)
    inside[:, 0] = False
    for s in np.flatnonzero(inside.any(axis=1)):
        first = int(np.argmax(inside[s]))
        curves[s, first:] = curves[s, first - 1]
    return curves
