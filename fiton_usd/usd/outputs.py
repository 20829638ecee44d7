"""How the output policy tells fiton's own USD outputs: by the root layer's ``customLayerData``.

Every root layer fiton writes carries a ``fiton`` dictionary: an avatar's its
build record (``steps``), a look's ``step = "look"``, a garment asset's
``garment`` id. These recognisers read only that (the layer, not the stage),
so telling an output costs one layer read and composes nothing.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Iterator
from pathlib import Path

from pxr import Sdf, Tf

from .._atomic import OutputWriteError

log = logging.getLogger(__name__)

__all__ = ["layer_kind", "usdz_kind", "avatar_folder_kind", "usd_write_errors", "stage_dependencies"]

#: Extensions of USD layers fiton may have written.
_LAYER_SUFFIXES = (".usda", ".usdc", ".usd")


def _fiton_record(path: Path) -> dict | None:
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
    except Tf.ErrorException:
        return None
    if layer is None:
        return None
    record = dict(layer.customLayerData or {}).get("fiton")
    return dict(record) if record is not None and hasattr(record, "keys") else None


def layer_kind(path: str | Path) -> str | None:
    """The kind of fiton output the layer file ``path`` is: ``"look"``, ``"avatar"``, ``"garment"`` or None."""
    path = Path(path)
    if path.suffix.lower() not in _LAYER_SUFFIXES or not path.is_file():
        return None
    record = _fiton_record(path)
    if record is None:
        return None
    if record.get("step") == "look":
        return "look"
    if "steps" in record:
        return "avatar"
    if "garment" in record:
        return "garment"
    return None


def usdz_kind(path: str | Path) -> str | None:
    """``"usdz"`` when ``path`` is a package fiton wrote (its root layer carries fiton's record), else None."""
    path = Path(path)
    if path.suffix.lower() != ".usdz" or not path.is_file():
        return None
    return "usdz" if _fiton_record(path) is not None else None


def avatar_folder_kind(folder: str | Path) -> str | None:
    """``"avatar"`` when ``folder`` is an avatar asset (a root layer with fiton's build record), else None.

    Tells avatar folders written before folders carried fiton's marker file.
    """
    folder = Path(folder)
    for layer in sorted(folder.glob("*.usd*")):
        if layer_kind(layer) == "avatar":
            return "avatar"
    return None


#: The quoted commentary of the first error (line) of a ``Tf.ErrorException``'s text.
_TF_COMMENTARY = re.compile(r" : '(.*)'\W*$")


@contextlib.contextmanager
def usd_write_errors(path: str | Path) -> Iterator[None]:
    """Turn USD's write failures (a full disk, a read-only place) into :class:`OutputWriteError`.

    USD reports them as ``Tf.ErrorException`` with every C++ frame's text; this
    keeps the first message and names ``path`` and the fix (exit 1; 2 when the
    place cannot be written at all).
    """
    try:
        yield
    except Tf.ErrorException as exc:
        first = (str(exc).strip().splitlines() or [""])[0]
        found = _TF_COMMENTARY.search(first)
        reason = found.group(1) if found else first
        if "No space left" in reason or "quota" in reason.lower():
            fix, code = "free some space, or write elsewhere", 1
        elif "Permission denied" in reason or "Read-only" in reason:
            fix, code = "choose a folder you can write to", 2
        else:
            fix, code = "check the path and the space left", 1
        raise OutputWriteError(f"USD could not write {str(path)!r}: {reason}; {fix}. Nothing was written.",
                               code) from exc


def stage_dependencies(path: str | Path) -> tuple[list[Path], list[str]]:
    """The files the stage at ``path`` composes and uses, and the asset paths that do not resolve.

    Returns:
        ``(files, unresolved)``: every layer and asset (textures, patterns) as a real
        file path — a file inside a package as the package — and the references,
        sublayers or assets that point at nothing. An output that replaces one of
        ``files`` would damage the run's input.
    """
    from pxr import UsdUtils

    if hasattr(Tf, "DiagnosticTrap"):
        with Tf.DiagnosticTrap() as trap:  # what does not resolve is returned, not warned about
            layers, assets, unresolved = UsdUtils.ComputeAllDependencies(str(path))
            trap.Clear()
    else:
        layers, assets, unresolved = UsdUtils.ComputeAllDependencies(str(path))
    files = {Path(path).resolve()}
    for name in [layer.realPath for layer in layers if layer.realPath] + list(assets):
        files.add(Path(name.split("[", 1)[0]).resolve())  # "a.usdz[textures/skin.png]" is a.usdz
    return sorted(files), [str(u) for u in unresolved]
