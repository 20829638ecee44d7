"""What the fits share: the pinhole projection with its Jacobian, and Levenberg–Marquardt damping."""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["project", "Damping"]


def project(pts: np.ndarray, f: float, c: np.ndarray, jac: np.ndarray | None = None):
    """Pixels ``(N, 2)`` of camera-frame points ``(N, 3)`` (OpenCV), and ``d pixels / d params``.

    ``jac`` is ``(N, 3, P)``, the points' Jacobian; the result's is ``(N, 2, P)``.
    """
    z = np.maximum(pts[:, 2:3], 1e-6)
    uv = f * pts[:, :2] / z + c
    if jac is None:
        return uv, None
    dproj = np.zeros((len(pts), 2, 3))
    dproj[:, 0, 0] = f / z[:, 0]
    dproj[:, 1, 1] = f / z[:, 0]
    dproj[:, 0, 2] = -f * pts[:, 0] / z[:, 0] ** 2
    dproj[:, 1, 2] = -f * pts[:, 1] / z[:, 0] ** 2
    return uv, np.einsum("kij,kjp->kip", dproj, jac)


class Damping:
    """Levenberg–Marquardt damping: a step that lowers the cost is taken and the damping shrinks;
    one that does not is refused and the damping grows. ``done`` once the cost stalls or the
    damping runs away."""

    def __init__(self, lam: float = 1e-3, stall: float = 1e-6):
        self.lam = lam
        self.stall = stall
        self.done = False

    def solve(self, h: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The damped Gauss–Newton step ``-(H + λ diag H)⁻¹ g``."""
        return -np.linalg.solve(h + self.lam * np.diag(np.diag(h) + 1e-9), g)

    def judge(self, current: float, new: float) -> bool:
        """Whether to take a step from cost ``current`` to ``new`` (and update the damping)."""
        if new < current:
            self.lam = max(self.lam / 3, 1e-7)
            self.done = current - new < self.stall * current
            return True
        self.lam *= 4
        self.done = self.lam > 1e6
        return False
