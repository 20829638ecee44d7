"""Where each BODY_25 keypoint sits on a body model: a joint, plus a rest offset for surface points.

Joints map directly (shoulders, elbows, knees …); surface keypoints (nose,
eyes, ears, toes, heels) are vertices carried rigidly by one joint — their
offset from it is linear in the shape, like the joints themselves.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..capture.keypoints import BODY_25
from ..errors import InputError
from ..models import BodyModel

log = logging.getLogger(__name__)

__all__ = ["KeypointMap", "keypoint_map"]

#: BODY_25 keypoints that are joints of the open body (name → joint), or midpoints of two.
_OPEN_JOINTS = {
    "right_shoulder": "upperarm_r", "left_shoulder": "upperarm_l", "right_elbow": "lowerarm_r",
    "left_elbow": "lowerarm_l", "right_wrist": "hand_r", "left_wrist": "hand_l", "right_hip": "thigh_r",
    "left_hip": "thigh_l", "right_knee": "calf_r", "left_knee": "calf_l", "right_ankle": "foot_r",
    "left_ankle": "foot_l",
}
_SMPL_JOINTS = {
    "right_shoulder": "right_shoulder", "left_shoulder": "left_shoulder", "right_elbow": "right_elbow",
    "left_elbow": "left_elbow", "right_wrist": "right_wrist", "left_wrist": "left_wrist",
    "right_hip": "right_hip", "left_hip": "left_hip", "right_knee": "right_knee", "left_knee": "left_knee",
    "right_ankle": "right_ankle", "left_ankle": "left_ankle",
}


@dataclass(frozen=True)
class KeypointMap:
    """BODY_25 keypoints as ``carrier joint + offset`` on a model.

    Attributes:
        joint: ``(25,)`` the joint carrying each keypoint (-1: not modelled).
        vertex: ``(25,)`` the surface vertex of a surface keypoint (-1: the joint itself).
        mid: ``(25, 2)`` for midpoint keypoints the two joints averaged (else -1).
    """

    joint: np.ndarray
    vertex: np.ndarray
    mid: np.ndarray

    def rest_offsets(self, vertices: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """``(25, 3)`` offsets of each keypoint from its carrier joint in the rest pose."""
        off = np.zeros((25, 3))
        has = self.vertex >= 0
        off[has] = vertices[self.vertex[has]] - joints[self.joint[has]]
        both = self.mid[:, 0] >= 0
        off[both] = 0.5 * (joints[self.mid[both, 0]] + joints[self.mid[both, 1]]) - joints[self.joint[both]]
        return off


def keypoint_map(model: BodyModel) -> KeypointMap:
    """The BODY_25 correspondence of ``model`` (the open body or the SMPL family).

    Surface keypoints are found on the rest template: the nose tip is the
    frontmost midline vertex of the head, the eyes the centres of the eye meshes
    (or the brow-level front vertices), the ears the widest head vertices at eye
    height, toes the frontmost and heels the rearmost vertices of each foot.
    """
    names = list(model.joint_names)
    table = _OPEN_JOINTS if "upperarm_l" in names else _SMPL_JOINTS
    if not all(j in names for j in table.values()):
        raise InputError(f"model {model.name!r}: no BODY_25 correspondence for its skeleton ({names[:6]} …)")
    t = model.template.astype(np.float64)
    joints = model.joint_template
    joint = np.full(25, -1)
    vertex = np.full(25, -1)
    mid = np.full((25, 2), -1)
    for key, j in table.items():
        joint[BODY_25.index(key)] = names.index(j)
    head = names.index("head")
    neck_j = names.index("neck_01" if "neck_01" in names else "neck")
    ls, rs = names.index(table["left_shoulder"]), names.index(table["right_shoulder"])
    lh, rh = names.index(table["left_hip"]), names.index(table["right_hip"])
    # neck and mid-hip are midpoints (OpenPose's definition), carried by the neck and pelvis joints
    for key, (a, b), carrier in (("neck", (ls, rs), neck_j), ("mid_hip", (lh, rh), lh)):
        i = BODY_25.index(key)
        joint[i], mid[i] = carrier, (a, b)
    head_y = joints[head, 1]
    on_head = np.flatnonzero(t[:, 1] > head_y)
    midline = on_head[np.abs(t[on_head, 0]) < 0.01]
    vertex[BODY_25.index("nose")] = midline[np.argmax(t[midline, 2])]
    joint[BODY_25.index("nose")] = head
    eye_y = t[vertex[BODY_25.index("nose")], 1] + 0.035
    band = on_head[np.abs(t[on_head, 1] - eye_y) < 0.02]
    for side, sign in (("left", 1.0), ("right", -1.0)):
        ears = band[np.sign(t[band, 0]) == sign]
        vertex[BODY_25.index(f"{side}_ear")] = ears[np.argmax(np.abs(t[ears, 0]))]
        front = ears[(np.abs(t[ears, 0]) > 0.02) & (np.abs(t[ears, 0]) < 0.05)]
        vertex[BODY_25.index(f"{side}_eye")] = front[np.argmax(t[front, 2])] if len(front) else ears[0]
        for k in ("ear", "eye"):
            joint[BODY_25.index(f"{side}_{k}")] = head
        ankle = joints[names.index(table[f"{side}_ankle"])]
        foot = np.flatnonzero((t[:, 1] < ankle[1]) & (np.abs(t[:, 0] - ankle[0]) < 0.08))
        if len(foot):
            for key, pick in (("big_toe", np.argmax), ("heel", np.argmin), ("small_toe", None)):
                if pick is None:
                    continue
                vertex[BODY_25.index(f"{side}_{key}")] = foot[pick(t[foot, 2])]
                joint[BODY_25.index(f"{side}_{key}")] = names.index(table[f"{side}_ankle"])
    return KeypointMap(joint, vertex, mid)
