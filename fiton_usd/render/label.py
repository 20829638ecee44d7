"""Text labels drawn into images with a built-in 5×7 bitmap font (no font file, nothing to download).

Contact sheets name each tile's outfit on a band beneath it (:func:`label_band`). The font
holds capital letters, digits and ``- _ + : . /``; lower case is drawn in
capitals and any other character as ``?``. Glyphs are scaled by whole pixels,
so the same text draws the same on every machine.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["text_mask", "label_band", "GLYPH_SIZE"]

#: ``(width, height)`` of a glyph in font pixels; each character advances one more column.
GLYPH_SIZE = (5, 7)

# each glyph: 7 rows of 5 columns, "1" inked, top row first (the classic 5x7 dot-matrix shapes)
_GLYPHS = {
    "A": "01110 10001 10001 11111 10001 10001 10001", "B": "11110 10001 10001 11110 10001 10001 11110",
    "C": "01110 10001 10000 10000 10000 10001 01110", "D": "11110 10001 10001 10001 10001 10001 11110",
    "E": "11111 10000 10000 11110 10000 10000 11111", "F": "11111 10000 10000 11110 10000 10000 10000",
    "G": "01110 10001 10000 10111 10001 10001 01111", "H": "10001 10001 10001 11111 10001 10001 10001",
    "I": "01110 00100 00100 00100 00100 00100 01110", "J": "00111 00010 00010 00010 00010 10010 01100",
    "K": "10001 10010 10100 11000 10100 10010 10001", "L": "10000 10000 10000 10000 10000 10000 11111",
    "M": "10001 11011 10101 10101 10001 10001 10001", "N": "10001 10001 11001 10101 10011 10001 10001",
    "O": "01110 10001 10001 10001 10001 10001 01110", "P": "11110 10001 10001 11110 10000 10000 10000",
    "Q": "01110 10001 10001 10001 10101 10010 01101", "R": "11110 10001 10001 11110 10100 10010 10001",
    "S": "01111 10000 10000 01110 00001 00001 11110", "T": "11111 00100 00100 00100 00100 00100 00100",
    "U": "10001 10001 10001 10001 10001 10001 01110", "V": "10001 10001 10001 10001 10001 01010 00100",
    "W": "10001 10001 10001 10101 10101 10101 01010", "X": "10001 10001 01010 00100 01010 10001 10001",
    "Y": "10001 10001 10001 01010 00100 00100 00100", "Z": "11111 00001 00010 00100 01000 10000 11111",
    "0": "01110 10001 10011 10101 11001 10001 01110", "1": "00100 01100 00100 00100 00100 00100 01110",
    "2": "01110 10001 00001 00010 00100 01000 11111", "3": "11111 00010 00100 00010 00001 10001 01110",
    "4": "00010 00110 01010 10010 11111 00010 00010", "5": "11111 10000 11110 00001 00001 10001 01110",
    "6": "00110 01000 10000 11110 10001 10001 01110", "7": "11111 00001 00010 00100 01000 01000 01000",
    "8": "01110 10001 10001 01110 10001 10001 01110", "9": "01110 10001 10001 01111 00001 00010 01100",
    "-": "00000 00000 00000 11111 00000 00000 00000", "_": "00000 00000 00000 00000 00000 00000 11111",
    "+": "00000 00100 00100 11111 00100 00100 00000", ":": "00000 01100 01100 00000 01100 01100 00000",
    ".": "00000 00000 00000 00000 00000 01100 01100", "/": "00000 00001 00010 00100 01000 10000 00000",
    " ": "00000 00000 00000 00000 00000 00000 00000", "?": "01110 10001 00001 00010 00100 00000 00100",
}
_BITMAPS = {c: np.array([[b == "1" for b in row] for row in rows.split()], dtype=bool) for c, rows in _GLYPHS.items()}


def text_mask(text: str, scale: int = 1) -> np.ndarray:
    """``(7·scale, 6·scale·len(text) − scale) bool``: the inked pixels of one line of ``text``."""
    gw, gh = GLYPH_SIZE
    if not text:
        return np.zeros((gh * scale, 0), dtype=bool)
    line = np.zeros((gh, (gw + 1) * len(text) - 1), dtype=bool)
    for i, char in enumerate(text.upper()):
        line[:, i * (gw + 1):i * (gw + 1) + gw] = _BITMAPS.get(char, _BITMAPS["?"])
    return np.kron(line, np.ones((scale, scale), dtype=bool)).astype(bool)


def _fit(text: str, columns: int) -> str:
    """``text`` shortened to ``columns`` characters (an ending ``.`` marks the cut)."""
    return text if len(text) <= columns else text[:max(columns - 1, 0)] + "."


def label_band(width: int, lines: list[str], *, scale: int | None = None, rows: int | None = None) -> np.ndarray:
    """``(h, width, 3) float32``: ``lines`` of text in white on a dark band, to go beneath an image.

    Args:
        width: the image's width, pixels.
        lines: one text per line, top first; each is cut to fit the width (an ending ``.`` marks the cut).
        scale: image pixels per font pixel (None: one per 256 pixels of width, at least 1).
        rows: lines of room in the band (None: ``len(lines)``), so bands of one sheet match.
    """
    scale = scale or max(1, round(width / 256))
    gw, gh = GLYPH_SIZE
    pad, step = 2 * scale, (gh + 2) * scale
    band = np.full((2 * pad + step * max(rows or len(lines), 1) - 2 * scale, width, 3), 0.08, dtype=np.float32)
    columns = max(1, (width - 2 * pad + scale) // ((gw + 1) * scale))
    for k, text in enumerate(lines[:rows]):
        ink = text_mask(_fit(text, columns), scale)[:, :width - pad]
        band[pad + k * step:pad + k * step + ink.shape[0], pad:pad + ink.shape[1]][ink] = 1.0
    return band
