"""ARKit's usdz rules (``usdchecker --arkit``) as small named checks over a package.

The usd-core wheel ships neither ``usdchecker`` nor ``UsdUtils.ComplianceChecker``; its
``UsdValidation`` usdz validators check the zip layout (alignment, no compression, files that
stay inside the package, file extensions) but not what ARKit's viewers (Quick Look, RealityKit)
accept on top of that. These rules restate the ARKit checks of OpenUSD's compliance checker:
the layers, prim types, shaders, material bindings, texture formats, files and root layer an
ARKit package may hold. :func:`arkit_findings` runs them all and returns
:class:`~fiton_usd.usd.validate.Finding` s; ``RULES`` lists them (name, description).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pxr import Ar, Sdf, Usd, UsdGeom, UsdShade

from .validate import Finding

log = logging.getLogger(__name__)

__all__ = ["RULES", "arkit_findings", "ARKIT_PRIM_TYPES"]

#: Layer formats ARKit reads (core USD only).
_LAYER_FORMATS = ("usd", "usda", "usdc", "usdz")
#: Texture formats of consumer-level usdz.
_TEXTURE_FORMATS = ("png", "jpg", "jpeg")
#: Prim types ARKit's viewers draw or use: core USD without curves, NURBS, point instancers and lights.
ARKIT_PRIM_TYPES = ("", "Scope", "Xform", "Camera", "Shader", "Material", "Mesh", "Sphere", "Cube", "Cylinder",
                    "Cone", "Capsule", "GeomSubset", "Points", "SkelRoot", "Skeleton", "SkelAnimation",
                    "BlendShape", "SpatialAudio")
#: Shader ids ARKit's viewers implement (UsdPrimvarReader_* by prefix).
_SHADER_IDS = ("UsdPreviewSurface", "UsdUVTexture", "UsdTransform2d")


@dataclass(frozen=True)
class _Rule:
    name: str
    description: str
    check: Callable  # (stage, package path) -> list of (site, message)


def _layer_formats(stage: Usd.Stage, package: Path):
    for layer in stage.GetUsedLayers():
        fmt = layer.GetFileFormat().formatId
        if fmt not in _LAYER_FORMATS:
            yield layer.identifier, f"layer {layer.identifier!r} has the format {fmt!r}; ARKit reads " \
                                    f"{', '.join(_LAYER_FORMATS)}"


def _prim_types(stage: Usd.Stage, package: Path):
    for prim in stage.TraverseAll():
        if prim.GetTypeName() not in ARKIT_PRIM_TYPES:
            hint = " (bake hair curves into cards: fiton package --arkit does)" if prim.IsA(UsdGeom.Curves) else ""
            yield str(prim.GetPath()), f"<{prim.GetPath()}> has the type {prim.GetTypeName()!r}, which ARKit " \
                                       f"does not draw{hint}"


def _shaders(stage: Usd.Stage, package: Path):
    for prim in stage.TraverseAll():
        if not prim.IsA(UsdShade.Shader):
            continue
        shader = UsdShade.Shader(prim)
        source = shader.GetImplementationSource()
        if source != UsdShade.Tokens.id:
            yield str(prim.GetPath()), f"shader <{prim.GetPath()}> has the implementation source {source!r}, not 'id'"
        sid = shader.GetShaderId() or ""
        if sid not in _SHADER_IDS and not sid.startswith("UsdPrimvarReader"):
            yield str(prim.GetPath()), f"shader <{prim.GetPath()}> has the id {sid!r}; ARKit knows " \
                                       f"{', '.join(_SHADER_IDS)}, UsdPrimvarReader_*"
        for inp in shader.GetInputs():
            connections = inp.GetAttr().GetConnections()
            if not connections:
                continue
            if len(connections) > 1:
                yield str(inp.GetAttr().GetPath()), f"<{inp.GetAttr().GetPath()}> has {len(connections)} " \
                                                    "connections; one is allowed"
            target = stage.GetPrimAtPath(connections[0].GetPrimPath())
            if not target or not (target.IsA(UsdShade.Shader) or target.IsA(UsdShade.Material)):
                yield str(inp.GetAttr().GetPath()), f"<{inp.GetAttr().GetPath()}> connects to <{connections[0]}>, " \
                                                    "which is not a shader or material"


def _material_bindings(stage: Usd.Stage, package: Path):
    for prim in stage.TraverseAll():
        for rel in prim.GetRelationships():
            if not rel.GetName().startswith(UsdShade.Tokens.materialBinding):
                continue
            targets = rel.GetTargets()
            if not targets:
                continue
            material = stage.GetPrimAtPath(targets[-1] if len(targets) == 2 else targets[0])
            if not material or not material.IsA(UsdShade.Material):
                yield str(rel.GetPath()), f"<{rel.GetPath()}> binds <{targets[-1]}>, which is not a material"


def _texture_formats(stage: Usd.Stage, package: Path):
    for prim in stage.TraverseAll():
        if not prim.GetTypeName() or not UsdShade.ConnectableAPI(prim):
            continue
        for inp in UsdShade.ConnectableAPI(prim).GetInputs():
            if inp.GetTypeName() != Sdf.ValueTypeNames.Asset:
                continue
            asset = inp.Get(Usd.TimeCode.EarliestTime())
            ext = Ar.GetResolver().GetExtension(asset.path).lower() if asset and asset.path else ""
            if asset and asset.path and ext not in _TEXTURE_FORMATS:
                yield str(inp.GetAttr().GetPath()), f"<{inp.GetAttr().GetPath()}> reads @{asset.path}@; consumer " \
                                                    f"usdz textures are {', '.join(_TEXTURE_FORMATS)}"


def _package_files(stage: Usd.Stage, package: Path):
    zip_file = getattr(Sdf, "ZipFile", None) or Usd.ZipFile  # Sdf since usd-core 25.x
    zipped = zip_file.Open(str(package))
    names = list(zipped.GetFileNames()) if zipped else []
    allowed = _LAYER_FORMATS + _TEXTURE_FORMATS
    for name in names:
        ext = Ar.GetResolver().GetExtension(name).lower()
        if ext not in allowed:
            yield name, f"{name!r} in the package has the extension {ext!r}; ARKit packages hold " \
                        f"{', '.join(allowed)}"
    if names and not names[0].endswith(".usdc"):
        yield names[0], f"the package's first file {names[0]!r} is not a .usdc layer"


def _root_layer(stage: Usd.Stage, package: Path):
    on_disk = [layer for layer in stage.GetUsedLayers() if layer.realPath]
    if len(on_disk) > 1:
        yield str(package), f"the stage uses {len(on_disk)} layers; ARKit reads one usdc layer"
    if UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.y:
        yield str(package), f"the stage's upAxis is {UsdGeom.GetStageUpAxis(stage)!r}; ARKit expects 'Y'"


RULES = (
    _Rule("ARKitLayerFormats", "Every layer that composes the stage is a core USD file format.", _layer_formats),
    _Rule("ARKitPrimTypes", "Prims are of core types ARKit draws: no curves, NURBS, point instancers or lights.",
          _prim_types),
    _Rule("ARKitShaders", "Shaders are UsdPreviewSurface, UsdUVTexture, UsdTransform2d or UsdPrimvarReader_*, "
          "by id, each input connected to one shader or material.", _shaders),
    _Rule("ARKitMaterialBindings", "Every material binding targets a material.", _material_bindings),
    _Rule("ARKitTextureFormats", "Textures are PNG or JPEG.", _texture_formats),
    _Rule("ARKitPackageFiles", "The package holds layers and textures only, a .usdc layer first.", _package_files),
    _Rule("ARKitRootLayer", "The stage is one usdc layer with upAxis Y.", _root_layer),
)


def arkit_findings(package: str | Path) -> list[Finding]:
    """ARKit's rules (:data:`RULES`) over the usdz ``package``: one error :class:`Finding` per violation."""
    package = Path(package)
    stage = Usd.Stage.Open(str(package))
    findings = []
    for rule in RULES:
        for site, message in rule.check(stage, package):
            findings.append(Finding(rule.name, "error", site, message))
    log.info("ARKit rules over %s: %d findings", package, len(findings))
    return findings
