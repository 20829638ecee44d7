"""What a TD looks at in usdview, as data: prims, variants, skeletons, meshes, looks, clips, layers."""

from __future__ import annotations

import logging

from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdSkel

log = logging.getLogger(__name__)

__all__ = ["inspect_stage"]


def _plain(value):
    """USD dictionary values → JSON-friendly Python values."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    try:
        return [_plain(v) for v in value]
    except TypeError:
        return str(value)


def _prims(stage: Usd.Stage) -> list[dict]:
    rows = []
    for prim in stage.Traverse():
        row = {"path": str(prim.GetPath()), "type": str(prim.GetTypeName()),
               "depth": len(prim.GetPath().GetPrefixes()) - 1}
        kind = Usd.ModelAPI(prim).GetKind()
        if kind:
            row["kind"] = str(kind)
        schemas = list(prim.GetAppliedSchemas())
        if schemas:
            row["apiSchemas"] = schemas
        sets = prim.GetVariantSets()
        if sets.GetNames():
            row["variantSets"] = {n: {"selection": sets.GetVariantSelection(n),
                                      "variants": list(sets.GetVariantSet(n).GetVariantNames())}
                                  for n in sets.GetNames()}
        rows.append(row)
    return rows


def _skeletons(stage: Usd.Stage) -> list[dict]:
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Skeleton):
            continue
        skel = UsdSkel.Skeleton(prim)
        joints = list(skel.GetJointsAttr().Get() or [])
        source = UsdSkel.BindingAPI(prim).GetAnimationSourceRel()
        targets = source.GetTargets() if source else []
        out.append({"path": str(prim.GetPath()), "joints": len(joints),
                    "roots": [j for j in joints if "/" not in j],
                    "animationSource": str(targets[0]) if targets else None})
    return out


def _meshes(stage: Usd.Stage) -> list[dict]:
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        points = mesh.GetPointsAttr().Get() or []
        counts = mesh.GetFaceVertexCountsAttr().Get() or []
        row = {"path": str(prim.GetPath()), "points": len(points), "faces": len(counts)}
        binding = UsdSkel.BindingAPI(prim)
        indices = binding.GetJointIndicesPrimvar()
        if prim.HasAPI(UsdSkel.BindingAPI) and indices and indices.HasAuthoredValue():
            row["skinning"] = {"elementSize": indices.GetElementSize(),
                               "interpolation": str(indices.GetInterpolation())}
            shapes = binding.GetBlendShapesAttr().Get() if binding.GetBlendShapesAttr() else None
            if shapes:
                row["blendShapes"] = len(shapes)
        material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        if material:
            row["material"] = str(material.GetPath())
        out.append(row)
    return out


def _materials(stage: Usd.Stage) -> list[dict]:
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdShade.Material):
            continue
        textures = []
        for child in Usd.PrimRange(prim):
            shader = UsdShade.Shader(child)
            if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
                file_input = shader.GetInput("file")
                asset = file_input.Get() if file_input else None
                if isinstance(asset, Sdf.AssetPath):
                    textures.append({"shader": str(child.GetPath()), "file": asset.path,
                                     "resolved": asset.resolvedPath or None})
        surface = UsdShade.Material(prim).ComputeSurfaceSource()[0]
        out.append({"path": str(prim.GetPath()),
                    "surface": str(surface.GetIdAttr().Get()) if surface else None,
                    "textures": textures})
    return out


def _clips(stage: Usd.Stage) -> list[dict]:
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Animation):
            continue
        anim = UsdSkel.Animation(prim)
        times = sorted(set(anim.GetRotationsAttr().GetTimeSamples()) | set(anim.GetTranslationsAttr().GetTimeSamples()))
        out.append({"path": str(prim.GetPath()), "joints": len(anim.GetJointsAttr().Get() or []),
                    "frames": len(times) or 1, "timeRange": [times[0], times[-1]] if times else None})
    return out


def _history(stage: Usd.Stage) -> list[dict]:
    rows = []
    for layer in stage.GetLayerStack(includeSessionLayers=False):
        data = _plain(dict(layer.customLayerData)).get("fiton", {}) if layer.customLayerData else {}
        rows.append({"layer": layer.identifier, "step": data.get("step", "root" if layer == stage.GetRootLayer()
                                                                       else None),
                     "figures": data.get("figures", {}), "muted": stage.IsLayerMuted(layer.identifier)})
    return rows


def inspect_stage(stage: Usd.Stage, *, history: bool = False) -> dict:
    """A summary of ``stage`` (see the module docstring); ``history`` adds the build layers."""
    root = stage.GetDefaultPrim()
    out = {
        "stage": stage.GetRootLayer().identifier,
        "defaultPrim": str(root.GetPath()) if root else None,
        "upAxis": str(UsdGeom.GetStageUpAxis(stage)),
        "metersPerUnit": UsdGeom.GetStageMetersPerUnit(stage),
        "timeRange": ([stage.GetStartTimeCode(), stage.GetEndTimeCode()]
                      if stage.HasAuthoredTimeCodeRange() else None),
        "timeCodesPerSecond": stage.GetTimeCodesPerSecond(),
        "prims": _prims(stage),
        "skeletons": _skeletons(stage),
        "meshes": _meshes(stage),
        "materials": _materials(stage),
        "clips": _clips(stage),
    }
    if root and root.HasAPI("FitOnAvatarAPI"):
        out["avatar"] = {a.GetName().split(":")[-1]: _plain(a.Get())
                         for a in root.GetAttributes() if a.GetName().startswith("fiton:avatar:")}
    if history:
        out["history"] = _history(stage)
    return out
