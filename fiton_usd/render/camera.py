"""Pinhole cameras: framing a bounding box, orbiting it, and projecting points.

A camera is a camera-to-world matrix in Mitsuba's convention (looks along its
+z, +y up, +x to the image's left) plus a horizontal field of view and an image
size. :meth:`Camera.opencv` gives the same camera in OpenCV's convention
(``K``, ``R``, ``t``; x right, y down, z forward), so anyone can reproject.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["Camera", "look_at", "frame_bounds"]


def look_at(origin, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Camera-to-world ``(4, 4)`` matrix, as Mitsuba's ``look_at`` builds it."""
    origin, target, up = (np.asarray(v, dtype=np.float64) for v in (origin, target, up))
    z = target - origin
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:
        raise InputError("camera up vector is parallel to the view direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, origin
    return m


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: ``to_world (4, 4)``, horizontal ``fov_deg``, ``width``×``height`` pixels."""

    to_world: np.ndarray
    fov_deg: float
    width: int
    height: int

    @property
    def focal_px(self) -> float:
        return 0.5 * self.width / np.tan(np.radians(self.fov_deg) / 2)

    def opencv(self) -> dict:
        """OpenCV intrinsics ``K (3, 3)`` and extrinsics ``R (3, 3)``, ``t (3,)`` (world → camera)."""
        world_to_cam = np.linalg.inv(self.to_world)
        flip = np.diag([-1.0, -1.0, 1.0])  # Mitsuba (x left, y up) → OpenCV (x right, y down)
        r = flip @ world_to_cam[:3, :3]
        t = flip @ world_to_cam[:3, 3]
        f = self.focal_px
        k = np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2], [0.0, 0.0, 1.0]])
        return {"K": k, "R": r, "t": t, "width": self.width, "height": self.height}

    @classmethod
    def from_opencv(cls, k, r, t, width: int, height: int) -> Camera:
        """The camera of OpenCV intrinsics ``K`` and extrinsics ``R``, ``t`` (world → camera).

        Only a centred principal point and square pixels are representable.
        """
        k, r, t = (np.asarray(a, dtype=np.float64) for a in (k, r, t))
        flip = np.diag([-1.0, -1.0, 1.0])
        world_to_cam = np.eye(4)
        world_to_cam[:3, :3] = flip @ r
        world_to_cam[:3, 3] = flip @ t
        fov = float(np.degrees(2 * np.arctan(0.5 * width / k[0, 0])))
        return cls(np.linalg.inv(world_to_cam), fov, int(width), int(height))

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(N, 2)`` (x right, y down, pixel centres at +0.5) of world points."""
        cv = self.opencv()
        cam = points @ cv["R"].T + cv["t"]
        uv = cam @ cv["K"].T
        return uv[:, :2] / uv[:, 2:3]

    def orbit(self, angle_rad: float, centre) -> Camera:
        """This camera turned by ``angle_rad`` about the vertical axis through ``centre``."""
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        rot = np.eye(4)
        rot[0, 0], rot[0, 2], rot[2, 0], rot[2, 2] = c, s, -s, c
        shift = np.eye(4)
        shift[:3, 3] = centre
        back = np.eye(4)
        back[:3, 3] = -np.asarray(centre)
        return Camera(shift @ rot @ back @ self.to_world, self.fov_deg, self.width, self.height)


def frame_bounds(lo, hi, *, width: int, height: int, fov_deg: float = 28.0, margin: float = 1.12,
                 elevation_deg: float = 8.0, azimuth_deg: float = 20.0) -> Camera:
    """A camera looking at the box ``lo..hi`` from the front (+z), the box filling the frame.

    The distance is chosen so the box's bounding sphere (times ``margin``) fits
    both the horizontal and the vertical field of view.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    fov_x = np.radians(fov_deg)
    fov_y = 2 * np.arctan(np.tan(fov_x / 2) * height / width)
    # fit the box's silhouette seen from the front: height against fov_y, width/depth against fov_x
    need_y = half[1] * margin / np.tan(fov_y / 2)
    need_x = max(half[0], half[2]) * margin / np.tan(fov_x / 2)
    dist = max(need_x, need_y) + max(half[0], half[2])
    el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
    direction = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    return Camera(look_at(centre + dist * direction, centre), fov_deg, width, height)
