"""Joint names of the official model layouts (SMPL, SMPL-H, SMPL-X, FLAME), in file order."""

from __future__ import annotations

__all__ = ["SMPL_JOINTS", "SMPLH_JOINTS", "SMPLX_JOINTS", "FLAME_JOINTS"]

_BODY = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def _hand(side: str) -> tuple[str, ...]:
    return tuple(f"{side}_{finger}{i}" for finger in _FINGERS for i in (1, 2, 3))


SMPL_JOINTS = _BODY + ("left_hand", "right_hand")
SMPLH_JOINTS = _BODY + _hand("left") + _hand("right")
SMPLX_JOINTS = _BODY + ("jaw", "left_eye_smplhf", "right_eye_smplhf") + _hand("left") + _hand("right")
FLAME_JOINTS = ("global", "neck", "jaw", "left_eye", "right_eye")
