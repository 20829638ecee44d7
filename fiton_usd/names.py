"""USD prim names without ``pxr``: the check and the repair the CLI and core code share.

A prim name (an asset's default prim, a look's root, a garment id) follows the
rule of ``Sdf.Path.IsValidIdentifier`` for ASCII text: a letter or ``_``, then
letters, digits and ``_``. (USD 24.03 and later also accept Unicode letters;
fiton-usd keeps to ASCII so its assets open in older USD builds and every tool.)
"""

from __future__ import annotations

import logging
import re

from .errors import InputError

log = logging.getLogger(__name__)

__all__ = ["is_prim_name", "prim_name_from", "check_prim_name"]

_PRIM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_INVALID = re.compile(r"[^A-Za-z0-9_]+")


def is_prim_name(text: str) -> bool:
    """True if ``text`` is a valid USD prim name (``[A-Za-z_][A-Za-z0-9_]*``)."""
    return isinstance(text, str) and _PRIM_NAME.fullmatch(text) is not None


def prim_name_from(text: str, *, fallback: str = "asset") -> str:
    """A valid prim name made from a folder or file name: ``2024_scan`` → ``_2024_scan``.

    Runs of other characters (spaces, ``-``, ``.``, non-ASCII letters) become one
    ``_``; a name that starts with a digit gets a leading ``_`` (every digit is
    kept); a name with nothing left is ``fallback``.
    """
    name = _INVALID.sub("_", str(text)).strip("_") if text else ""
    if not name:
        return fallback
    return f"_{name}" if name[0].isdigit() else name


def check_prim_name(text: str, *, what: str = "name", flag: str | None = "--name") -> str:
    """``text`` if it is a valid prim name.

    Raises:
        InputError: it is not; the message shows the valid name to give instead
            (``--name _2024_scan``).
    """
    if is_prim_name(text):
        return text
    hint = prim_name_from(text)
    raise InputError(
        f"{what} {text!r} is not a valid USD prim name: use letters, digits and _, not starting with a "
        f"digit; e.g. {f'{flag} ' if flag else ''}{hint}"
    )
