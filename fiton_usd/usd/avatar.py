"""Author an :class:`~fiton_usd.assemble.Avatar` as a layered UsdSkel asset.

The asset folder ``OUT/`` holds::

    NAME.usda        root layer: stage metadata, default prim, build record;
                     sublayers the build steps, strongest first
    hair.usdc        step "hair" (when the avatar has hair): skinned BasisCurves strands,
                     the "hair" variant set (see :mod:`.hair`)
    materials.usda   step "materials": UsdPreviewSurface looks and bindings
    body.usdc        step "body": the prims, skeleton, skinned meshes, clips
    textures/*.png   8-bit sRGB textures (OpenImageIO)

Layers holding heavy arrays or time samples (geometry, skinning, clips: the
steps in :data:`CRATE_STEPS`) are crate files (``.usdc``), which USD reads far
faster than text; the root layer and the small steps stay readable ``.usda``.

and the stage it composes to::

    /NAME                     Xform, kind assembly, FitOnAvatarAPI, variant set "clip"
      Character               SkelRoot, kind group; skel:skeleton bound here, once
        Skeleton              joints as paths, bindTransforms (world), restTransforms (local)
        Animations/<clip>     SkelAnimation per clip (rest, apose, tpose, arms_raise)
        Body                  Xform, kind component: the body geometry
          Skin, Eyes          skinned Meshes (Eyes bound rigidly to the head joint)
          Looks/<material>    materials (materials layer)
        Garments              Xform, kind group: garment components go here (later steps)
        Hair                  Xform, kind group: the hair layer's styles (variant set "hair"), brows, lashes

Muting a step's layer shows the stage before that step. Same avatar → the same
bytes in every file (text and crate). ``primvars:st`` is indexed face-varying:
each distinct UV value once, only the values the faces use.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from .. import __version__
from .._atomic import atomic_directory
from ..assemble import Avatar, MeshPart
from ..imageio import write_image
from ._schemas import AVATAR_API
from .outputs import avatar_folder_kind, usd_write_errors

log = logging.getLogger(__name__)

__all__ = ["write_avatar", "joint_paths", "vertex_normals", "vt_dictionary", "TIME_CODES_PER_SECOND",
           "CRATE_STEPS", "step_layer_name", "compact_indexed"]

TIME_CODES_PER_SECOND = 24.0
#: Build steps whose layers hold heavy arrays or time samples, written as crate files:
#: USD's ASCII performance rule (Omniverse Asset Validator) asks for crate above 64
#: array elements or 4 time samples. The other steps (materials, align) stay .usda.
CRATE_STEPS = frozenset({"body", "cut", "stitch", "rig", "hair"})
#: Material settings of the looks, UsdPreviewSurface inputs.
_MATERIALS = {
    "Skin": {"roughness": 0.5, "ior": 1.4},  # skin's F0 is about 0.028
    "Eyes": {"roughness": 0.08, "clearcoat": 1.0, "clearcoatRoughness": 0.02, "ior": 1.376},
}


def joint_paths(joint_names, parents) -> list[str]:
    """UsdSkel joint paths (``Root/pelvis/spine_01``) from names and parent indices."""
    paths: list[str] = []
    for name, parent in zip(joint_names, parents, strict=True):
        paths.append(name if parent < 0 else f"{paths[parent]}/{name}")
    return paths


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals ``(V, 3) float32`` of polygons (fanned into triangles)."""
    p = points.astype(np.float64)
    normals = np.zeros_like(p)
    for t in range(1, faces.shape[1] - 1):
        a, b, c = faces[:, 0], faces[:, t], faces[:, t + 1]
        n = np.cross(p[b] - p[a], p[c] - p[a])
        for idx in (a, b, c):
            np.add.at(normals, idx, n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return (normals / np.where(length > 0, length, 1.0)).astype(np.float32)


def step_layer_name(step: str) -> str:
    """The file name of build step ``step``'s layer: ``body.usdc`` (crate) or ``materials.usda`` (text)."""
    return f"{step}.usdc" if step in CRATE_STEPS else f"{step}.usda"


def compact_indexed(values: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An indexed primvar's values reduced to the distinct values its indices use.

    Args:
        values: ``(N, C)`` the primvar's values (e.g. ``st``, UV units).
        indices: ``(...)`` int, indices into ``values`` (e.g. one per face corner).

    Returns:
        ``(M, C) float32`` values, each distinct value once, in order of first use
        (``-0.0`` counts as ``0.0``), and ``(K,) int32`` indices into them (``indices``
        flattened): the same flattened primvar, no unreferenced or repeated values.
    """
    flat = np.asarray(indices, dtype=np.int64).ravel()
    used = np.asarray(values, dtype=np.float32)[flat] + np.float32(0.0)  # -0.0 + 0.0 = +0.0
    used = np.ascontiguousarray(used.reshape(len(flat), -1))
    keys = used.view(np.dtype((np.void, used.dtype.itemsize * used.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # distinct values in order of first use
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return used[first[order]], rank[np.ravel(inverse)].astype(np.int32)


def vt_dictionary(value):
    """Plain Python data → values USD dictionaries can hold (lists become typed arrays)."""
    if isinstance(value, dict):
        return {str(k): vt_dictionary(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        if all(isinstance(v, str) for v in value):
            return Vt.StringArray(list(value))
        if all(isinstance(v, bool | int) for v in value):
            return Vt.IntArray([int(v) for v in value])
        return Vt.DoubleArray([float(v) for v in value])
    return value


def _set_layer_metadata(stage: Usd.Stage, step: str, figures: dict) -> None:
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.GetRootLayer().customLayerData = vt_dictionary({"fiton": {"step": step, "figures": figures}})


def _translation(m: np.ndarray) -> Gf.Matrix4d:
    out = Gf.Matrix4d(1.0)
    out.SetTranslateOnly(Gf.Vec3d(*map(float, m)))
    return out


def author_skeleton(skel: UsdSkel.Skeleton, avatar: Avatar) -> tuple[list[str], np.ndarray]:
    """Joints, world ``bindTransforms`` and parent-local ``restTransforms`` of ``avatar`` on ``skel``.

    Returns the joint paths and the ``(J, 3)`` parent-local rest offsets (the clips' translations).
    """
    joints = joint_paths(avatar.joint_names, avatar.parents)
    rest = np.asarray(avatar.rest_joints, dtype=np.float64)
    parents = np.asarray(avatar.parents)
    local = rest - np.where(parents[:, None] >= 0, rest[np.maximum(parents, 0)], 0.0)
    skel.CreateJointsAttr(Vt.TokenArray(joints))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([_translation(p) for p in rest]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([_translation(p) for p in local]))
    return joints, local


def _author_mesh(stage: Usd.Stage, path: Sdf.Path, part: MeshPart, *, skinned: bool = True) -> None:
    """A mesh prim for ``part``: geometry, ``st``, material subsets and (if ``skinned``) its skinning."""
    _author_geometry(stage, path, part)
    if skinned:
        _author_skinning(stage, path, part)


def _author_geometry(stage: Usd.Stage, path: Sdf.Path, part: MeshPart) -> None:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(part.points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
        np.full(len(part.faces), part.faces.shape[1], dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(part.faces.astype(np.int32).ravel()))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(vertex_normals(part.points, part.faces)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    lo, hi = part.points.min(axis=0), part.points.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    uv, uv_indices = compact_indexed(part.uv, part.face_uv_indices)
    st.Set(Vt.Vec2fArray.FromNumpy(uv))
    st.SetIndices(Vt.IntArray.FromNumpy(uv_indices))
    for subset_name, (faces, _material) in part.subsets.items():
        UsdGeom.Subset.CreateGeomSubset(mesh, subset_name, UsdGeom.Tokens.face,
                                        Vt.IntArray.FromNumpy(np.asarray(faces, dtype=np.int32)),
                                        "materialBind", UsdGeom.Tokens.nonOverlapping)
    # expression units: one BlendShape per unit, over the points it moves
    for shape_name in _moving_shapes(part):
        offsets = part.blend_shapes[shape_name]
        moving = np.flatnonzero(np.abs(offsets).max(axis=1) > 0)
        if not len(moving):  # a channel the model cannot move (the open head's tongueOut): one still point
            moving = np.zeros(1, dtype=np.int64)
        shape = UsdSkel.BlendShape.Define(stage, path.AppendChild(shape_name))
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(offsets[moving].astype(np.float32)))
        shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moving.astype(np.int32)))


def _author_skinning(stage: Usd.Stage, path: Sdf.Path, part: MeshPart) -> None:
    """Skin influences, geomBindTransform and blend shapes of ``part`` on the mesh at ``path``."""
    binding = UsdSkel.BindingAPI.Apply(stage.OverridePrim(path))
    k = part.joint_indices.shape[1]
    binding.CreateJointIndicesPrimvar(part.rigid, k).Set(
        Vt.IntArray.FromNumpy(part.joint_indices.astype(np.int32).ravel()))
    binding.CreateJointWeightsPrimvar(part.rigid, k).Set(
        Vt.FloatArray.FromNumpy(part.joint_weights.astype(np.float32).ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    # the expression blend shapes (defined with the geometry) drive this mesh
    names = [n for n in _moving_shapes(part)]
    if names:
        binding.CreateBlendShapesAttr(Vt.TokenArray(names))
        binding.CreateBlendShapeTargetsRel().SetTargets([path.AppendChild(n) for n in names])


def _moving_shapes(part: MeshPart) -> list[str]:
    """The blend shapes a part carries: those that move it; on the face's mesh (most of its shapes
    move it) every channel, still ones too, so clients see the whole ARKit set of 52."""
    moving = [n for n, o in part.blend_shapes.items() if np.abs(o).max() > 0]
    if len(moving) * 2 > len(part.blend_shapes):
        return list(part.blend_shapes)
    return moving


def author_expression_weights(anim: UsdSkel.Animation, shapes: list[str], expression: dict[str, float],
                              time: float) -> None:
    """The held expression on ``anim``: ``blendShapes`` and their weights, as a default and one time sample.

    UsdSkel reads either (the default at the default time, the sample, held,
    at every other time). Blender's USD import (5.0.1) reads blend-shape
    weights only from time samples and leaves a default-only value out, so the
    avatar's expression would be lost there (``docs/clients.md``).
    """
    anim.CreateBlendShapesAttr(Vt.TokenArray(shapes))
    weights = Vt.FloatArray([float(expression.get(n, 0.0)) for n in shapes])
    attr = anim.CreateBlendShapeWeightsAttr(weights)
    attr.Set(weights, Usd.TimeCode(time))


def _author_clip(stage: Usd.Stage, path: Sdf.Path, clip, joints: list[str],
                 local_offsets: np.ndarray, root: np.ndarray, shapes: list[str],
                 expression: dict[str, float]) -> None:
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(Vt.TokenArray(joints))
    if shapes:
        author_expression_weights(anim, shapes, expression, float(clip.times[0]))
    translations = anim.CreateTranslationsAttr()
    rotations = anim.CreateRotationsAttr()
    scales = anim.CreateScalesAttr()
    scales.Set(Vt.Vec3hArray.FromNumpy(np.ones((len(joints), 3), dtype=np.float16)))
    is_static = len(clip.times) == 1
    for f, t in enumerate(clip.times):
        offsets = local_offsets.copy()
        offsets[root] += clip.translation[f]
        q = Rotation.from_rotvec(clip.pose[f]).as_quat()  # x, y, z, w
        quats = Vt.QuatfArray([Gf.Quatf(float(w), float(x), float(y), float(z)) for x, y, z, w in q])
        # a static pose (rest, apose, tpose) also gets one time sample: Blender's USD import
        # (5.0.1) reads a SkelAnimation only from its time samples and drops a default-only pose
        times = (Usd.TimeCode.Default(), Usd.TimeCode(float(t))) if is_static else (Usd.TimeCode(float(t)),)
        for time in times:
            translations.Set(Vt.Vec3fArray.FromNumpy(offsets.astype(np.float32)), time)
            rotations.Set(quats, time)


def _write_body_layer(path: Path, avatar: Avatar) -> dict:
    stage = Usd.Stage.CreateNew(str(path))
    root = Sdf.Path(f"/{avatar.name}")
    xform = UsdGeom.Xform.Define(stage, root)
    Usd.ModelAPI(xform).SetKind(Kind.Tokens.assembly)
    prim = xform.GetPrim()
    prim.ApplyAPI(AVATAR_API)
    rec = avatar.record
    prim.GetAttribute("fiton:avatar:bodyModel").Set(str(rec["bodyModel"]))
    prim.GetAttribute("fiton:avatar:shape").Set(Vt.FloatArray([float(v) for v in rec["shape"]]))
    names = sorted(rec.get("phenotype", {}))
    prim.GetAttribute("fiton:avatar:phenotypeNames").Set(Vt.TokenArray(names))
    prim.GetAttribute("fiton:avatar:phenotypeValues").Set(
        Vt.FloatArray([float(rec["phenotype"][n]) for n in names]))

    character = UsdSkel.Root.Define(stage, root.AppendChild("Character"))
    Usd.ModelAPI(character).SetKind(Kind.Tokens.group)
    skel_path = character.GetPath().AppendChild("Skeleton")
    skel = UsdSkel.Skeleton.Define(stage, skel_path)
    UsdSkel.BindingAPI.Apply(character.GetPrim()).CreateSkeletonRel().SetTargets([skel_path])
    joints, local = author_skeleton(skel, avatar)
    parents = np.asarray(avatar.parents)
    UsdSkel.BindingAPI.Apply(skel.GetPrim())

    anims = UsdGeom.Scope.Define(stage, character.GetPath().AppendChild("Animations"))
    root_joint = int(np.flatnonzero(parents < 0)[0])
    shapes = sorted({n for p in avatar.parts for n, o in p.blend_shapes.items() if np.abs(o).max() > 0})
    for clip in avatar.clips.values():
        _author_clip(stage, anims.GetPath().AppendChild(clip.name), clip, joints, local, root_joint,
                     shapes, avatar.expression)

    body = UsdGeom.Xform.Define(stage, character.GetPath().AppendChild("Body"))
    Usd.ModelAPI(body).SetKind(Kind.Tokens.component)
    for part in avatar.parts:
        _author_mesh(stage, body.GetPath().AppendChild(part.name), part)
    garments = UsdGeom.Xform.Define(stage, character.GetPath().AppendChild("Garments"))
    Usd.ModelAPI(garments).SetKind(Kind.Tokens.group)

    # the clip is chosen by a variant set on the asset root (switch it in a session layer)
    clip_set = prim.GetVariantSets().AddVariantSet("clip")
    for name in avatar.clips:
        clip_set.AddVariant(name)
        clip_set.SetVariantSelection(name)
        with clip_set.GetVariantEditContext():
            UsdSkel.BindingAPI(stage.OverridePrim(skel_path)).CreateAnimationSourceRel().SetTargets(
                [anims.GetPath().AppendChild(name)])
    clip_set.SetVariantSelection(avatar.default_clip)

    figures = {
        "joints": len(joints),
        "meshes": {p.name: {"points": int(len(p.points)), "faces": int(len(p.faces))} for p in avatar.parts},
        "clips": {c.name: int(len(c.times)) for c in avatar.clips.values()},
    }
    _set_layer_metadata(stage, "body", figures)
    stage.GetRootLayer().Save()
    return figures


def _material_bindings(avatar: Avatar) -> list[tuple[str, MeshPart]]:
    """Every mesh that gets a look, as (path below Body, part): a head build's earlier steps too."""
    bound = [(p.name, p) for p in avatar.parts]
    if avatar.head is not None:
        bound += [(p.name, p) for p in avatar.head.body.parts]
        bound += [(f"Head/{p.name}", p) for p in avatar.head.head_parts]
    return bound


def _write_materials_layer(path: Path, avatar: Avatar, texture_files: dict[str, str]) -> dict:
    stage = Usd.Stage.CreateNew(str(path))
    body = Sdf.Path(f"/{avatar.name}/Character/Body")
    looks = UsdGeom.Scope.Define(stage, body.AppendChild("Looks"))
    for material_name in avatar.materials:
        mat = UsdShade.Material.Define(stage, looks.GetPath().AppendChild(material_name))
        surface = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
        surface.CreateIdAttr("UsdPreviewSurface")
        for key, value in _MATERIALS.get(material_name, {}).items():
            if isinstance(value, tuple):
                surface.CreateInput(key, Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*value))
            else:
                surface.CreateInput(key, Sdf.ValueTypeNames.Float).Set(float(value))
        if material_name in texture_files:
            reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("TexCoordReader"))
            reader.CreateIdAttr("UsdPrimvarReader_float2")
            reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
            tex = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("DiffuseTexture"))
            tex.CreateIdAttr("UsdUVTexture")
            tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture_files[material_name]))
            tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
            tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
                reader.ConnectableAPI(), "result")
            rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
        mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    def material(name):
        return UsdShade.Material(stage.GetPrimAtPath(looks.GetPath().AppendChild(name)))

    for rel_path, part in _material_bindings(avatar):
        prim = stage.OverridePrim(body.AppendPath(rel_path))
        api = UsdShade.MaterialBindingAPI.Apply(prim)
        api.Bind(material(part.material))
        if part.subsets:
            api.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.nonOverlapping)
        for subset_name, (_faces, subset_material) in part.subsets.items():
            sub = stage.OverridePrim(prim.GetPath().AppendChild(subset_name))
            UsdShade.MaterialBindingAPI.Apply(sub).Bind(material(subset_material))
    figures = {"materials": avatar.materials,
               "textures": dict(sorted(texture_files.items()))}
    _set_layer_metadata(stage, "materials", figures)
    stage.GetRootLayer().Save()
    return figures


def write_avatar(avatar: Avatar, out_dir: str | Path, *, extra=None, force: bool = False,
                 inputs=()) -> Path:
    """Write ``avatar`` as an asset folder (see the module docstring); return the root layer.

    The folder is written atomically and by the output policy of
    :mod:`fiton_usd._atomic`: it replaces an avatar fiton wrote, anything else
    only with ``force``, never a folder holding one of ``inputs``; a failure
    leaves an existing ``out_dir`` untouched and no partial one.
    ``extra(folder)``, if given, writes further files (a fit report, an
    overlay) into the folder before it is committed.

    Raises:
        OutputConflictError: ``out_dir`` holds something the policy does not let it replace.
    """
    out_dir = Path(out_dir)
    with usd_write_errors(out_dir), atomic_directory(out_dir, kind="avatar", force=force, inputs=inputs,
                                                     recognise=avatar_folder_kind) as tmp:
        texture_files = {}
        for material, image in sorted(avatar.textures.items()):
            rel = f"./textures/{material.lower()}.png"
            write_image(tmp / rel, image)
            texture_files[material] = rel
        steps = {}
        if avatar.hair:
            from .hair import HAIR_STEP, write_hair_layer

            steps[HAIR_STEP] = write_hair_layer(
                tmp / step_layer_name(HAIR_STEP), avatar.name, avatar.hair, joint_names=list(avatar.joint_names),
                skeleton_joints=joint_paths(avatar.joint_names, avatar.parents), selection=avatar.hair_selection)
        steps["materials"] = _write_materials_layer(tmp / step_layer_name("materials"), avatar, texture_files)
        if avatar.head is not None:
            from .head_steps import HEAD_STEPS, write_head_steps

            _write_body_layer(tmp / step_layer_name("body"), avatar.head.body)
            head_figures = write_head_steps(tmp, avatar)
            steps.update({step: head_figures[step] for step in HEAD_STEPS})
            steps["body"] = {}
        else:
            steps["body"] = _write_body_layer(tmp / step_layer_name("body"), avatar)
        stage = Usd.Stage.CreateNew(str(tmp / f"{avatar.name}.usda"))
        root_layer = stage.GetRootLayer()
        root_layer.subLayerPaths = [f"./{step_layer_name(step)}" for step in steps]  # strongest first
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
        stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)
        times = np.concatenate([c.times for c in avatar.clips.values()])
        stage.SetStartTimeCode(float(times.min()))
        stage.SetEndTimeCode(float(times.max()))
        root_layer.defaultPrim = avatar.name
        root_layer.customLayerData = vt_dictionary({"fiton": {"steps": list(steps), "toolVersion": __version__}})
        over = stage.OverridePrim(f"/{avatar.name}")
        rec = avatar.record
        over.GetAttribute("fiton:avatar:source").Set(str(rec.get("source", "")))
        over.GetAttribute("fiton:avatar:buildSettings").Set(json.dumps(rec.get("settings", {}), sort_keys=True))
        over.GetAttribute("fiton:avatar:toolVersion").Set(__version__)
        if rec.get("headModel"):
            over.GetAttribute("fiton:avatar:headModel").Set(str(rec["headModel"]))
        root_layer.Save()
        if extra is not None:
            extra(tmp)
    log.info("wrote avatar %s to %s", avatar.name, out_dir)
    return out_dir / f"{avatar.name}.usda"
