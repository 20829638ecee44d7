"""Rigging a stitched avatar: weight transfer, seam smoothing, head joints and blend shapes.

Pure functions over arrays. Skin weights are dense ``(V, J)`` rows summing to
1 while they are edited, and compacted to per-vertex influences at the end.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..constants import MAX_SKIN_INFLUENCES

log = logging.getLogger(__name__)

__all__ = ["transfer_weights", "smooth_weights", "compact_influences"]

#: Nearest source vertices blended (inverse distance) per target vertex.
TRANSFER_NEIGHBOURS = 4


def transfer_weights(target_points: np.ndarray, source_points: np.ndarray, source_weights: np.ndarray,
                     *, neighbours: int = TRANSFER_NEIGHBOURS) -> np.ndarray:
    """Weights ``(Vt, J)`` for ``target_points`` from the nearest source vertices.

    Inverse-distance blend of the ``neighbours`` closest source vertices (a
    target vertex on a source vertex takes its weights exactly).
    """
    tree = cKDTree(source_points)
    dist, idx = tree.query(target_points, k=neighbours)
    dist = np.atleast_2d(dist)
    idx = np.atleast_2d(idx)
    w = 1.0 / np.maximum(dist, 1e-9) ** 2
    exact = dist[:, 0] < 1e-9
    w[exact] = 0.0
    w[exact, 0] = 1.0
    w /= w.sum(axis=1, keepdims=True)
    out = np.einsum("vk,vkj->vj", w, source_weights[idx])
    return out / out.sum(axis=1, keepdims=True)


def smooth_weights(weights: np.ndarray, triangles: np.ndarray, band: np.ndarray, *,
                   iterations: int = 6) -> np.ndarray:
    """Average the weights of the ``band`` vertices with their neighbours (others fixed)."""
    n = len(weights)
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(np.float64)
    degree = np.maximum(np.asarray(adj.sum(axis=1)).ravel(), 1.0)
    out = weights.copy()
    for _ in range(iterations):
        mean = (adj @ out) / degree[:, None]
        out[band] = 0.5 * out[band] + 0.5 * mean[band]
    return out / out.sum(axis=1, keepdims=True)


def compact_influences(weights: np.ndarray, max_influences: int = MAX_SKIN_INFLUENCES,
                       min_weight: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``(V, J)`` weights → ``(indices, weights)`` of at most ``max_influences`` per vertex."""
    dense = np.where(weights < min_weight, 0.0, weights)
    k = min(max_influences, dense.shape[1])
    idx = np.argsort(-dense, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(dense, idx, axis=1)
    w /= w.sum(axis=1, keepdims=True)
    used = max(1, int((w > 0).sum(axis=1).max()))
    idx, w = idx[:, :used], w[:, :used]
    return np.where(w > 0, idx, 0).astype(np.int32), w.astype(np.float32)
