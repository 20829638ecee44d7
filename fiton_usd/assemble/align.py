"""Head alignment: place a separately made head onto a body's neck.

Two methods, as pure functions over arrays (metres, Y up, facing +Z):

- :func:`align_procrustes` (the default): the closed-form similarity
  (rotation, translation, scale; Umeyama 1991) that maps the head's neck loop
  onto the body's, both resampled to corresponding points by arc length from
  their front symmetry-plane vertex.
- :func:`align_paper`: the iterative method of Kuruppu et al. — turn the head
  about y and z until its symmetry line is planar, then about x until a line of
  vertices along z sits at its learned height, then translate the neck bottom
  onto the body's neck top. Kept as published, and benchmarked against the
  closed form by ``tools/bench_alignment.py``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["Similarity", "order_loop", "resample_loop", "align_procrustes", "align_paper",
           "PaperTarget", "paper_target"]

#: Points each loop is resampled to for the closed-form fit.
LOOP_SAMPLES = 64


@dataclass(frozen=True)
class Similarity:
    """``x' = scale · R x + t``, plus what the method reports about itself.

    Attributes:
        rotation: ``(3, 3)``; translation: ``(3,)`` metres; scale: unitless.
        iterations: optimiser steps (0 for closed forms); converged; seconds.
        figures: method-specific numbers (errors per stage, weighting, …).
    """

    rotation: np.ndarray
    translation: np.ndarray
    scale: float = 1.0
    iterations: int = 0
    converged: bool = True
    seconds: float = 0.0
    figures: dict = field(default_factory=dict)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform ``points (N, 3)``."""
        return self.scale * points @ self.rotation.T + self.translation

    def matrix(self) -> np.ndarray:
        """The ``(4, 4)`` column-vector matrix of the transform."""
        m = np.eye(4)
        m[:3, :3] = self.scale * self.rotation
        m[:3, 3] = self.translation
        return m

    @property
    def angle_deg(self) -> float:
        return float(np.degrees(Rotation.from_matrix(self.rotation).magnitude()))


def order_loop(loop: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``loop`` restarted at its front symmetry-plane vertex and walking towards +x.

    ``points`` are rest-pose positions (facing +Z, symmetric about x = 0) that fix
    the order; apply the result to any posed copy of the same vertices.
    """
    loop = np.asarray(loop)
    p = points[loop]
    near_plane = np.abs(p[:, 0]) <= np.abs(p[:, 0]).min() + 1e-4
    start = int(np.argmax(np.where(near_plane, p[:, 2], -np.inf)))
    loop = np.roll(loop, -start)
    if points[loop[1], 0] < points[loop[-1], 0]:
        loop = np.concatenate([loop[:1], loop[1:][::-1]])
    return loop


def resample_loop(points: np.ndarray, count: int = LOOP_SAMPLES) -> np.ndarray:
    """``count`` points evenly spaced by arc length along the closed polyline ``points (n, 3)``."""
    closed = np.vstack([points, points[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0:
        raise InputError("a neck loop has zero length (all its vertices coincide)")
    s = np.linspace(0.0, cum[-1], count, endpoint=False)
    return np.stack([np.interp(s, cum, closed[:, k]) for k in range(3)], axis=1)


def align_procrustes(head_loop: np.ndarray, body_loop: np.ndarray, *, scale: bool = True,
                     samples: int = LOOP_SAMPLES) -> Similarity:
    """The similarity taking the head's neck loop onto the body's (Umeyama's closed form).

    Args:
        head_loop: ``(n, 3)`` head neck-loop points, ordered by :func:`order_loop`.
        body_loop: ``(m, 3)`` body neck-loop points, ordered the same way.
        scale: estimate a uniform scale (else 1).
    """
    t0 = time.perf_counter()
    a = resample_loop(np.asarray(head_loop, dtype=np.float64), samples)
    b = resample_loop(np.asarray(body_loop, dtype=np.float64), samples)
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - ma, b - mb
    cov = b0.T @ a0 / samples
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    sign[2, 2] = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = u @ sign @ vt
    s = float(np.trace(np.diag(d) @ sign) / (a0 ** 2).sum(axis=1).mean()) if scale else 1.0
    t = mb - s * r @ ma
    gap = float(np.linalg.norm(s * a @ r.T + t - b, axis=1).mean())
    return Similarity(r, t, s, 0, True, time.perf_counter() - t0, {"loop_rms_m": gap, "samples": samples})


@dataclass(frozen=True)
class PaperTarget:
    """What :func:`align_paper` needs of a head model, learned from its rest template.

    Attributes:
        midline: vertex ids on the symmetry line (mirror of themselves).
        pitch_line: vertex ids of a line along z (midline vertices at brow level,
            face and back of the skull) whose heights fix the pitch;
            ``pitch_offset`` is their learned height above the neck loop's
            centre, metres (the paper's d).
        neck_loop: the head's neck-loop vertex ids, ordered.
    """

    midline: np.ndarray
    pitch_line: np.ndarray
    pitch_offset: float
    neck_loop: np.ndarray


def paper_target(template: np.ndarray, mirror: np.ndarray, neck_loop: np.ndarray) -> PaperTarget:
    """Learn the paper method's vertex sets and offset ``d`` from a head's rest template."""
    ids = np.arange(len(template))
    midline = ids[mirror == ids]
    if len(midline) < 8:
        raise InputError(f"the head has {len(midline)} symmetry-line vertices; the paper method needs 8 or more")
    centre = template[neck_loop].mean(axis=0)
    # a line along z: the midline vertices at one height (brow level), front and back of
    # the skull; in the rest pose they share a height, so only the right pitch levels them
    top = template[:, 1].max()
    level = centre[1] + 0.65 * (top - centre[1])
    low = midline[np.abs(template[midline, 1] - level) < 0.012]
    if len(low) < 3 or np.ptp(template[low, 2]) < 0.05:
        raise InputError("the head's symmetry line has no front-to-back run of vertices at brow level; "
                         "use --align procrustes")
    offset = float((template[low, 1] - centre[1]).mean())
    return PaperTarget(midline, low, offset, np.asarray(neck_loop))


def _weight(z: np.ndarray, weighting: str) -> np.ndarray:
    alpha = z.mean()
    if weighting == "printed":
        # exactly as printed: sigma is the variance, and the weight grows away from the mean
        sigma = z.var() or 1.0
        return np.exp(np.minimum(((z - alpha) / sigma) ** 2, 50.0))
    # the centred, decaying weighting the paper's text describes; sigma as a standard
    # deviation (the variance, in metres, is so small that every weight would vanish)
    sigma = z.std() or 1.0
    return np.exp(-(((z - alpha) / sigma) ** 2))


def _search(error, *, step0: float, max_iter: int, tol: float) -> tuple[float, int, float, bool]:
    """The paper's update ``R_i = R_{i-1} + 360 · C · E_i`` for one angle (degrees).

    ``C`` grows while the error falls and shrinks and flips sign when it rises.
    """
    angle, c = 0.0, step0
    e_prev = error(angle)
    for i in range(1, max_iter + 1):
        trial = angle + 360.0 * c * e_prev
        e = error(trial)
        if e < e_prev:
            angle, e_prev = trial, e
            c *= 1.5
        else:
            c *= -0.5
        if abs(360.0 * c * e_prev) < tol:
            return angle, i, e_prev, True
    return angle, max_iter, e_prev, False


def align_paper(head_points: np.ndarray, body_loop: np.ndarray, target: PaperTarget, *,
                weighting: str = "gaussian", max_iter: int = 400, tol_deg: float = 1e-4,
                rounds: int = 8) -> Similarity:
    """Kuruppu et al.'s iterative alignment (see the module docstring); no scale.

    Yaw and roll are searched together until the symmetry line is planar, then
    pitch until the brow-level line sits at its learned height; the pair of
    stages repeats (at most ``rounds`` times) while they still move each other.

    Args:
        head_points: ``(V, 3)`` the head as placed (any pose).
        body_loop: ``(m, 3)`` the body's neck-loop points (the body is upright,
            symmetric about x = 0).
        target: from :func:`paper_target` on the head model.
        weighting: ``"gaussian"`` (exp(-((z - α)/σ)²) with σ the standard
            deviation: the behaving choice) or ``"printed"`` (exp(+((z - α)/σ)²)
            with σ the variance, as the paper's formula reads).
    """
    if weighting not in ("gaussian", "printed"):
        raise InputError(f"weighting {weighting!r}: valid: gaussian, printed")
    t0 = time.perf_counter()
    p = np.asarray(head_points, dtype=np.float64)
    pivot = p[target.neck_loop].mean(axis=0)
    mid = p[target.midline] - pivot
    line = p[target.pitch_line] - pivot
    loop_points = p[target.neck_loop] - pivot

    def rot(rx: float, ry: float, rz: float) -> np.ndarray:
        return Rotation.from_euler("xyz", [rx, ry, rz], degrees=True).as_matrix()

    def spread(q):  # |P_x - mean(P_x)| of the symmetry line
        return np.abs(q[:, 0] - q[:, 0].mean())

    # 1. yaw (E_y) and roll (E_z): make the symmetry line planar
    def e_y(rx, ry, rz):
        q = mid @ rot(rx, ry, rz).T
        return float((spread(q) * _weight(q[:, 2], weighting)).sum() / len(q))

    def e_z(rx, ry, rz):
        q = mid @ rot(rx, ry, rz).T
        return float((spread(q) * (1.0 - _weight(q[:, 2], weighting))).sum() / len(q))

    # 2. pitch (E_x): the brow-level line at its learned height d above the neck centre
    def e_x(rx, ry, rz):
        r = rot(rx, ry, rz)
        q, loop_q = line @ r.T, loop_points @ r.T
        w = _weight(q[:, 2], weighting)
        return float((np.abs(q[:, 1] - loop_q[:, 1].mean() - target.pitch_offset) * w).sum() / len(q))

    rx = ry = rz = 0.0
    iterations = 0
    converged = False
    ex = float("nan")
    for _ in range(rounds):
        moved = 0.0
        for _ in range(20):  # the y and z searches alternate until both settle
            dy, iy, _, cy = _search(lambda a, rx=rx, ry=ry, rz=rz: e_y(rx, ry + a, rz),
                                    step0=1.0, max_iter=max_iter, tol=tol_deg)
            ry += dy
            dz, iz, _, cz = _search(lambda a, rx=rx, ry=ry, rz=rz: e_z(rx, ry, rz + a),
                                    step0=1.0, max_iter=max_iter, tol=tol_deg)
            rz += dz
            iterations += iy + iz
            moved += abs(dy) + abs(dz)
            if abs(dy) < tol_deg and abs(dz) < tol_deg:
                break
        dx, ix, ex, cx = _search(lambda a, rx=rx, ry=ry, rz=rz: e_x(rx + a, ry, rz),
                                 step0=1.0, max_iter=max_iter, tol=tol_deg)
        rx += dx
        iterations += ix
        moved += abs(dx)
        if moved < 10 * tol_deg:
            converged = cy and cz and cx
            break
    r = rot(rx, ry, rz)
    # 3. translate the neck bottom onto the body's neck top
    placed_loop = loop_points @ r.T + pivot
    t = np.asarray(body_loop, dtype=np.float64).mean(axis=0) - placed_loop.mean(axis=0)
    translation = pivot - r @ pivot + t
    return Similarity(r, translation, 1.0, iterations, converged, time.perf_counter() - t0,
                      {"weighting": weighting, "yaw_deg": ry, "roll_deg": rz, "pitch_deg": rx,
                       "pitch_error_m": ex})
