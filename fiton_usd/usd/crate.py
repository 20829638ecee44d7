"""A structural check of USD crate (``.usdc``) files before OpenUSD reads them.

OpenUSD's crate reader trusts the table of contents: a damaged one (a byte flipped or a
chunk duplicated in transfer) can make it spend many seconds on out-of-bounds reads before
it reports the file unreadable. :func:`check_crate_file` checks, in microseconds, that the
bootstrap header and every section of the table of contents lie inside the file.
Layout (``pxr/usd/sdf/crateFile.cpp``): an 88-byte bootstrap (``PXR-USDC``, 8 version bytes,
the table's offset as int64, reserved), then at that offset a uint64 section count and
per section a 16-byte name, an int64 start and an int64 size.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["CRATE_MAGIC", "check_crate_file"]

CRATE_MAGIC = b"PXR-USDC"
_BOOTSTRAP_BYTES = 88
_SECTION_BYTES = 32
#: More sections than any crate version writes (six: TOKENS, STRINGS, FIELDS, FIELDSETS, PATHS, SPECS).
_MAX_SECTIONS = 64


def check_crate_file(path: str | Path) -> None:
    """Refuse a crate file whose table of contents points outside it; other files pass unchecked.

    Raises:
        InputError: ``path`` starts with ``PXR-USDC`` but its bootstrap or table of contents
            is truncated or points outside the file (the message names the file).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            boot = f.read(_BOOTSTRAP_BYTES)
            if not boot.startswith(CRATE_MAGIC):
                return
            size = path.stat().st_size
            problem = None
            if len(boot) < _BOOTSTRAP_BYTES:
                problem = "its header is truncated"
            else:
                (toc,) = struct.unpack_from("<q", boot, 16)
                if not _BOOTSTRAP_BYTES <= toc <= size - 8:
                    problem = f"its table of contents is at byte {toc}, outside the file"
                else:
                    f.seek(toc)
                    (count,) = struct.unpack("<Q", f.read(8))
                    if count > _MAX_SECTIONS or toc + 8 + count * _SECTION_BYTES > size:
                        problem = f"its table of contents lists {count} sections past the end of the file"
                    else:
                        for _ in range(count):
                            name, start, length = struct.unpack("<16sqq", f.read(_SECTION_BYTES))
                            if start < _BOOTSTRAP_BYTES or length < 0 or start + length > size:
                                label = name.split(b"\0")[0].decode("ascii", "replace")
                                problem = (f"its section {label!r} (bytes {start}..{start + length}) lies outside "
                                           f"the file ({size} bytes)")
                                break
    except OSError as exc:
        raise InputError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from exc
    if problem:
        raise InputError(f"{str(path)!r}: damaged USD crate file: {problem}; copy or export it again")
