"""Procedural animation clips: rest, A-pose, T-pose and an arms-raise test motion.

Poses are built from the skeleton's rest joints, so they fit any body shape:
each arm chain is turned so that the upper arm and forearm point along a target
direction (straight arms), with the minimal rotation from their rest direction.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["arm_pose", "standard_clips", "head_clips", "rotation_between"]

#: Frames of the arms-raise test motion (2 s at 24 fps).
ARMS_RAISE_FRAMES = 48
#: Arm elevations above the horizontal, degrees: A-pose, T-pose, top of the raise.
A_POSE_DEG, T_POSE_DEG, RAISED_DEG = -45.0, 0.0, 60.0

#: Upper arm, forearm and hand joints per side, for the layouts we know.
_ARM_CHAINS = {
    "open-body": (("upperarm_l", "lowerarm_l", "hand_l", 1.0), ("upperarm_r", "lowerarm_r", "hand_r", -1.0)),
    "smpl": (("left_shoulder", "left_elbow", "left_wrist", 1.0),
             ("right_shoulder", "right_elbow", "right_wrist", -1.0)),
}


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimal rotation ``(3, 3)`` taking direction ``a`` onto direction ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        ortho = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(np.pi * ortho / np.linalg.norm(ortho)).as_matrix()
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c)).as_matrix()


def _chains(joint_names: Sequence[str]) -> tuple:
    names = set(joint_names)
    for chains in _ARM_CHAINS.values():
        if all(j in names for chain in chains for j in chain[:3]):
            return chains
    raise InputError(
        "cannot pose the arms: the skeleton has none of the known arm chains "
        f"({', '.join(c[0] for chains in _ARM_CHAINS.values() for c in chains)})"
    )


def arm_pose(joint_names: Sequence[str], rest_joints: np.ndarray, elevation_deg: float) -> np.ndarray:
    """``(J, 3)`` axis-angle pose with both arms straight at ``elevation_deg`` above horizontal.

    The arms point sideways (the character's left arm to +x) and are raised or
    lowered in the frontal plane; every other joint keeps its rest rotation.
    Parents of the shoulders are unrotated, so a world rotation is also local.
    """
    names = list(joint_names)
    pose = np.zeros((len(names), 3))
    e = np.radians(elevation_deg)
    for upper, lower, hand, side in _chains(names):
        u, lo, h = (rest_joints[names.index(n)] for n in (upper, lower, hand))
        target = np.array([side * np.cos(e), np.sin(e), 0.0])
        r_upper = rotation_between(lo - u, target)
        # the forearm, carried by the upper arm, is then straightened onto the same line
        r_align = rotation_between(r_upper @ (h - lo), target)
        r_lower_local = r_upper.T @ r_align @ r_upper
        pose[names.index(upper)] = Rotation.from_matrix(r_upper).as_rotvec()
        pose[names.index(lower)] = Rotation.from_matrix(r_lower_local).as_rotvec()
    return pose


def standard_clips(joint_names: Sequence[str], parents: np.ndarray, rest_joints: np.ndarray) -> dict:
    """The clips every avatar carries: ``rest``, ``apose``, ``tpose`` and ``arms_raise``.

    ``arms_raise`` lifts the arms from the A-pose to 60° above the horizontal and
    back over 48 frames (time codes 1–48) with an ease-in-out curve.
    """
    from ._avatar import Clip

    j = len(joint_names)
    still = np.zeros((1, 3))
    clips = {
        "rest": Clip("rest", np.array([1.0]), np.zeros((1, j, 3)), still),
        "apose": Clip("apose", np.array([1.0]), arm_pose(joint_names, rest_joints, A_POSE_DEG)[None], still),
        "tpose": Clip("tpose", np.array([1.0]), arm_pose(joint_names, rest_joints, T_POSE_DEG)[None], still),
    }
    times = np.arange(1, ARMS_RAISE_FRAMES + 1, dtype=np.float64)
    phase = np.sin(np.pi * (times - 1) / (ARMS_RAISE_FRAMES - 1)) ** 2  # 0 → 1 → 0, smooth
    frames = np.stack([
        arm_pose(joint_names, rest_joints, A_POSE_DEG + (RAISED_DEG - A_POSE_DEG) * p) for p in phase
    ])
    clips["arms_raise"] = Clip("arms_raise", times, frames, np.zeros((len(times), 3)))
    return clips


def head_clips(joint_names: Sequence[str], rest_joints: np.ndarray) -> dict:
    """Seam tests for a stitched head: ``head_turn`` (±45° yaw) and ``neck_bend`` (±45° pitch).

    Each runs 48 frames from the rest pose to one side, to the other and back;
    the motion is split between the neck and head joints as a person moves.
    """
    from ._avatar import Clip

    names = list(joint_names)
    if "head" not in names:
        return {}
    neck = names.index("neck_01") if "neck_01" in names else None
    head = names.index("head")
    times = np.arange(1, ARMS_RAISE_FRAMES + 1, dtype=np.float64)
    swing = np.radians(45.0) * np.sin(2 * np.pi * (times - 1) / (ARMS_RAISE_FRAMES - 1))
    out = {}
    for clip, axis in (("head_turn", 1), ("neck_bend", 0)):
        pose = np.zeros((len(times), len(names), 3))
        share = 0.5 if neck is not None else 1.0
        pose[:, head, axis] = share * swing
        if neck is not None:
            pose[:, neck, axis] = (1 - share) * swing
        out[clip] = Clip(clip, times, pose, np.zeros((len(times), 3)))
    return out
