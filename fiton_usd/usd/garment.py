"""Garment assets (``<id>.usda`` over ``<id>.data.usdc`` per catalogue garment) and the catalogue registry.

An asset is two layers: ``OUT/<id>.usda``, the root (readable text: stage metadata,
the prim with its kind and FitOnGarmentAPI values, the material), sublayers
``OUT/<id>.data.usdc``, a crate file with the heavy arrays (the ``Cloth`` mesh and
its subsets, the learned correction). Together they compose to::

    /<id>               Xform, kind component, FitOnGarmentAPI (id, name, category, slot,
                        layerOrder, size, sourcePattern, template, fabric JSON, regression JSON,
                        the surface fit's learned correction and its JSON record)
      Cloth             Mesh: the drape on the template body in its rest pose, triangles,
                        indexed face-varying primvars:st (pattern metres, 1 UV unit = 1 m; each
                        distinct value once), vertex normals, doubleSided; GeomSubsets of family
                        "panel" (one per pattern panel)
      Looks/Fabric      UsdPreviewSurface (diffuseColor = the garment's colour, or its texture
                        through UsdUVTexture, copied next to the asset)

Stage metadata: ``upAxis = "Y"``, ``metersPerUnit = 1``, ``defaultPrim = <id>``. The asset
carries no skinning: a look (:mod:`.look`) overrides ``Cloth`` with the points fitted to an
avatar and their skin influences (``skel:joints`` of its own).

The catalogue is a folder: ``CATALOG/<id>/<id>.usda`` (or ``CATALOG/<id>.usda``). It is the
repository's ``catalog/`` unless ``FITON_CATALOG`` or ``--catalog`` says otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
from pathlib import Path

import numpy as np
from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt

from .._atomic import OutputConflictError, atomic_path, atomic_write_text, check_collection_folder
from ..errors import InputError, RunFailedError
from ..garments._types import CATEGORIES, SLOTS, ClothMesh, DrapeCorrection, Fabric, Garment, GarmentInfo
from ._schemas import GARMENT_API
from .avatar import compact_indexed, vertex_normals, vt_dictionary
from .outputs import usd_write_errors

log = logging.getLogger(__name__)

__all__ = ["write_garment", "check_garment_output", "trained_data",
           "read_garment", "read_garment_info", "list_garments", "get_garment", "get_garments",
           "catalog_dir", "garment_asset_path", "garment_data_path", "CATALOG_ENV"]

#: Environment variable overriding the catalogue folder.
CATALOG_ENV = "FITON_CATALOG"
#: UsdPreviewSurface roughness of cloth: matte woven/knit fabric.
_FABRIC_ROUGHNESS = 0.8
_PANEL_FAMILY = "panel"
#: m (per unit β for the shape terms): the correction is stored rounded to a tenth of a millimetre;
#: shorter text, and far below the drapes' own noise (millimetres).
_CORRECTION_QUANTUM = 1e-4


# ------------------------------------------------------------------ JSON of numpy-holding records
def _to_json(value):
    """Plain data (numpy arrays included) → JSON-able values; arrays keep dtype and shape."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.ravel().tolist(), "dtype": str(value.dtype), "shape": list(value.shape)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_to_json(v) for v in value]
    return value


def _from_json(value):
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.asarray(value["__ndarray__"], dtype=value["dtype"]).reshape(value["shape"])
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


# --------------------------------------------------------------------------------- validation
def _check_garment(garment: Garment) -> None:
    info = garment.info
    if not info.id or Tf.MakeValidIdentifier(info.id) != info.id:
        raise InputError(f"garment id {info.id!r} is not a valid USD prim name; use letters, digits and _ "
                         f"(e.g. {Tf.MakeValidIdentifier(info.id or 'garment')!r})")
    if info.category not in CATEGORIES:
        raise InputError(f"garment {info.id!r}: category {info.category!r} is not one of {', '.join(CATEGORIES)}")
    if info.slot not in SLOTS:
        raise InputError(f"garment {info.id!r}: slot {info.slot!r} is not one of {', '.join(SLOTS)}")
    if info.layer < 0:
        raise InputError(f"garment {info.id!r}: layer {info.layer} is negative; 0 is next to the skin")
    points, tris = np.asarray(garment.mesh.points), np.asarray(garment.mesh.triangles)
    if points.ndim != 2 or points.shape[1] != 3 or not len(points):
        raise InputError(f"garment {info.id!r}: points have shape {points.shape}, expected (V, 3)")
    if tris.ndim != 2 or tris.shape[1] != 3 or not len(tris) or tris.min() < 0 or tris.max() >= len(points):
        raise InputError(f"garment {info.id!r}: triangles must be (F, 3) vertex ids in 0..{len(points) - 1}")
    if garment.mesh.rest_xy.shape != (len(tris), 3, 2):
        raise InputError(f"garment {info.id!r}: rest_xy has shape {garment.mesh.rest_xy.shape}, "
                         f"expected {(len(tris), 3, 2)}")


def _relative(target: Path, start_dir: Path) -> str:
    rel = Path(os.path.relpath(Path(target).resolve(), Path(start_dir).resolve())).as_posix()
    return rel if rel.startswith("../") else f"./{rel}"


# ------------------------------------------------------------------------------------ writing
def _author_material(stage: Usd.Stage, root: Sdf.Path, info: GarmentInfo, texture: str | None) -> UsdShade.Material:
    looks = UsdGeom.Scope.Define(stage, root.AppendChild("Looks"))
    mat = UsdShade.Material.Define(stage, looks.GetPath().AppendChild("Fabric"))
    surface = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    colour = surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    colour.Set(Gf.Vec3f(*map(float, info.colour)))
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(_FABRIC_ROUGHNESS)
    if texture is not None:
        reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("TexCoordReader"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        tex = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("DiffuseTexture"))
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture))
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
        # st are pattern metres: the texture tiles once per metre of cloth
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
        colour.ConnectToSource(tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    return mat


def _author_cloth(stage: Usd.Stage, path: Sdf.Path, mesh: ClothMesh, uv: np.ndarray,
                  resolution_cm: float | None = None) -> UsdGeom.Mesh:
    points = np.asarray(mesh.points, dtype=np.float32)
    tris = np.asarray(mesh.triangles, dtype=np.int32)
    cloth = UsdGeom.Mesh.Define(stage, path)
    cloth.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    cloth.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tris), 3, dtype=np.int32)))
    cloth.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.ravel()))
    cloth.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(vertex_normals(points, tris)))
    cloth.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    cloth.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    cloth.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    cloth.CreateDoubleSidedAttr(True)  # cloth is seen from inside too (sleeves, hems)
    cloth.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(Vt.Vec3fArray.FromNumpy(points)))
    st = UsdGeom.PrimvarsAPI(cloth).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  UsdGeom.Tokens.faceVarying)
    corners = np.asarray(uv, dtype=np.float32).reshape(-1, 2)  # (3 F, 2): panels' corners share values
    values, indices = compact_indexed(corners, np.arange(len(corners)))
    st.Set(Vt.Vec2fArray.FromNumpy(values))
    st.SetIndices(Vt.IntArray.FromNumpy(indices))
    face_panel = np.asarray(mesh.face_panel, dtype=np.int64)
    used_names: set[str] = set()
    for i, panel in enumerate(mesh.panel_names):
        faces = np.flatnonzero(face_panel == i).astype(np.int32)
        if not len(faces):
            continue
        name = Tf.MakeValidIdentifier(panel)
        while name in used_names or name in ("Looks",):
            name += "_"
        used_names.add(name)
        subset = UsdGeom.Subset.CreateGeomSubset(cloth, name, UsdGeom.Tokens.face, Vt.IntArray.FromNumpy(faces),
                                                 _PANEL_FAMILY, UsdGeom.Tokens.partition)
        subset.GetPrim().SetCustomDataByKey("fiton:panel", panel)
    extra = {"panelNames": list(mesh.panel_names)}
    if mesh.attachments:
        extra["attachments"] = {k: [int(v) for v in ids] for k, ids in mesh.attachments.items()}
    if resolution_cm is not None:
        extra["resolutionCm"] = float(resolution_cm)
    cloth.GetPrim().SetCustomDataByKey("fiton", vt_dictionary(extra))
    return cloth


def _fabric_dict(fabric: Fabric) -> dict:
    return dataclasses.asdict(fabric)


def garment_asset_path(out_dir: str | Path, garment_id: str) -> Path:
    """Where :func:`write_garment` puts ``garment_id`` in ``out_dir``."""
    return Path(out_dir) / f"{garment_id}.usda"


def garment_data_path(out_dir: str | Path, garment_id: str) -> Path:
    """The crate layer beside :func:`garment_asset_path` that holds the garment's heavy arrays."""
    return Path(out_dir) / f"{garment_id}.data.usdc"


def trained_data(path: str | Path) -> list[str]:
    """What the garment asset at ``path`` learned from drapes, in words (empty: nothing trained).

    Raises:
        InputError: ``path`` is not a readable garment asset.
    """
    garment = read_garment(path)
    learned = []
    c = garment.correction
    if c is not None:
        learned.append(f"the surface fit's drape correction (trained on {c.bodies} drapes, cross-validated "
                       f"error {c.validation_error_mm:.1f} mm)")
    if garment.regression:
        bodies = garment.regression.get("bodies")
        learned.append(f"the regression (trained on {bodies} drapes)" if bodies else "the regression")
    return learned


def check_garment_output(out_dir: str | Path, garment_id: str, *, force: bool = False,
                         another: str = "give another --id") -> Path:
    """Check that a garment ``garment_id`` may be written into ``out_dir`` (the catalogue's protection).

    A garment asset that exists is replaced only with ``force``: rebuilding or
    importing onto an id loses what it learned from drapes (the error says
    what). Other files in the folder (the pattern, textures) are kept.

    ``another`` is the way to another id the error suggests (``fiton garment
    build`` takes the id from the pattern).

    Returns:
        the asset path that :func:`write_garment` writes.

    Raises:
        OutputConflictError: the asset exists and ``force`` is not given, its data layer
            exists without it, or ``out_dir`` is a file.
    """
    out_dir = check_collection_folder(out_dir, force=force)
    target = garment_asset_path(out_dir, garment_id)
    data = garment_data_path(out_dir, garment_id)
    if force:
        return target
    if not (target.exists() or target.is_symlink()):
        if data.exists() or data.is_symlink():
            raise OutputConflictError(
                f"{str(data)!r} exists, where garment {garment_id!r} writes its data, and no garment asset is "
                f"beside it; nothing was touched. Move it, {another} or --out, or add --force to replace it")
        return target
    if target.is_dir():
        raise OutputConflictError(f"{str(target)!r} is a folder, where garment {garment_id!r} writes its asset; "
                                  "nothing was touched. Give another --out, or add --force to replace it")
    try:
        learned = trained_data(target)
    except InputError:
        raise OutputConflictError(
            f"{str(target)!r} exists and is not a fiton garment asset; nothing was touched. {another.capitalize()} "
            "or --out, or add --force to replace it") from None
    lost = ("; it holds " + " and ".join(learned) + ", which this garment does not keep (retrain with "
            "tools/train_garments.py after)") if learned else ""
    raise OutputConflictError(
        f"garment {garment_id!r} already exists at {str(target)!r}{lost}; nothing was touched. "
        f"{another.capitalize()} or --out, or add --force to replace it")


def write_garment(garment: Garment, out_dir: str | Path, *, force: bool = False) -> Path:
    """Write ``garment`` as ``out_dir/<id>.usda`` (see the module docstring); return its path.

    The file (and a texture copied beside it) is written atomically: a failure leaves
    what was there before. An existing asset of that id is replaced only with
    ``force`` (:func:`check_garment_output`).

    Args:
        garment: the catalogue garment; ``mesh.points`` ``(V, 3)`` metres, Y up.
        out_dir: the asset folder (created).
        force: replace an existing asset of the id (and what it learned).

    Raises:
        InputError: invalid id, category, slot or layer, malformed mesh, or a missing texture.
        OutputConflictError: the asset exists and ``force`` is not given.
    """
    _check_garment(garment)
    info = garment.info
    out_dir = Path(out_dir)
    check_garment_output(out_dir, info.id, force=force)
    if out_dir.exists() and not out_dir.is_dir():  # --force onto a file: the folder replaces it
        out_dir.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    texture_rel = None
    if info.texture:
        source = Path(info.texture)
        if not source.is_absolute() and garment.pattern:
            source = Path(garment.pattern).parent / source
        if not source.is_file():
            raise InputError(f"garment {info.id!r}: texture {info.texture!r} not found at {str(source)!r}")
        target = out_dir / f"{info.id}_{source.name}"
        if source.resolve() != target.resolve():
            with atomic_path(target) as tmp:
                shutil.copyfile(source, tmp)
        texture_rel = f"./{target.name}"

    # the root layer (text) sublayers the data layer (crate): arrays go to the data layer
    data_path = garment_data_path(out_dir, info.id)
    root_layer = Sdf.Layer.CreateAnonymous(f"{info.id}.usda")
    data_layer = Sdf.Layer.CreateAnonymous(data_path.name)
    root_layer.subLayerPaths = [data_layer.identifier]
    stage = Usd.Stage.Open(root_layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root_path = Sdf.Path(f"/{info.id}")
    root = UsdGeom.Xform.Define(stage, root_path)
    stage.SetDefaultPrim(root.GetPrim())
    Usd.ModelAPI(root).SetKind(Kind.Tokens.component)
    prim = root.GetPrim()
    prim.ApplyAPI(GARMENT_API)
    values = {
        "id": info.id, "name": info.name, "category": info.category, "slot": info.slot,
        "layerOrder": int(info.layer), "size": info.size, "template": garment.template,
        "fabric": json.dumps(_fabric_dict(garment.fabric), sort_keys=True),
        "regression": json.dumps(_to_json(garment.regression or {}), sort_keys=True),
    }
    for key, value in values.items():
        prim.GetAttribute(f"fiton:garment:{key}").Set(value)
    if garment.correction is not None:
        _author_correction(prim, garment.correction, data_layer)
    if garment.pattern:
        prim.GetAttribute("fiton:garment:sourcePattern").Set(_relative(Path(garment.pattern), out_dir))
    with Usd.EditContext(stage, data_layer):
        cloth = _author_cloth(stage, root_path.AppendChild("Cloth"), garment.mesh, garment.uv, garment.resolution_cm)
    material = _author_material(stage, root_path, info, texture_rel)
    UsdShade.MaterialBindingAPI.Apply(cloth.GetPrim()).Bind(material)
    extent = cloth.GetExtentAttr().Get()
    UsdGeom.ModelAPI(prim).SetExtentsHint(extent)
    root_layer.customLayerData = vt_dictionary({"fiton": {"garment": info.id}})
    data_layer.customLayerData = vt_dictionary({"fiton": {"garmentData": info.id}})
    # the stage's units on the data layer too: a user may open it alone (Blender reads them from the layer it opens)
    data_layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.y)
    data_layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)
    del stage  # the sublayer path becomes the file's, relative to the root layer
    root_layer.subLayerPaths = [f"./{data_path.name}"]
    path = garment_asset_path(out_dir, info.id)
    with usd_write_errors(data_path), atomic_path(data_path) as tmp:
        if not data_layer.Export(str(tmp)):
            raise RunFailedError(f"USD could not write {str(data_path)!r}; nothing was replaced")
    atomic_write_text(path, root_layer.ExportToString())
    log.info("wrote garment %s (%d points, %d triangles) to %s", info.id, len(garment.mesh.points),
             len(garment.mesh.triangles), path)
    return path


def _author_correction(prim: Usd.Prim, correction: DrapeCorrection, data_layer: Sdf.Layer) -> None:
    """The correction's coefficients (``(terms, V, 3)``, metres) into ``data_layer``, its record where edits go."""
    coef = np.round(np.asarray(correction.coef, dtype=np.float64) / _CORRECTION_QUANTUM) * _CORRECTION_QUANTUM
    with Usd.EditContext(prim.GetStage(), data_layer):
        prim.GetAttribute("fiton:garment:correction").Set(
            Vt.Vec3fArray.FromNumpy(coef.reshape(-1, 3).astype(np.float32)))
    limit = np.broadcast_to(np.asarray(correction.shape_limit, dtype=np.float64), (correction.shape_dims,))
    record = {"shapeDims": correction.shape_dims, "shapeLimit": [round(float(v), 6) for v in limit],
              "statureSquared": bool(correction.stature_squared),
              "bodies": correction.bodies, "relaxSteps": int(correction.relax_steps),
              "trainErrorMm": round(float(correction.train_error_mm), 3),
              "validationErrorMm": round(float(correction.validation_error_mm), 3),
              "ridge": float(correction.ridge)}
    prim.GetAttribute("fiton:garment:correctionInfo").Set(json.dumps(record, sort_keys=True))


def _read_correction(prim: Usd.Prim, points: int, path: Path) -> DrapeCorrection | None:
    value = prim.GetAttribute("fiton:garment:correction").Get()
    if value is None or len(value) == 0:
        return None
    record = _json_attr(prim, "correctionInfo", path)
    dims = record.get("shapeDims")
    quad = bool(record.get("statureSquared", False))
    terms = dims + 1 + int(quad) if isinstance(dims, int) else None
    if terms is None or len(value) != terms * points:
        raise InputError(f"<{prim.GetPath()}> in {str(path)!r}: fiton:garment:correction has {len(value)} vectors, "
                         f"not {terms!r} terms x {points} Cloth points (shapeDims {dims!r}, statureSquared {quad}); "
                         "retrain it with tools/train_garments.py")
    coef = np.asarray(value, dtype=np.float32).reshape(terms, points, 3)
    return DrapeCorrection(coef=coef, shape_limit=np.asarray(record.get("shapeLimit", 2.0), dtype=np.float64),
                           stature_squared=quad,
                           bodies=int(record.get("bodies", 0)),
                           train_error_mm=float(record.get("trainErrorMm", float("nan"))),
                           relax_steps=int(record.get("relaxSteps", 4)),
                           validation_error_mm=float(record.get("validationErrorMm", float("nan"))),
                           ridge=float(record.get("ridge", float("nan"))))


# ------------------------------------------------------------------------------------ reading
def _open(path: Path) -> Usd.Stage:
    from .validate import open_stage

    return open_stage(path)


def _garment_root(stage: Usd.Stage, path: Path) -> Usd.Prim:
    root = stage.GetDefaultPrim()
    if not root or not root.HasAPI(GARMENT_API):
        raise InputError(f"{str(path)!r} is not a garment asset: its default prim has no {GARMENT_API}")
    return root


def _info_from_prim(prim: Usd.Prim) -> GarmentInfo:
    def get(key):
        return prim.GetAttribute(f"fiton:garment:{key}").Get()

    colour, texture = (0.5, 0.5, 0.5), None
    shader = UsdShade.Shader(prim.GetStage().GetPrimAtPath(prim.GetPath().AppendPath("Looks/Fabric/PreviewSurface")))
    if shader:
        value = shader.GetInput("diffuseColor").Get()
        if value is not None:
            colour = tuple(round(float(c), 6) for c in value)  # float32 in the file
    tex = UsdShade.Shader(prim.GetStage().GetPrimAtPath(prim.GetPath().AppendPath("Looks/Fabric/DiffuseTexture")))
    if tex:
        asset = tex.GetInput("file").Get()
        if isinstance(asset, Sdf.AssetPath) and asset.path:
            texture = asset.resolvedPath or asset.path
    return GarmentInfo(id=str(get("id") or prim.GetName()), name=str(get("name") or ""),
                       category=str(get("category")), slot=str(get("slot")), layer=int(get("layerOrder") or 0),
                       size=str(get("size") or ""), colour=colour, texture=texture)


def read_garment_info(path: str | Path) -> GarmentInfo:
    """The :class:`GarmentInfo` of the asset at ``path`` (its FitOnGarmentAPI and material)."""
    path = Path(path)
    stage = _open(path)
    return _info_from_prim(_garment_root(stage, path))


def _json_attr(prim: Usd.Prim, key: str, path: Path) -> dict:
    text = prim.GetAttribute(f"fiton:garment:{key}").Get() or "{}"
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise InputError(f"<{prim.GetPath()}> in {str(path)!r}: fiton:garment:{key} is not JSON ({exc})") from exc
    if not isinstance(value, dict):
        raise InputError(f"<{prim.GetPath()}> in {str(path)!r}: fiton:garment:{key} is not a JSON object")
    return value


def read_garment(path: str | Path) -> Garment:
    """Read a garment asset written by :func:`write_garment` back into a :class:`Garment`.

    Raises:
        InputError: the file does not open, or is not a garment asset (no FitOnGarmentAPI,
            no ``Cloth`` triangle mesh, fabric/regression not JSON).
    """
    path = Path(path)
    stage = _open(path)
    prim = _garment_root(stage, path)
    info = _info_from_prim(prim)
    cloth_prim = prim.GetChild("Cloth")
    if not cloth_prim or not cloth_prim.IsA(UsdGeom.Mesh):
        raise InputError(f"<{prim.GetPath()}/Cloth> in {str(path)!r}: the garment has no Cloth mesh")
    cloth = UsdGeom.Mesh(cloth_prim)
    points = np.asarray(cloth.GetPointsAttr().Get(), dtype=np.float64)
    counts = np.asarray(cloth.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    if len(counts) and not np.all(counts == 3):
        raise InputError(f"<{cloth_prim.GetPath()}> in {str(path)!r}: Cloth must be triangles "
                         f"(found faces of {sorted(set(counts.tolist()) - {3})} vertices)")
    tris = np.asarray(cloth.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    st = UsdGeom.PrimvarsAPI(cloth).GetPrimvar("st")
    uv = np.asarray(st.ComputeFlattened(), dtype=np.float64) if st else np.zeros((len(tris) * 3, 2))
    data = dict(cloth_prim.GetCustomDataByKey("fiton") or {})
    panel_names = tuple(str(n) for n in data.get("panelNames", ()))
    face_panel = np.zeros(len(tris), dtype=np.int64)
    for subset in UsdGeom.Subset.GetGeomSubsets(cloth, UsdGeom.Tokens.face, _PANEL_FAMILY):
        name = subset.GetPrim().GetCustomDataByKey("fiton:panel")
        if name in panel_names:
            face_panel[np.asarray(subset.GetIndicesAttr().Get(), dtype=np.int64)] = panel_names.index(name)
    attachments = {str(k): np.asarray(v, dtype=np.int64) for k, v in dict(data.get("attachments", {})).items()}
    mesh = ClothMesh(points=points, triangles=tris, rest_xy=uv.reshape(-1, 3, 2), face_panel=face_panel,
                     panel_names=panel_names or ("panel",), attachments=attachments)
    fabric_fields = {f.name for f in dataclasses.fields(Fabric)}
    fabric = Fabric(**{k: v for k, v in _json_attr(prim, "fabric", path).items() if k in fabric_fields})
    regression = _from_json(_json_attr(prim, "regression", path)) or None
    pattern = prim.GetAttribute("fiton:garment:sourcePattern").Get()
    if isinstance(pattern, Sdf.AssetPath):  # assets written before it became a string
        pattern = pattern.path
    pattern_path = str((Path(path).parent / pattern).resolve()) if pattern else None
    template = str(prim.GetAttribute("fiton:garment:template").Get() or "open-body")
    resolution = data.get("resolutionCm")
    return Garment(info=info, fabric=fabric, mesh=mesh, template=template, pattern=pattern_path,
                   regression=regression, resolution_cm=None if resolution is None else float(resolution),
                   correction=_read_correction(prim, len(points), path))


# ----------------------------------------------------------------------------------- registry
def catalog_dir(override: str | Path | None = None) -> Path:
    """The catalogue folder: ``override``, else ``$FITON_CATALOG``, else the repository's ``catalog/``."""
    if override:
        return Path(override)
    if os.environ.get(CATALOG_ENV):
        return Path(os.environ[CATALOG_ENV])
    import fiton_usd

    return Path(fiton_usd.__file__).resolve().parents[1] / "catalog"


def _asset_files(folder: Path) -> dict[str, Path]:
    """Garment id → asset file of every ``<id>/<id>.usda`` or ``<id>.usda`` in ``folder``."""
    out: dict[str, Path] = {}
    if not folder.is_dir():
        return out
    for candidate in sorted(folder.glob("*.usda")) + sorted(folder.glob("*/*.usda")):
        if candidate.name.startswith("."):
            continue
        try:
            layer = Sdf.Layer.FindOrOpen(str(candidate))
        except Tf.ErrorException:
            continue
        if layer is None or not layer.defaultPrim:
            continue
        spec = layer.GetPrimAtPath(f"/{layer.defaultPrim}")
        schemas = spec.GetInfo("apiSchemas") if spec and spec.HasInfo("apiSchemas") else None
        if schemas is None or GARMENT_API not in schemas.GetAddedOrExplicitItems():
            continue
        out.setdefault(str(layer.defaultPrim), candidate)
    return out


def _readable_catalog(catalog: str | Path | None) -> Path:
    """:func:`catalog_dir`, refused when it is something other than a folder."""
    folder = catalog_dir(catalog)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"catalogue {str(folder)!r} is a file, not a folder of garment assets; give the "
                         f"catalogue folder with --catalog (or ${CATALOG_ENV})")
    return folder


def list_garments(catalog: str | Path | None = None) -> list[GarmentInfo]:
    """Metadata of every garment asset in the catalogue folder (see :func:`catalog_dir`), by id.

    Raises:
        InputError: the catalogue is a file.
    """
    return [read_garment_info(p) for _, p in sorted(_asset_files(_readable_catalog(catalog)).items())]


def get_garment(garment_id: str, catalog: str | Path | None = None) -> tuple[Garment, Path]:
    """The garment ``garment_id`` of the catalogue and its asset file.

    Raises:
        InputError: no such garment (the message lists the ids there).
    """
    folder = _readable_catalog(catalog)
    assets = _asset_files(folder)
    if garment_id not in assets:
        known = ", ".join(sorted(assets)) or "none"
        raise InputError(f"no garment {garment_id!r} in the catalogue {str(folder)!r}; garments there: {known} "
                         f"(add one with `fiton garment build` or `fiton garment import`, or pass --catalog)")
    return read_garment(assets[garment_id]), assets[garment_id]


def get_garments(garment_ids, catalog: str | Path | None = None) -> dict[str, tuple[Garment, Path]]:
    """:func:`get_garment` of several ids: id → ``(garment, asset file)``, the files probed side by side.

    Raises:
        InputError: an id not in the catalogue (the message lists the ids there), a damaged asset.
    """
    from .probe import probe_stage_files

    folder = _readable_catalog(catalog)
    assets = _asset_files(folder)
    missing = [g for g in garment_ids if g not in assets]
    if missing:
        known = ", ".join(sorted(assets)) or "none"
        raise InputError(f"no garment {missing[0]!r} in the catalogue {str(folder)!r}; garments there: {known} "
                         f"(add one with `fiton garment build` or `fiton garment import`, or pass --catalog)")
    probe_stage_files([assets[g] for g in garment_ids])
    return {g: (read_garment(assets[g]), assets[g]) for g in garment_ids}
