"""Face fit: head identity, expression and head pose from the face-mesh landmarks.

Each MediaPipe face landmark is a fixed surface point of the open head (a
triangle and barycentric coordinates, derived once by
``tools/derive_face_landmarks.py`` and committed). A landmark's 3-D position is
linear in the identity and expression coefficients; the head is carried by the
body fit's head joint (a rigid ``world = W (x − J) + T``), corrected by a small
rotation and shift, and seen by the body fit's camera. Levenberg–Marquardt with
analytic Jacobians; priors keep identity near the mean and expressions sparse
and within [0, 1].
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError
from ..models import HeadModel
from ..models._io import model_file
from ._solve import Damping, project

log = logging.getLogger(__name__)

__all__ = ["FaceFit", "fit_face", "landmark_correspondence"]

#: Identity coefficients fitted, and the prior weights (pixels per σ of identity, per unit of an
#: expression, per radian / metre of head correction).
FIT_IDENTITY = 16
IDENTITY_PRIOR_PX, EXPRESSION_PRIOR_PX, ROTATION_PRIOR_PX, SHIFT_PRIOR_PX_PER_M = 8.0, 20.0, 30.0, 400.0


@dataclass
class FaceFit:
    """Fitted head parameters.

    Attributes:
        identity: ``(num_identity,)``; expression: ``(num_expression,)`` in [0, 1];
        rotation: ``(3,)`` axis-angle correction of the head joint (local);
        shift: ``(3,)`` metres (world); residual_px: ``(L,)`` per landmark; seconds.
    """

    identity: np.ndarray
    expression: np.ndarray
    rotation: np.ndarray
    shift: np.ndarray
    residual_px: np.ndarray
    seconds: float


def landmark_correspondence(head: HeadModel):
    """``(triangle, bary, valid)`` of the 468 face landmarks on ``head`` (open-head only)."""
    if head.family != "open-head":
        raise InputError(f"the face fit needs a landmark correspondence; only open-head has one, not {head.name!r}")
    with np.load(model_file("open-head-landmarks.npz")) as z:
        return z["triangle"], z["bary"].astype(np.float64), z["valid"]


def fit_face(head: HeadModel, landmarks: np.ndarray, camera: dict, head_rotation: np.ndarray,
             head_position: np.ndarray, head_rest_joint: np.ndarray, *, iterations: int = 25) -> FaceFit:
    """Fit ``head`` to ``landmarks (≥468, 2+)`` (pixels) seen by ``camera`` (OpenCV K, R, t).

    Args:
        head_rotation / head_position: the head joint's world rotation ``(3, 3)``
            and position ``(3,)`` from the body fit (the avatar's world).
        head_rest_joint: ``(3,)`` the head joint's rest position the head model
            is expressed around (the body's, since identity zero is its head).
    """
    t0 = time.perf_counter()
    tri_ids, bary, valid = landmark_correspondence(head)
    tris = head.faces[tri_ids[valid]]
    w = bary[valid]
    marks = np.asarray(landmarks, dtype=np.float64)[: len(valid)][valid, :2]
    d = head.data
    k = min(FIT_IDENTITY, head.num_identity)
    e = head.num_expression
    # landmark rest positions and their derivatives: (L, 3) and (L, 3, k + e)
    corners = d.template[tris].astype(np.float64)
    base = np.einsum("lc,lcd->ld", w, corners)
    dirs = np.concatenate([d.shapedirs[:, :, :k], d.expression_dirs], axis=2).astype(np.float64)
    ddirs = np.einsum("lc,lcdp->ldp", w, dirs[tris])
    kk, rr, tt = (np.asarray(camera[key], dtype=np.float64) for key in ("K", "R", "t"))
    f, c = kk[0, 0], kk[:2, 2]
    coeff = np.zeros(k + e)
    rot = np.eye(3)
    shift = np.zeros(3)

    def forward(coeff, rot, shift, want_jac):
        x = base + ddirs @ coeff - head_rest_joint
        world_rot = head_rotation @ rot
        pw = x @ world_rot.T + head_position + shift
        pc = pw @ rr.T + tt
        if not want_jac:
            return project(pc, f, c)
        a = rr @ world_rot  # d camera point / d rest point
        j_coeff = np.einsum("jk,lkp->ljp", a, ddirs)
        # local head rotation increment: d pw = -W [q]x δ with q = rot x
        q = x @ rot.T
        skew = np.zeros((len(q), 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -q[:, 2], q[:, 1], -q[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = q[:, 2], -q[:, 1], q[:, 0]
        j_rot = np.einsum("jk,lkm->ljm", rr @ head_rotation, -skew)
        j_shift = np.broadcast_to(rr, (len(pc), 3, 3))
        return project(pc, f, c, np.concatenate([j_coeff, j_rot, j_shift], axis=2))

    def priors(coeff, rot, shift):
        over = np.concatenate([coeff[k:] - np.clip(coeff[k:], 0, 1)])  # expressions outside [0, 1]
        return np.concatenate([IDENTITY_PRIOR_PX * coeff[:k], EXPRESSION_PRIOR_PX * coeff[k:], 100.0 * over,
                               ROTATION_PRIOR_PX * Rotation.from_matrix(rot).as_rotvec(),
                               SHIFT_PRIOR_PX_PER_M * shift])

    def cost(coeff, rot, shift):
        uv, _ = forward(coeff, rot, shift, False)
        r = np.concatenate([(uv - marks).ravel(), priors(coeff, rot, shift)])
        return float(r @ r)

    damping, current = Damping(stall=1e-7), cost(coeff, rot, shift)
    n = k + e + 6
    for _ in range(iterations):
        uv, jac = forward(coeff, rot, shift, True)
        r = (uv - marks).ravel()
        jm = jac.reshape(-1, n)
        pj = np.zeros((k + e + e + 6, n))
        pj[:k, :k] = IDENTITY_PRIOR_PX * np.eye(k)
        pj[k: k + e, k: k + e] = EXPRESSION_PRIOR_PX * np.eye(e)
        outside = (coeff[k:] < 0) | (coeff[k:] > 1)
        pj[k + e: k + 2 * e, k: k + e] = 100.0 * np.diag(outside.astype(float))
        pj[k + 2 * e: k + 2 * e + 3, k + e: k + e + 3] = ROTATION_PRIOR_PX * np.eye(3)
        pj[k + 2 * e + 3:, k + e + 3:] = SHIFT_PRIOR_PX_PER_M * np.eye(3)
        r = np.concatenate([r, priors(coeff, rot, shift)])
        jm = np.vstack([jm, pj])
        delta = damping.solve(jm.T @ jm, jm.T @ r)
        c_new = coeff + delta[: k + e]
        r_new = Rotation.from_rotvec(delta[k + e: k + e + 3]).as_matrix() @ rot  # as the Jacobian assumes
        s_new = shift + delta[k + e + 3:]
        new = cost(c_new, r_new, s_new)
        if damping.judge(current, new):
            coeff, rot, shift, current = c_new, r_new, s_new, new
        if damping.done:
            break
    uv, _ = forward(coeff, rot, shift, False)
    identity = np.zeros(head.num_identity)
    identity[:k] = coeff[:k]
    return FaceFit(identity, np.clip(coeff[k:], 0, 1), Rotation.from_matrix(rot).as_rotvec(), shift,
                   np.linalg.norm(uv - marks, axis=1), time.perf_counter() - t0)
