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


def _resample_many(paths: np.ndarray, n: int) -> np.ndarray:
    """``(S, n, 3)``: each polyline of ``paths (S, m, 3)`` resampled to ``n`` points evenly spaced by arc length."""
    seg = np.linalg.norm(np.diff(paths, axis=1), axis=2)
    s = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(seg, axis=1)], axis=1)  # (S, m)
    t = np.linspace(0.0, 1.0, n)[None] * s[:, -1:]  # (S, n)
    k = np.clip((s[:, None, :] <= t[:, :, None]).sum(axis=2) - 1, 0, paths.shape[1] - 2)  # segment of each
    s0, s1 = np.take_along_axis(s, k, 1), np.take_along_axis(s, k + 1, 1)
    u = np.where(s1 > s0, (t - s0) / np.maximum(s1 - s0, 1e-12), 0.0)[..., None]
    a = np.take_along_axis(paths, k[..., None], 1)
    b = np.take_along_axis(paths, (k + 1)[..., None], 1)
    return a + u * (b - a)


def clear_face(curves: np.ndarray, zone) -> tuple[np.ndarray, np.ndarray]:
    """Strands ``curves (S, n, 3)`` (root first) ended where they first enter the zone, resampled to ``n`` points.

    Returns:
        The curves and ``(S,) bool``: the strands that were cut.
    """
    curves = np.array(curves, dtype=np.float64)
    inside = _in_zone(curves, zone)
    inside[:, 0] = False  # a root is on the scalp, never in front of the face
    cut = inside.any(axis=1)
    if not cut.any():
        return curves, cut
    ids = np.flatnonzero(cut)
    first = np.argmax(inside[ids], axis=1)
    a, b = curves[ids, first - 1], curves[ids, first]
    # the crossing: bisect each entering segment for the zone's edge
    lo, hi = np.zeros(len(ids)), np.ones(len(ids))
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        entered = _in_zone(a + mid[:, None] * (b - a), zone)
        lo, hi = np.where(entered, lo, mid), np.where(entered, mid, hi)
    crossing = a + lo[:, None] * (b - a)
    # the kept part, padded with the crossing (zero-length segments do not change the arc length)
    n = curves.shape[1]
    keep = np.arange(n)[None] < first[:, None]
    paths = np.where(keep[..., None], curves[ids], crossing[:, None])
    paths = np.concatenate([paths, crossing[:, None]], axis=1)
    curves[ids] = _resample_many(paths, n)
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
