"""Start positions of pattern panels around a body: anchor frames from the rest joints, and panel placement.

A panel's local frame has ``x`` to the right as seen from outside the body, ``y`` up the
panel and ``z`` its outward normal. :func:`place` maps panel point ``(x, y)`` cm to metres,
optionally rolls it onto a cylinder (or cone) around the local ``y`` axis, turns it by the
placement's Euler angles, moves it by its offset, and puts the result in the anchor's frame.
Anchor frames are right-handed; their ``z`` is the outward direction of a panel placed with
no rotation.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import InputError
from ._types import ClothMesh

log = logging.getLogger(__name__)

__all__ = ["ANCHORS", "anchor_frames", "place", "euler_xyz", "panel_to_local"]

#: Named body-part frames, each computed from the rest joints of the body.
ANCHORS = {
    "chest_front": "at spine_03; x to the body's left (+X), y up, z forward: a panel facing the viewer in front",
    "chest_back": "at spine_03; x to the body's right (-X), y up, z backward: a panel seen from behind",
    "hips_front": "at pelvis; x to the body's left, y up, z forward",
    "hips_back": "at pelvis; x to the body's right, y up, z backward",
    "upperarm_l": "at upperarm_l; x along the upper arm towards the elbow, z up (perpendicular to it), y = z × x",
    "upperarm_r": "at upperarm_r; x along the upper arm towards the elbow, z up (perpendicular to it), y = z × x",
    "lowerarm_l": "at lowerarm_l; x along the forearm towards hand_l, z up (perpendicular to it), y = z × x",
    "lowerarm_r": "at lowerarm_r; x along the forearm towards hand_r, z up (perpendicular to it), y = z × x",
    "leg_l": "at thigh_l; y up along the leg (from foot_l to thigh_l), z forward (perpendicular), x = y × z",
    "leg_r": "at thigh_r; y up along the leg (from foot_r to thigh_r), z forward (perpendicular), x = y × z",
}

# anchor -> (origin joint, kind, joint the axis points to)
_ANCHOR_JOINTS = {
    "chest_front": ("spine_03", "front", None), "chest_back": ("spine_03", "back", None),
    "hips_front": ("pelvis", "front", None), "hips_back": ("pelvis", "back", None),
    "upperarm_l": ("upperarm_l", "limb", "lowerarm_l"), "upperarm_r": ("upperarm_r", "limb", "lowerarm_r"),
    "lowerarm_l": ("lowerarm_l", "limb", "hand_l"), "lowerarm_r": ("lowerarm_r", "limb", "hand_r"),
    "leg_l": ("thigh_l", "leg", "foot_l"), "leg_r": ("thigh_r", "leg", "foot_r"),
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def anchor_frames(joint_names, joints: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The :data:`ANCHORS` of a body, from its rest joints.

    Args:
        joint_names: ``J`` joint names (the open-body / Unreal-style names).
        joints: ``(J, 3) float64`` metres, rest positions.

    Returns:
        name → ``(origin (3,) metres, rotation (3, 3))``, the rotation's columns being the
        anchor's x, y, z axes in world coordinates.

    Raises:
        InputError: a joint the anchors need is missing.
    """
    names = list(joint_names)
    joints = np.asarray(joints, dtype=np.float64)

    def joint(name: str) -> np.ndarray:
        if name not in names:
            raise InputError(f"the body has no joint {name!r} needed by the garment anchors; "
                             f"its joints are {names[:10]}...: use an open-body or SMPL-named skeleton")
        return joints[names.index(name)]

    up = np.array([0.0, 1.0, 0.0])
    frames = {}
    for anchor, (origin_joint, kind, target) in _ANCHOR_JOINTS.items():
        origin = joint(origin_joint)
        if kind == "front":
            rot = np.eye(3)
        elif kind == "back":
            rot = np.diag([-1.0, 1.0, -1.0])  # half a turn about y
        elif kind == "limb":
            x = _unit(joint(target) - origin)
            z = _unit(up - (up @ x) * x)
            rot = np.stack([x, np.cross(z, x), z], axis=1)
        else:  # leg
            y = _unit(origin - joint(target))
            fwd = np.array([0.0, 0.0, 1.0])
            z = _unit(fwd - (fwd @ y) * y)
            rot = np.stack([np.cross(y, z), y, z], axis=1)
        frames[anchor] = (origin.copy(), rot)
    return frames


def euler_xyz(degrees) -> np.ndarray:
    """``(3, 3)`` rotation of x, y, z Euler angles in degrees, applied in that order (``Rz @ Ry @ Rx``)."""
    ax, ay, az = np.radians(np.asarray(degrees, dtype=np.float64))
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def panel_to_local(xy_cm: np.ndarray, placement) -> np.ndarray:
    """``(N, 3) float64`` metres in the anchor frame of panel points ``xy_cm (N, 2)``.

    With a wrap radius ``R`` (cm) and taper ``k`` the panel is rolled onto the surface of
    radius ``r(y) = R + k·y`` around the axis ``x = 0, z = -R``, ``x`` becoming an arc length;
    then turned by ``placement.rotation_deg`` and moved by ``placement.offset_cm``.
    """
    x, y = xy_cm[:, 0], xy_cm[:, 1]
    if placement.wrap_radius_cm is None:
        local = np.stack([x, y, np.zeros_like(x)], axis=1)
    else:
        big = placement.wrap_radius_cm
        r = np.maximum(big + placement.wrap_taper * y, 1e-3)
        theta = x / r
        local = np.stack([r * np.sin(theta), y, r * np.cos(theta) - big], axis=1)
    local = local @ euler_xyz(placement.rotation_deg).T + np.asarray(placement.offset_cm)
    return local / 100.0


def place(cloth: ClothMesh, pattern, joint_names, joints: np.ndarray) -> ClothMesh:
    """Move each panel of a flat ``cloth`` (from :func:`~fiton_usd.garments.mesher.mesh_pattern`) around a body.

    Args:
        cloth: an unwelded mesh of ``pattern`` (each vertex in one panel).
        pattern: the :class:`~fiton_usd.garments.pattern.Pattern` it was meshed from.
        joint_names / joints: the body's rest joints, ``(J, 3) float64`` metres.

    Returns:
        A copy of ``cloth`` whose ``points`` are the placed positions, metres.

    Raises:
        InputError: the cloth's panels are not the pattern's.
    """
    if tuple(cloth.panel_names) != tuple(p.name for p in pattern.panels):
        raise InputError(f"the cloth's panels {list(cloth.panel_names)} are not the pattern's "
                         f"{[p.name for p in pattern.panels]}: mesh this pattern with mesh_pattern")
    frames = anchor_frames(joint_names, joints)
    # every vertex's panel and flat position (cm), read from the triangles (face-varying rest_xy)
    vertex_panel = np.full(len(cloth.points), -1, dtype=np.int64)
    vertex_xy = np.zeros((len(cloth.points), 2))
    vertex_panel[cloth.triangles.ravel()] = np.repeat(cloth.face_panel, 3)
    vertex_xy[cloth.triangles.ravel()] = cloth.rest_xy.reshape(-1, 2) * 100.0
    points = np.array(cloth.points, dtype=np.float64, copy=True)
    for k, panel in enumerate(pattern.panels):
        sel = vertex_panel == k
        origin, rot = frames[panel.placement.anchor]
        points[sel] = origin + panel_to_local(vertex_xy[sel], panel.placement) @ rot.T
    return ClothMesh(points=points, triangles=cloth.triangles.copy(), rest_xy=cloth.rest_xy.copy(),
                     face_panel=cloth.face_panel.copy(), panel_names=cloth.panel_names, seams=cloth.seams.copy(),
                     attachments={k: v.copy() for k, v in cloth.attachments.items()})
