"""Reading photos: any OpenImageIO format, upright (EXIF orientation), as sRGB floats.

JPEG, PNG, TIFF and EXR; 8-, 16-bit and float; grey, RGB and RGBA (alpha is
composited over white, as a viewer shows it). Linear EXRs are encoded to sRGB.
The camera's focal length, and the subject (focus) distance, are taken from EXIF
where the file has them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..imageio import linear_to_srgb, read_pixels

log = logging.getLogger(__name__)

__all__ = ["Photo", "read_photo", "orient", "MIN_SIDE"]

#: Photos smaller than this on their short side cannot hold a person we can fit.
MIN_SIDE = 64
#: EXIF subject distances outside this range (metres) say nothing about where a person stands.
SUBJECT_DISTANCE_RANGE_M = (0.5, 30.0)


@dataclass(frozen=True)
class Photo:
    """An upright photo.

    Attributes:
        pixels: ``(H, W, 3) float32`` sRGB in [0, 1], row 0 at the top.
        path: where it came from.
        focal_35mm: the 35 mm-equivalent focal length from EXIF, or None.
        focal_px: the focal length in pixels when EXIF gives enough to know it, or None.
        subject_distance_m: EXIF ``SubjectDistance`` (the focus distance, metres) where the
            camera recorded one within :data:`SUBJECT_DISTANCE_RANGE_M`, else None.
    """

    pixels: np.ndarray
    path: str
    focal_35mm: float | None = None
    focal_px: float | None = None
    subject_distance_m: float | None = None

    @property
    def height(self) -> int:
        return self.pixels.shape[0]

    @property
    def width(self) -> int:
        return self.pixels.shape[1]


def orient(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """Apply EXIF ``orientation`` (1–8) so the image is upright."""
    ops = {
        1: lambda a: a,
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: np.swapaxes(a, 0, 1),
        6: lambda a: np.swapaxes(a, 0, 1)[:, ::-1],
        7: lambda a: np.swapaxes(a, 0, 1)[::-1, ::-1],
        8: lambda a: np.swapaxes(a, 0, 1)[::-1],
    }
    return np.ascontiguousarray(ops.get(int(orientation), ops[1])(pixels))


def read_photo(path: str | Path) -> Photo:
    """Read ``path`` as an upright sRGB :class:`Photo`.

    Raises:
        InputError: the file is missing, empty, truncated, not an image, too small, or
            declares a huge size (checked before decoding; the message names the file).
    """
    import OpenImageIO as oiio

    path = Path(path)
    pixels, spec = read_pixels(path, "photo")
    linear = spec.format.basetype in (oiio.FLOAT, oiio.HALF) and path.suffix.lower() == ".exr"
    if spec.nchannels in (1, 2):  # grey (+ alpha)
        grey = pixels[..., :1]
        pixels = np.concatenate([grey, grey, grey] + ([pixels[..., 1:2]] if spec.nchannels == 2 else []), -1)
    if pixels.shape[2] >= 4:
        alpha = np.clip(pixels[..., 3:4], 0, 1)
        rgb = pixels[..., :3]
        pixels = rgb * alpha + (1.0 - alpha)  # over white (in the file's own encoding)
    pixels = pixels[..., :3]
    if linear:
        pixels = linear_to_srgb(pixels)
    if not np.isfinite(pixels).all():  # a float TIFF / EXR can hold NaN or inf
        log.warning("%s: %d non-finite pixel values read as black (NaN, -inf) or white (+inf)", path,
                    int((~np.isfinite(pixels)).sum()))
        pixels = np.nan_to_num(pixels, nan=0.0, posinf=1.0, neginf=0.0)
    pixels = orient(np.clip(pixels, 0.0, 1.0), spec.get_int_attribute("Orientation", 1))
    if min(pixels.shape[:2]) < MIN_SIDE:
        raise InputError(f"photo {str(path)!r} is {pixels.shape[1]}x{pixels.shape[0]} px; "
                         f"give at least {MIN_SIDE} px on the short side")
    focal_35 = spec.get_float_attribute("Exif:FocalLengthIn35mmFilm", 0.0) or None
    focal_px = None
    if focal_35:
        # 35 mm equivalent: 36 mm across the long side of the (upright) image
        focal_px = float(focal_35) / 36.0 * max(pixels.shape[:2])
    distance = float(spec.get_float_attribute("Exif:SubjectDistance", 0.0))
    # 0 is "unknown" and 0xFFFFFFFF (or any huge value) "infinity" in EXIF; neither places a person
    distance_m = distance if SUBJECT_DISTANCE_RANGE_M[0] <= distance <= SUBJECT_DISTANCE_RANGE_M[1] else None
    return Photo(pixels.astype(np.float32), str(path), float(focal_35) if focal_35 else None, focal_px, distance_m)
