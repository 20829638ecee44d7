"""The maths of every parametric model: shape blending, kinematics and linear blend skinning.

Pure functions over numpy arrays, in the manner of smplx's ``lbs()``. The
convention is SMPL's: joints are points, every joint frame is world-aligned in
the rest pose, and ``pose`` holds per-joint axis-angle rotations relative to
the parent (row 0 rotates the whole body about the root joint).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

log = logging.getLogger(__name__)

#: Blended-map entries per block of points in :func:`lbs` (2.4 MB of float32:
#: cache-sized; a single block for small batches, where slicing would cost more).
_SKIN_BLOCK_ENTRIES = 600_000

__all__ = [
    "rodrigues",
    "rigid_transforms",
    "lbs",
    "lbs_reference",
]


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of axis-angle vectors ``(..., 3)`` (radians)."""
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    # The small-angle guard keeps zero rotations exact (axis is irrelevant there).
    safe = np.where(angle < 1e-12, 1.0, angle)
    axis = rotvec / safe
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(*rotvec.shape[:-1], 3, 3)
    s = np.sin(angle)[..., None]
    c = np.cos(angle)[..., None]
    eye = np.eye(3, dtype=rotvec.dtype)
    return eye + s * k + (1.0 - c) * (k @ k)


def rigid_transforms(rotations: np.ndarray, joints: np.ndarray, parents: np.ndarray):
    """Chain local rotations down the skeleton.

    Args:
        rotations: ``(B, J, 3, 3)`` local rotation of each joint.
        joints: ``(B, J, 3)`` rest joint positions.
        parents: ``(J,) int``, parent index, -1 for roots; parents precede children.

    Returns:
        ``posed_joints (B, J, 3)`` and ``skinning (B, J, 3, 4)``: the affine map
        taking a rest-pose point to its posed position if bound to joint ``j``
        (world transform times the inverse rest transform).
    """
    batch, num_joints = joints.shape[:2]
    rel = joints.copy()
    has_parent = parents >= 0
    rel[:, has_parent] -= joints[:, parents[has_parent]]
    world_r = np.empty_like(rotations)
    world_t = np.empty_like(joints)
    for j in range(num_joints):
        p = parents[j]
        if p < 0:
            world_r[:, j] = rotations[:, j]
            world_t[:, j] = rel[:, j]
        else:
            world_r[:, j] = world_r[:, p] @ rotations[:, j]
            world_t[:, j] = world_t[:, p] + np.einsum("bij,bj->bi", world_r[:, p], rel[:, j])
    # Remove the rest pose: x_posed = R_w (x - J_rest) + t_w
    offset = world_t - np.einsum("bjik,bjk->bji", world_r, joints)
    skinning = np.concatenate([world_r, offset[..., None]], axis=-1)
    return world_t, skinning


def lbs(
    shape: np.ndarray,
    pose: np.ndarray,
    *,
    basis: np.ndarray,
    joint_template: np.ndarray,
    joint_shapedirs: np.ndarray,
    parents: np.ndarray,
    skin_weights: sp.csr_matrix | np.ndarray,
    num_skinned: int,
    posedirs: np.ndarray | None = None,
    translation: np.ndarray | None = None,
):
    """Shape, pose and skin a batch of models.

    Args:
        shape: ``(B, K)`` coefficients of ``shapedirs`` (shape and expression
            stacked, as smplx stacks betas and expression).
        pose: ``(B, J, 3)`` axis-angle per joint, radians.
        basis: ``(P * 3, 1 + K)``: column 0 the rest points (mesh vertices,
            then helper points such as eyes and joint cubes), columns 1.. the
            offsets per coefficient, metres (one product then shapes the batch).
        joint_template: ``(J, 3)`` rest joints of the template (regressor @ template).
        joint_shapedirs: ``(K, J * 3)`` regressor applied to ``shapedirs``: joints
            are linear in the shaped points, so they are blended like them.
        parents: ``(J,) int``, parents precede children.
        skin_weights: ``(num_skinned, J)``, sparse or dense, rows sum to 1
            (dense is faster for large batches: the product then runs in BLAS).
        num_skinned: the first ``num_skinned`` points are skinned and returned.
        posedirs: ``(Vp * 3, 9 (J - 1))`` pose correctives of the first ``Vp``
            points (SMPL), or None.
        translation: ``(B, 3)`` added after skinning, or None.

    Returns:
        ``vertices (B, num_skinned, 3)`` and ``joints (B, J, 3)``, posed. The
        vertices are a transposed view of a point-major array.
    """
    batch = shape.shape[0]
    num_points = basis.shape[0] // 3
    # Points are kept point-major with the batch last, (P, 3, B): every step
    # below then reads contiguous memory, which is what makes batches fast.
    # 1. Shape blend shapes: the identity (and expression) of each body.
    coeffs = np.concatenate([np.ones((batch, 1), dtype=shape.dtype), shape], axis=1)
    shaped = (basis @ coeffs.T).reshape(num_points, 3, batch)
    # 2. Rest joints, linear in the shape (joint cubes move with every target).
    rest_joints = joint_template[None] + (shape @ joint_shapedirs).reshape(batch, -1, 3)
    # 3. Pose: rotations, pose correctives on the mesh, then the kinematic chain.
    rotations = rodrigues(pose)
    points = shaped[:num_skinned]
    if posedirs is not None:
        eye = np.eye(3, dtype=rotations.dtype)
        features = (rotations[:, 1:] - eye).reshape(batch, -1)
        num_posed = posedirs.shape[0] // 3
        points = points.copy()
        points[:num_posed] += (posedirs @ features.T).reshape(num_posed, 3, batch)
    posed_joints, skinning = rigid_transforms(rotations, rest_joints, parents)
    # 4. Blend the joints' affine maps per point (columns of the 3x4 maps, batch last)
    #    and apply them, x' = c0 x + c1 y + c2 z + c3, a block of points at a time so
    #    the blended maps stay in cache instead of filling a (V, 12, B) array.
    num_joints = skinning.shape[1]
    columns = skinning.transpose(1, 3, 2, 0).reshape(num_joints, 12 * batch)
    out = np.empty((num_skinned, 3, batch), dtype=points.dtype)
    rows = max(64, _SKIN_BLOCK_ENTRIES // (12 * batch))
    for start in range(0, num_skinned, rows):
        stop = min(start + rows, num_skinned)
        weights = skin_weights if rows >= num_skinned else skin_weights[start:stop]
        blended = np.asarray(weights @ columns).reshape(stop - start, 4, 3, batch)
        block = out[start:stop]
        np.copyto(block, blended[:, 3])
        for k in range(3):
            block += blended[:, k] * points[start:stop, k: k + 1]
    vertices = out.transpose(2, 0, 1)
    if translation is not None:
        vertices = vertices + translation[:, None]
        posed_joints = posed_joints + translation[:, None]
    return vertices, posed_joints


def lbs_reference(
    shape: np.ndarray,
    pose: np.ndarray,
    *,
    template: np.ndarray,
    shapedirs: np.ndarray,
    joint_regressor: np.ndarray,
    parents: np.ndarray,
    skin_weights: np.ndarray,
    posedirs: np.ndarray | None = None,
    translation: np.ndarray | None = None,
):
    """The same as :func:`lbs` for one model, written per vertex for reading and testing.

    Args as :func:`lbs` without batch axes (``shape (K,)``, ``pose (J, 3)``),
    dense ``joint_regressor (J, P)`` and ``skin_weights (V, J)``.
    """
    num_points = template.shape[0]
    shaped = template + (shape @ shapedirs).reshape(num_points, 3)
    joints = joint_regressor @ shaped
    rot = [rodrigues(pose[j]) for j in range(len(parents))]
    # world transform of each joint as 4x4 matrices, composed from the root down
    world = []
    for j, p in enumerate(parents):
        local = np.eye(4)
        local[:3, :3] = rot[j]
        local[:3, 3] = joints[j] - (joints[p] if p >= 0 else 0.0)
        world.append(local if p < 0 else world[p] @ local)
    num_vertices = skin_weights.shape[0]
    points = shaped[:num_vertices].copy()
    if posedirs is not None:
        feature = np.concatenate([(rot[j] - np.eye(3)).ravel() for j in range(1, len(parents))])
        points[: posedirs.shape[1] // 3] += (feature @ posedirs).reshape(-1, 3)
    out = np.zeros((num_vertices, 3))
    for v in range(num_vertices):
        acc = np.zeros((4, 4))
        for j in np.flatnonzero(skin_weights[v]):
            rest_inverse = np.eye(4)
            rest_inverse[:3, 3] = -joints[j]
            acc += skin_weights[v, j] * (world[j] @ rest_inverse)
        out[v] = (acc @ np.append(points[v], 1.0))[:3]
    posed_joints = np.array([w[:3, 3] for w in world])
    if translation is not None:
        out = out + translation
        posed_joints = posed_joints + translation
    return out, posed_joints
