"""Image files through OpenImageIO: 8/16-bit and float, sRGB and linear, written atomically.

Arrays are ``(H, W, C) float32`` in [0, 1] (row 0 at the top). PNG/JPEG/TIFF
hold sRGB-encoded values; EXR holds linear light.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ._atomic import atomic_path
from ._version import __version__
from .errors import FitonError, InputError, ShapeError

log = logging.getLogger(__name__)

__all__ = ["write_image", "image_kind", "read_image", "srgb_to_linear", "linear_to_srgb"]


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding."""
    x = np.asarray(x, dtype=np.float32)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 encoding (values clipped to [0, 1] first)."""
    x = np.clip(np.asarray(x, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1 / 2.4) - 0.055).astype(np.float32)


#: The ``Software`` tag of every image fiton writes: how the output policy tells its own images.
SOFTWARE_TAG = f"fiton-usd {__version__}"


def image_kind(path: str | Path) -> str | None:
    """``"image"`` when ``path`` is an image fiton wrote (by its ``Software`` tag), else None."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()  # clear it: not an image is an answer, not an error
        return None
    try:
        software = inp.spec().get_string_attribute("Software")
    finally:
        inp.close()
    return "image" if software.startswith("fiton-usd") else None


def write_image(path: str | Path, pixels: np.ndarray, *, bits: int = 8, **policy) -> None:
    """Write ``pixels (H, W, C)`` to ``path``; the format follows the extension.

    Integer formats store ``pixels`` quantised to ``bits`` (8 or 16); ``.exr``
    stores half floats as given. The file is tagged ``Software: fiton-usd``.
    ``policy`` (``force``, ``flag``, ...) checks the output policy of
    :mod:`fiton_usd._atomic` for a user-named file (kind ``"image"``); without
    it nothing is checked (a file inside a folder being written).
    """
    import OpenImageIO as oiio

    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4):
        raise ShapeError(f"image must have shape (H, W, C) with C in 1..4, got {pixels.shape}")
    path = Path(path)
    exr = path.suffix.lower() == ".exr"
    if exr:
        fmt, data = oiio.HALF, pixels
    elif bits == 16:
        fmt, data = oiio.UINT16, (np.clip(pixels, 0, 1) * 65535 + 0.5).astype(np.uint16)
    else:
        fmt, data = oiio.UINT8, (np.clip(pixels, 0, 1) * 255 + 0.5).astype(np.uint8)
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if c == 4:
        spec.alpha_channel = 3
    if not exr:
        spec.attribute("oiio:ColorSpace", "sRGB")
    spec.attribute("Software", SOFTWARE_TAG)
    if policy:
        policy = {"kind": "image", "recognise": image_kind, **policy}
    with atomic_path(path, **policy) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise FitonError(f"cannot write image {str(path)!r}: {oiio.geterror()}")
        ok = out.write_image(data)
        out.close()
        if not ok:
            raise FitonError(f"cannot write image {str(path)!r}: {oiio.geterror()}")


def read_image(path: str | Path) -> np.ndarray:
    """Read an image as ``(H, W, C) float32`` in [0, 1] (integer formats) or linear floats.

    Raises:
        InputError: the file is missing or not an image OpenImageIO can read.
    """
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputError(f"image {str(path)!r} does not exist")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"cannot read image {str(path)!r}: {oiio.geterror()}")
    try:
        data = inp.read_image(format=oiio.FLOAT)
    finally:
        inp.close()
    if data is None:
        raise InputError(f"cannot read image {str(path)!r}: {oiio.geterror()}")
    return np.asarray(data, dtype=np.float32)
