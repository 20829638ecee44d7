"""Image files through OpenImageIO: 8/16-bit and float, sRGB and linear, written atomically.

Arrays are ``(H, W, C) float32`` in [0, 1] (row 0 at the top). PNG/JPEG/TIFF
hold sRGB-encoded values; EXR holds linear light.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ._atomic import OutputWriteError, atomic_path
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
        _check_written(tmp, path, (h, w, c))


#: Largest image side read, pixels. The largest camera frames are ~15,000 px on the long side
#: (a 150-Mpixel medium format back); a header declaring more is damaged or hostile.
MAX_IMAGE_SIDE = 30_000
#: Largest pixel count read (100 Mpixel: 1.2 GB as float RGB), checked before decoding, so a
#: small file declaring a huge image (a "decompression bomb") is refused without allocating it.
MAX_IMAGE_PIXELS = 100_000_000
#: Most channels read: RGBA and a few extra TIFF / EXR channels.
MAX_IMAGE_CHANNELS = 16


def _check_spec(spec, path: Path, what: str) -> None:
    """Refuse, before decoding, an image whose header declares an unusable or huge size."""
    w, h, c, d = spec.width, spec.height, spec.nchannels, spec.depth
    if w <= 0 or h <= 0 or c <= 0:
        raise InputError(f"{what} {str(path)!r} declares a {w}x{h} px image with {c} channel(s); "
                         "the file is damaged: export it again")
    if max(w, h) > MAX_IMAGE_SIDE or w * h > MAX_IMAGE_PIXELS:
        raise InputError(f"{what} {str(path)!r} declares {w}x{h} px; fiton reads images up to "
                         f"{MAX_IMAGE_SIDE} px a side and {MAX_IMAGE_PIXELS // 10**6} Mpixel: scale it down "
                         "(a person needs about 1000 px of height), or the file is damaged")
    if c > MAX_IMAGE_CHANNELS:
        raise InputError(f"{what} {str(path)!r} has {c} channels (at most {MAX_IMAGE_CHANNELS} are read); "
                         "save it as RGB or RGBA")
    if d != 1:
        raise InputError(f"{what} {str(path)!r} is a volume image ({d} slices); give a 2-D image")


def _error_text(geterror) -> str:
    """OpenImageIO's last error message; it can quote bytes of a damaged file that are not UTF-8."""
    try:
        return geterror().strip()
    except UnicodeDecodeError:
        return "its error message quotes bytes that are not text"


def read_pixels(path: str | Path, what: str = "image"):
    """Decode ``path`` as ``(H, W, C) float32`` with its OpenImageIO ``ImageSpec``.

    The header is checked before any pixel is decoded (:data:`MAX_IMAGE_SIDE`,
    :data:`MAX_IMAGE_PIXELS`, :data:`MAX_IMAGE_CHANNELS`).

    Args:
        path: the file.
        what: what the file is, for messages (``"photo"``, ``"mask"``).

    Returns:
        ``(pixels (H, W, C) float32, spec)``; values as :func:`read_image` describes.

    Raises:
        InputError: the file is missing, empty, not an image, of a refused size, truncated or
            damaged (the message names the file).
    """
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {str(path)!r} does not exist")
    if path.stat().st_size == 0:
        raise InputError(f"{what} {str(path)!r} is an empty file")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"{what} {str(path)!r} is not an image OpenImageIO can read "
                         f"({_error_text(oiio.geterror)})")
    try:
        spec = inp.spec()
        _check_spec(spec, path, what)
        data = inp.read_image(format=oiio.FLOAT)
        error = _error_text(inp.geterror)
    finally:
        inp.close()
    shape = (spec.height, spec.width, spec.nchannels)
    if data is None or error or np.size(data) != shape[0] * shape[1] * shape[2]:
        raise InputError(f"{what} {str(path)!r} is truncated or damaged ({error or 'no pixels'}); "
                         "export it again")
    return np.asarray(data, dtype=np.float32).reshape(shape), spec


def _check_written(tmp: Path, path: Path, shape: tuple[int, int, int]) -> None:
    """Read the written file back: OpenImageIO reports success when a full disk cut the file short.

    Raises:
        OutputWriteError: the file does not read back as the image written (exit 1).
    """
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(tmp))
    pixels = None
    if inp is not None:
        try:
            pixels = inp.read_image()
        finally:
            inp.close()
    if pixels is None or np.asarray(pixels).shape[:2] != shape[:2]:
        oiio.geterror()
        raise OutputWriteError(f"cannot write image {str(path)!r}: the file came out short ({tmp.stat().st_size} "
                               "bytes); is the disk full? Free some space, or write elsewhere. Nothing was written.")


def read_image(path: str | Path) -> np.ndarray:
    """Read an image as ``(H, W, C) float32`` in [0, 1] (integer formats) or linear floats.

    Raises:
        InputError: the file is missing, not an image OpenImageIO can read, declares a
            refused size (see :func:`read_pixels`), or is truncated.
    """
    return read_pixels(path, "image")[0]
