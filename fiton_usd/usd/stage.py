"""Opening stages for reading: variant, clip and mute selections in the session layer; assets through Ar.

A stage is read the same whatever its file type (``.usda``, ``.usdc``, ``.usdz``):
:func:`prepare_stage` opens it and selects what a command asks for without
editing the asset, and :func:`read_asset` reads a file the stage points at
(a texture) through USD's asset resolver, so a file inside a usdz package
(``Ada.usdz[textures/skin.png]``) reads like one on disk.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

from pxr import Ar, Usd

from ..errors import InputError
from .validate import open_stage

log = logging.getLogger(__name__)

__all__ = ["prepare_stage", "read_asset", "in_package"]


def prepare_stage(path: str | Path, *, clip: str | None = None, variants: Mapping[str, str] | None = None,
                  mute: tuple[str, ...] = ()) -> Usd.Stage:
    """Open ``path``, mute the build steps ``mute``, select ``clip`` and ``variants`` (session layer).

    ``mute`` takes step names (``stitch``, ``materials``, …) or layer paths.

    Raises:
        InputError: the stage does not open, or a variant set, variant or clip
            does not exist (the message lists the valid names).
    """
    stage = open_stage(path)
    if mute:
        layers = {_step_name(layer): layer for layer in stage.GetLayerStack(includeSessionLayers=False)}
        for step in mute:
            layer = layers.get(step) or next((v for v in layers.values() if v.realPath == str(Path(step).resolve())),
                                             None)
            if layer is None or layer == stage.GetRootLayer():
                raise InputError(f"--mute {step!r}: no such build layer; layers: "
                                 f"{', '.join(k for k in layers if layers[k] != stage.GetRootLayer())}")
            stage.MuteLayer(layer.identifier)
            if layer in stage.GetLayerStack(includeSessionLayers=False):
                # usd-core 26.11 records the mute of a sublayer inside a usdz but composes the layer anyway
                raise InputError(f"--mute {step!r}: USD cannot mute a layer inside a package "
                                 f"({layer.identifier}); mute it in the unpacked stage (the .usda)")
    root = stage.GetDefaultPrim()
    if not root:
        raise InputError(f"{path}: the stage has no defaultPrim; set it to the asset's root prim")
    selections = dict(variants or {})
    if clip is not None:
        selections["clip"] = clip
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        sets = root.GetVariantSets()
        for name, value in selections.items():
            if not sets.HasVariantSet(name):
                label = "clip" if name == "clip" else f"variant set {name!r}"
                raise InputError(f"<{root.GetPath()}> has no {label}; variant sets: "
                                 f"{', '.join(sets.GetNames()) or 'none'}")
            vset = sets.GetVariantSet(name)
            if value not in vset.GetVariantNames():
                label = f"clip {value!r}" if name == "clip" else f"variant {name}={value!r}"
                raise InputError(f"<{root.GetPath()}>: no {label}; valid: "
                                 f"{', '.join(vset.GetVariantNames()) or 'none'}")
            vset.SetVariantSelection(value)
    return stage


def _step_name(layer) -> str:
    """The build step a layer holds, by its file name: ``materials`` for ``materials.usda``, in a usdz too."""
    path = layer.realPath or layer.identifier
    while Ar.IsPackageRelativePath(path):  # Ada.usdz[materials.usda] (packages nest)
        path = Ar.SplitPackageRelativePathInner(path)[1]
    return Path(path).stem


def in_package(resolved_path: str) -> bool:
    """Whether ``resolved_path`` names a file inside a package (``Ada.usdz[textures/skin.png]``)."""
    return Ar.IsPackageRelativePath(str(resolved_path))


def read_asset(resolved_path: str) -> bytes:
    """The bytes of the asset at ``resolved_path`` (a file on disk or inside a usdz), read through Ar.

    Raises:
        InputError: the resolver cannot open the asset.
    """
    resolver = Ar.GetResolver()
    asset = resolver.OpenAsset(Ar.ResolvedPath(str(resolved_path)))
    if asset is None:
        raise InputError(f"cannot read asset {str(resolved_path)!r}: USD's resolver does not open it "
                         "(run `fiton validate` on the stage)")
    return bytes(asset.GetBuffer())
