"""Looks: an avatar dressed in fitted garments, one variant set per garment slot (a wardrobe).

A look is two layers: ``looks/NAME.usda`` (readable text: the variant sets, the
garment prims and their references) and beside it ``looks/NAME.fitted.usdc``, a
crate file with the fitted garments' heavy arrays (points, normals, skin
influences, pose correctives, the clips' corrective weights). It composes to::

    /NAME                      Xform, kind assembly; references NAME.fitted.usdc</PoseCorrectiveWeights>
                               (stronger) and the avatar (relative path): FitOnAvatarAPI,
                               Character, the "clip" variant set come with it
      variant sets (strongest first) "full", "outer", "top", "bottom", "feet", each with "none"
      plus one variant per fitted garment of that slot (any number); a garment variant holds
        Character/Garments/<slot>          Xform, kind group
          <id>                             kind component, references NAME.fitted.usdc</<slot>/<id>>
                                           (stronger) and the catalogue asset; optionally an
                                           over of Looks/Fabric/PreviewSurface (a tint)
            Cloth                          over: the fitted points (skeleton space, float32),
                                           normals, extent, UsdSkelBindingAPI, skel:joints (the
                                           joints this mesh uses, its own order),
                                           primvars:skel:jointIndices/jointWeights (vertex,
                                           elementSize n), skel:geomBindTransform identity,
                                           skel:blendShapes + BlendShape children: the pose
                                           correctives (``garments.correctives``)
        Character.xformOp:translate:floorLift   a shoe's variant: the sole's thickness

    PoseCorrectiveWeights (in the fitted layer) overs Character/Animations/<clip>: the
    avatar's blend-shape channels plus one per key pose, weight 1 at its key, 0 elsewhere.

The skeleton stays bound once, on the avatar's ``Character`` SkelRoot; each garment
mesh indexes it through its own ``skel:joints``. Every garment prim is a model
(assembly → group → group → component).

Rule "full excludes top and bottom": a ``full`` garment (a dress) is worn instead of
a top and a bottom. Each non-``none`` variant of ``full`` authors
``over Character/Garments/top (active = false)`` and the same for ``bottom``; no
other opinion sets ``active`` there, and ``full`` is listed first in ``variantSets``
(the strongest), so selecting a dress hides whatever ``top`` and ``bottom`` select.

The selections authored on the look root are its default outfit (``default``, else the
first garment given of each slot), named in ``customLayerData.fiton.default``; switch
them in the session layer (``fiton render --variant top=tshirt``, ``fiton inspect --variant``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt

from .._atomic import atomic_path, atomic_write_text, check_output_file
from ..errors import InputError, RunFailedError
from ..garments._types import SLOTS, BodySurface, FittedGarment
from ..geometry import fan_triangulate
from ._schemas import AVATAR_API
from .avatar import vertex_normals
from .outputs import layer_kind, stage_dependencies, usd_write_errors

log = logging.getLogger(__name__)

__all__ = ["read_body", "write_look", "fitted_layer_path", "LOOK_SLOTS", "NO_GARMENT", "look_variants",
           "skin_mesh_path"]

#: Variant sets of a look, strongest first: ``full`` must beat ``top`` and ``bottom``.
LOOK_SLOTS = ("full", "outer", "top", "bottom", "feet")
#: The variant of each slot that wears nothing.
NO_GARMENT = "none"
#: Slots a ``full`` garment deactivates.
_EXCLUDED_BY_FULL = ("top", "bottom")
#: The fitted-garment layer: ``NAME`` + this, and the ``step`` its customLayerData records.
_FITTED_SUFFIX = ".fitted.usdc"
_FITTED_STEP = "lookFitted"
#: The prim of the fitted layer that holds the clips' pose-corrective weights (referenced by the look's root).
_POSE_WEIGHTS = "PoseCorrectiveWeights"

if set(LOOK_SLOTS) != set(SLOTS):  # pragma: no cover - a guard against the two lists drifting apart
    raise RuntimeError(f"LOOK_SLOTS {LOOK_SLOTS} and garments.SLOTS {SLOTS} disagree")


# ---------------------------------------------------------------------------------- the body
def _skin_mesh(body: Usd.Prim) -> Usd.Prim | None:
    """The body's skin: ``Body/Skin`` if active, else the largest active skinned mesh under ``Body``."""
    skin = body.GetChild("Skin")
    if skin and skin.IsActive() and skin.IsA(UsdGeom.Mesh):
        return skin
    best, size = None, -1
    for prim in Usd.PrimRange(body):
        if prim.IsA(UsdGeom.Mesh) and prim.HasAPI(UsdSkel.BindingAPI):
            n = len(UsdGeom.Mesh(prim).GetPointsAttr().Get() or [])
            if n > size:
                best, size = prim, n
    return best


def skin_mesh_path(stage: Usd.Stage) -> str:
    """The prim path of the avatar's skin mesh (the one :func:`read_body` reads), on an avatar or look stage.

    Raises:
        InputError: no ``Character/Body`` skin.
    """
    root = stage.GetDefaultPrim()
    body = root.GetPrimAtPath("Character/Body") if root else None
    skin = _skin_mesh(body) if body else None
    if skin is None:
        raise InputError(f"{stage.GetRootLayer().identifier}: no skin mesh under <Character/Body>")
    return str(skin.GetPath())


def read_body(avatar_path: str | Path) -> BodySurface:
    """The avatar's skin in its rest (bind) pose, its skeleton and skin influences.

    Args:
        avatar_path: the avatar's root layer (``avatars/NAME/NAME.usda``).

    Returns:
        :class:`BodySurface`: points ``(V, 3) float64`` metres (skeleton space), triangles
        (polygons fanned), joint names (last path element), parents, rest joints from the
        world ``bindTransforms``, influences ``(V, n)`` into those joints, body model and shape
        from FitOnAvatarAPI.

    Raises:
        InputError: not an avatar stage (no FitOnAvatarAPI, SkelRoot, Skeleton or skin).
    """
    from .validate import open_stage

    avatar_path = Path(avatar_path)
    stage = open_stage(avatar_path)
    root = stage.GetDefaultPrim()
    if not root or not root.HasAPI(AVATAR_API):
        raise InputError(f"{str(avatar_path)!r} is not an avatar: its default prim has no {AVATAR_API} "
                         "(make one with `fiton avatar` or `fiton build`)")
    character = root.GetChild("Character")
    skel_rel = UsdSkel.BindingAPI(character).GetSkeletonRel() if character else None
    targets = skel_rel.GetTargets() if skel_rel else []
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(targets[0])) if targets else None
    if not skel:
        raise InputError(f"<{root.GetPath()}/Character> in {str(avatar_path)!r} binds no Skeleton")
    joint_paths = [str(j) for j in skel.GetJointsAttr().Get()]
    parents = np.asarray(UsdSkel.Topology(Vt.TokenArray(joint_paths)).GetParentIndices(), dtype=np.int64)
    binds = np.array([np.array(m) for m in skel.GetBindTransformsAttr().Get()], dtype=np.float64)
    skin = _skin_mesh(character.GetChild("Body")) if character.GetChild("Body") else None
    if skin is None:
        raise InputError(f"<{character.GetPath()}/Body> in {str(avatar_path)!r} holds no skin mesh")
    mesh = UsdGeom.Mesh(skin)
    points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    binding = UsdSkel.BindingAPI(skin)
    ip, wp = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    if not ip or not ip.HasAuthoredValue():
        raise InputError(f"<{skin.GetPath()}> in {str(avatar_path)!r} has no skin influences")
    n = ip.GetElementSize()
    joint_indices = np.asarray(ip.Get(), dtype=np.int64).reshape(-1, n)
    joint_weights = np.asarray(wp.Get(), dtype=np.float64).reshape(-1, n)
    own = binding.GetJointsAttr().Get() if binding.GetJointsAttr() else None
    if own:  # the mesh indexes its own joint order: map it to the skeleton's
        remap = np.array([joint_paths.index(str(j)) for j in own], dtype=np.int64)
        joint_indices = remap[joint_indices]
    if ip.GetInterpolation() == UsdGeom.Tokens.constant:
        joint_indices = np.repeat(joint_indices, len(points), axis=0)
        joint_weights = np.repeat(joint_weights, len(points), axis=0)
    shape = root.GetAttribute("fiton:avatar:shape").Get()
    return BodySurface(
        points=points, triangles=fan_triangulate(counts, indices),
        joint_names=tuple(p.rsplit("/", 1)[-1] for p in joint_paths), parents=parents,
        rest_joints=binds[:, 3, :3].copy(), joint_indices=joint_indices, joint_weights=joint_weights,
        model=str(root.GetAttribute("fiton:avatar:bodyModel").Get() or "open-body"),
        shape=np.asarray(shape if shape is not None else [], dtype=np.float64))


# ---------------------------------------------------------------------------------- the look
def _relative(target: Path, start_dir: Path) -> str:
    rel = Path(os.path.relpath(Path(target).resolve(), Path(start_dir).resolve())).as_posix()
    return rel if rel.startswith("../") else f"./{rel}"


def _attr(prim: Sdf.PrimSpec, name: str, type_name, value, *, uniform: bool = False, **info) -> Sdf.AttributeSpec:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    spec = Sdf.AttributeSpec(prim, name, type_name, variability)
    spec.default = value
    for key, v in info.items():
        spec.SetInfo(key, v)
    return spec


def _child(parent: Sdf.PrimSpec, name: str, specifier=Sdf.SpecifierOver, type_name: str = "") -> Sdf.PrimSpec:
    existing = parent.nameChildren.get(name)
    if existing is not None:
        return existing
    return Sdf.PrimSpec(parent, name, specifier, type_name)


def _author_fitted_cloth(cloth: Sdf.PrimSpec, fitted: FittedGarment, skeleton_joints: list[str]) -> dict:
    """Override ``Cloth`` with the fitted points and their skinning; return the mesh's figures."""
    gid = fitted.garment.info.id
    points = np.asarray(fitted.points, dtype=np.float32)
    n_points = len(fitted.garment.mesh.points)
    if points.shape != (n_points, 3):
        raise InputError(f"fitted garment {gid!r}: points have shape {points.shape}; the catalogue mesh "
                         f"has {n_points} points")
    indices = np.asarray(fitted.joint_indices, dtype=np.int64)
    weights = np.asarray(fitted.joint_weights, dtype=np.float32)
    if indices.shape != weights.shape or indices.ndim != 2 or len(indices) != n_points:
        raise InputError(f"fitted garment {gid!r}: joint_indices {indices.shape} and joint_weights "
                         f"{weights.shape} must both be ({n_points}, n)")
    if indices.size and (indices.min() < 0 or indices.max() >= len(fitted.joint_names)):
        raise InputError(f"fitted garment {gid!r}: joint indices must lie in 0..{len(fitted.joint_names) - 1} "
                         f"(its joint_names); found {int(indices.min())}..{int(indices.max())}")
    by_name = {p.rsplit("/", 1)[-1]: p for p in skeleton_joints}
    missing = [j for j in fitted.joint_names if j not in by_name]
    if missing:
        raise InputError(f"fitted garment {gid!r}: joints {missing[:5]} are not in the avatar's skeleton")
    # this mesh's own joint order: the joints it uses (non-zero weight), in skeleton order
    used = np.unique(indices[weights > 0]) if np.any(weights > 0) else np.unique(indices)
    names = [fitted.joint_names[i] for i in used]
    order = sorted(range(len(names)), key=lambda k: skeleton_joints.index(by_name[names[k]]))
    used = used[order]
    remap = np.zeros(max(int(indices.max()) + 1, 1), dtype=np.int32)
    remap[used] = np.arange(len(used), dtype=np.int32)
    local = np.where(weights > 0, remap[indices], 0).astype(np.int32)
    k = indices.shape[1]
    tris = np.asarray(fitted.garment.mesh.triangles)
    _attr(cloth, "points", Sdf.ValueTypeNames.Point3fArray, Vt.Vec3fArray.FromNumpy(points))
    _attr(cloth, "normals", Sdf.ValueTypeNames.Normal3fArray, Vt.Vec3fArray.FromNumpy(vertex_normals(points, tris)),
          interpolation=UsdGeom.Tokens.vertex)
    lo, hi = points.min(axis=0), points.max(axis=0)
    _attr(cloth, "extent", Sdf.ValueTypeNames.Float3Array,
          Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    cloth.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["SkelBindingAPI"]))
    _attr(cloth, "skel:joints", Sdf.ValueTypeNames.TokenArray,
          Vt.TokenArray([by_name[fitted.joint_names[i]] for i in used]), uniform=True)
    _attr(cloth, "primvars:skel:jointIndices", Sdf.ValueTypeNames.IntArray, Vt.IntArray.FromNumpy(local.ravel()),
          interpolation=UsdGeom.Tokens.vertex, elementSize=k)
    _attr(cloth, "primvars:skel:jointWeights", Sdf.ValueTypeNames.FloatArray,
          Vt.FloatArray.FromNumpy(weights.ravel()), interpolation=UsdGeom.Tokens.vertex, elementSize=k)
    _attr(cloth, "primvars:skel:geomBindTransform", Sdf.ValueTypeNames.Matrix4d, Gf.Matrix4d(1.0))
    shapes = [c for c in fitted.correctives if len(c.indices)]
    if shapes:  # pose correctives: a BlendShape per key pose, driven by the clips' weights
        _attr(cloth, "skel:blendShapes", Sdf.ValueTypeNames.TokenArray,
              Vt.TokenArray([c.key.name for c in shapes]), uniform=True)
        targets = Sdf.RelationshipSpec(cloth, "skel:blendShapeTargets", custom=False)
        for c in shapes:
            shape = Sdf.PrimSpec(cloth, c.key.name, Sdf.SpecifierDef, "BlendShape")
            _attr(shape, "offsets", Sdf.ValueTypeNames.Vector3fArray, Vt.Vec3fArray.FromNumpy(c.offsets),
                  uniform=True)
            _attr(shape, "pointIndices", Sdf.ValueTypeNames.IntArray, Vt.IntArray.FromNumpy(c.indices), uniform=True)
            targets.targetPathList.Append(shape.path)
    return {"points": int(n_points), "joints": len(used), "influences": int(k), "method": fitted.method,
            "pose_correctives": len(shapes),
            "max_pose_push_mm": round(1000 * max((c.max_push_m for c in shapes), default=0.0), 2)}


def _author_corrective_weights(layer: Sdf.Layer, root: Sdf.PrimSpec, avatar: Usd.Stage, keys: list) -> int:
    """Drive the pose correctives: each clip's SkelAnimation gains a channel per key, 1 at its key, 0 at the others.

    The avatar's channels (the face's blend shapes) keep their names, order and weights; the
    look's overs append the keys' channels and author the weights at every key frame and every
    frame the avatar's weights were sampled at (USD interpolates them linearly between).
    Returns the number of channels added.
    """
    by_clip: dict[str, list] = {}
    for key in keys:
        by_clip.setdefault(key.clip, []).append(key)
    animations = avatar.GetDefaultPrim().GetPrimAtPath("Character/Animations")
    added = 0
    for clip, clip_keys in by_clip.items():
        anim = animations.GetChild(clip) if animations else None
        if not anim or not anim.IsA(UsdSkel.Animation):
            raise InputError(f"the avatar has no SkelAnimation <Character/Animations/{clip}> for clip {clip!r}")
        skel_anim = UsdSkel.Animation(anim)
        names = list(skel_anim.GetBlendShapesAttr().Get() or [])
        weights_attr = skel_anim.GetBlendShapeWeightsAttr()
        own_times = list(weights_attr.GetTimeSamples())
        base = np.asarray(weights_attr.Get() if weights_attr.HasValue() else [0.0] * len(names), dtype=np.float32)
        spec = _child(_child(_child(root, "Character"), "Animations"), clip)
        _attr(spec, "blendShapes", Sdf.ValueTypeNames.TokenArray,
              Vt.TokenArray(names + [k.name for k in clip_keys]), uniform=True)
        attr = Sdf.AttributeSpec(spec, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
        held = [k for k in clip_keys if k.time is None]
        if held:  # a clip without samples holds one pose: its corrective always on
            attr.default = Vt.FloatArray.FromNumpy(np.concatenate([base, np.ones(len(clip_keys), np.float32)]))
        else:
            key_times = np.array([k.time for k in clip_keys], dtype=np.float64)
            for t in sorted(set(own_times) | set(key_times.tolist())):
                own = np.asarray(weights_attr.Get(t) if own_times else base, dtype=np.float32)
                hat = np.array([np.interp(t, key_times, row) for row in np.eye(len(key_times))], dtype=np.float32)
                layer.SetTimeSample(attr.path, t, Vt.FloatArray.FromNumpy(np.concatenate([own, hat])))
        added += len(clip_keys)
    return added


def _by_slot(fitted) -> dict[str, list[FittedGarment]]:
    if isinstance(fitted, Mapping):
        groups = {slot: list(items) for slot, items in fitted.items()}
    else:
        groups: dict[str, list[FittedGarment]] = {}
        for item in fitted:
            groups.setdefault(item.garment.info.slot, []).append(item)
    for slot, items in groups.items():
        if slot not in LOOK_SLOTS:
            raise InputError(f"slot {slot!r} is not one of {', '.join(LOOK_SLOTS)}")
        ids = [f.garment.info.id for f in items]
        for f in items:
            if f.garment.info.slot != slot:
                raise InputError(f"garment {f.garment.info.id!r} fills slot {f.garment.info.slot!r}, "
                                 f"not {slot!r}")
        dupes = sorted({i for i in ids if ids.count(i) > 1})
        if dupes or NO_GARMENT in ids:
            raise InputError(f"slot {slot!r}: garment ids {dupes or [NO_GARMENT]} clash "
                             f"(ids are variant names, each once, and {NO_GARMENT!r} is reserved)")
    return groups


def fitted_layer_path(look_path: str | Path) -> Path:
    """The crate layer beside the look ``look_path`` that holds its fitted garments (``NAME.fitted.usdc``)."""
    look_path = Path(look_path)
    return look_path.with_name(f"{look_path.stem}{_FITTED_SUFFIX}")


def _fitted_layer_kind(path: Path) -> str | None:
    """``"look"`` when ``path`` is a look's fitted-garment layer that fiton wrote, else None (output policy)."""
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
    except Tf.ErrorException:
        return None
    record = dict(layer.customLayerData or {}).get("fiton") if layer is not None else None
    return "look" if record is not None and dict(record).get("step") == _FITTED_STEP else None


def look_variants(stage: Usd.Stage) -> dict[str, list[str]]:
    """The look's slot variant sets on the default prim → their variant names (``none`` first)."""
    root = stage.GetDefaultPrim()
    sets = root.GetVariantSets() if root else None
    out = {}
    for slot in LOOK_SLOTS:
        if sets is not None and sets.HasVariantSet(slot):
            names = list(sets.GetVariantSet(slot).GetVariantNames())
            out[slot] = [NO_GARMENT] + [n for n in names if n != NO_GARMENT]
    return out


def check_look_path(out_path: str | Path) -> Path:
    """Refuse a look path that is not a ``.usda`` (the look is a small text layer; its data go beside it).

    Raises:
        InputError: another extension.
    """
    out_path = Path(out_path)
    if out_path.suffix.lower() != ".usda":
        raise InputError(f"--out {str(out_path)!r}: a look is written as a .usda text layer (its fitted garments "
                         f"beside it as NAME{_FITTED_SUFFIX}); give a path ending in .usda, e.g. looks/Pia.usda")
    return out_path


def write_look(avatar_path: str | Path, fitted: Mapping[str, Iterable[FittedGarment]] | Iterable[FittedGarment],
               out_path: str | Path, *, name: str | None = None,
               assets: Mapping[str, str | Path] | None = None, catalog: str | Path | None = None,
               default: Mapping[str, str] | None = None, colours: Mapping[str, Iterable[float]] | None = None,
               record: Mapping | None = None, force: bool = False) -> Path:
    """Write the look stage ``out_path`` (see the module docstring) and return it.

    Args:
        avatar_path: the avatar's root layer; referenced by a path relative to the look.
        fitted: fitted garments, by slot or as a list (grouped by ``garment.info.slot``).
        out_path: the look's ``.usda`` (written atomically).
        name: root prim name (default: the file's stem).
        assets: garment id → catalogue asset file; ids not given are looked up in ``catalog``
            (see :func:`~fiton_usd.usd.garment.catalog_dir`).
        default: slot → garment id (or ``none``): the selections authored on the root and named
            in the look's metadata (``customLayerData.fiton.default``); slots not given wear
            their first garment.
        colours: garment id → linear RGB: the fabric's ``diffuseColor``, authored in the
            garment's variant (a tint read from a photo).
        record: more metadata for ``customLayerData.fiton`` (e.g. ``outfit``, the photo's reading).
        force: replace whatever is at ``out_path`` (by the output policy of
            :mod:`fiton_usd._atomic`, a look fiton wrote is replaced without it).

    Raises:
        InputError: not an avatar, a garment of the wrong slot, a duplicate id, a garment not
            in the catalogue, or fitted data that do not match the garment's mesh.
        OutputConflictError: ``out_path`` holds something the policy does not let it replace.
    """
    from .garment import get_garment
    from .validate import open_stage

    avatar_path, out_path = Path(avatar_path), Path(out_path)
    policy = {"kind": "look", "force": force, "inputs": [avatar_path], "recognise": layer_kind}
    check_output_file(out_path, **policy)
    check_look_path(out_path)
    name = name or out_path.stem
    if not Sdf.Path.IsValidIdentifier(name):
        raise InputError(f"look name {name!r} is not a valid USD prim name; use letters, digits and _")
    groups = _by_slot(fitted)
    avatar = open_stage(avatar_path)
    avatar_root = avatar.GetDefaultPrim()
    if not avatar_root or not avatar_root.HasAPI(AVATAR_API):
        raise InputError(f"{str(avatar_path)!r} is not an avatar: its default prim has no {AVATAR_API}")
    skel = UsdSkel.Skeleton(avatar.GetPrimAtPath(avatar_root.GetPath().AppendPath("Character/Skeleton")))
    skeleton_joints = [str(j) for j in skel.GetJointsAttr().Get()] if skel else []
    asset_files = {k: Path(v) for k, v in (assets or {}).items()}
    for items in groups.values():
        for f in items:
            gid = f.garment.info.id
            if gid not in asset_files:
                asset_files[gid] = get_garment(gid, catalog)[1]
    # no file the look reads (the avatar's layers and textures, the garment assets) is replaced by it
    inputs = {p for source in [avatar_path, *asset_files.values()] for p in stage_dependencies(source)[0]}
    policy["inputs"] = sorted(inputs)
    check_output_file(out_path, **policy)
    # the fitted-garment layer beside it falls under the same policy (checked before anything is written)
    fitted_path = fitted_layer_path(out_path)
    check_output_file(fitted_path, kind="look", force=force, inputs=policy["inputs"], recognise=_fitted_layer_kind)
    out_dir = out_path.parent
    out_dir.mkdir(parents=True, exist_ok=True)

    fitted_layer = Sdf.Layer.CreateAnonymous(fitted_path.name)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.defaultPrim = name
    meta, source = layer.pseudoRoot, avatar.GetRootLayer().pseudoRoot
    meta.SetInfo("upAxis", UsdGeom.Tokens.y)
    meta.SetInfo("metersPerUnit", 1.0)
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode"):
        if source.HasInfo(key):  # the clips play in the look as in the avatar
            meta.SetInfo(key, source.GetInfo(key))
    root = Sdf.PrimSpec(layer, name, Sdf.SpecifierDef, "Xform")
    root.SetInfo("kind", Kind.Tokens.assembly)
    root.referenceList.Prepend(Sdf.Reference(_relative(avatar_path, out_dir)))
    figures: dict = {}
    slots = [s for s in LOOK_SLOTS if groups.get(s)]
    selection = {s: groups[s][0].garment.info.id for s in slots} | dict(default or {})
    colours = {k: tuple(float(v) for v in c) for k, c in (colours or {}).items()}
    for slot, gid in selection.items():
        if slot not in slots or (gid != NO_GARMENT and gid not in [f.garment.info.id for f in groups[slot]]):
            raise InputError(f"default {slot}={gid}: the look's {slot!r} variants are "
                             f"{', '.join([NO_GARMENT, *(f.garment.info.id for f in groups.get(slot, []))])}")
    for gid, c in colours.items():
        if len(c) != 3 or not all(0.0 <= v <= 1.0 for v in c):
            raise InputError(f"colour of {gid!r}: {c} is not linear RGB, three values in [0, 1]")
    root.SetInfo("variantSetNames", Sdf.StringListOp.Create(prependedItems=slots))
    for slot in slots:
        vset = Sdf.VariantSetSpec(root, slot)
        Sdf.VariantSpec(vset, NO_GARMENT)
        for f in groups[slot]:
            gid = f.garment.info.id
            variant = Sdf.VariantSpec(vset, gid).primSpec
            garments = _child(_child(variant, "Character"), "Garments")
            if slot == "full":
                for excluded in _EXCLUDED_BY_FULL:
                    _child(garments, excluded).SetInfo("active", False)
            slot_prim = _child(garments, slot, Sdf.SpecifierDef, "Xform")
            slot_prim.SetInfo("kind", Kind.Tokens.group)
            garment = _child(slot_prim, gid, Sdf.SpecifierDef)
            garment.SetInfo("kind", Kind.Tokens.component)
            # the fitted data (first: stronger) over the catalogue asset
            held = _child(_child(fitted_layer.pseudoRoot, slot), gid)
            garment.referenceList.prependedItems = [Sdf.Reference(f"./{fitted_path.name}", held.path),
                                                    Sdf.Reference(_relative(asset_files[gid], out_dir))]
            figures[gid] = {"slot": slot, **_author_fitted_cloth(_child(held, "Cloth"), f, skeleton_joints)}
            if f.figures.get("over_shoes"):  # its hems pushed out of the look's shoes
                figures[gid]["over_shoes"] = dict(f.figures["over_shoes"])
            if gid in colours:
                _author_tint(garment, colours[gid])
                figures[gid]["colour"] = [round(float(v), 4) for v in colours[gid]]
            lift = float(f.figures.get("floor_lift_m", 0.0) or 0.0)
            if lift > 0:  # shoes: their soles, not the bare feet, stand on the floor
                _author_lift(_child(variant, "Character"), lift)
                figures[gid]["floor_lift_m"] = round(lift, 5)
        root.variantSelections[slot] = selection[slot]
    keys = [c.key for items in groups.values() for f in items for c in f.correctives]
    keys = list({k.name: k for k in keys}.values())
    channels = 0
    if keys:  # the clips' weights are many time samples: crate data, referenced onto the root
        weights = Sdf.PrimSpec(fitted_layer, _POSE_WEIGHTS, Sdf.SpecifierOver)
        channels = _author_corrective_weights(fitted_layer, weights, avatar, keys)
        root.referenceList.Prepend(Sdf.Reference(f"./{fitted_path.name}", weights.path))
    from .avatar import vt_dictionary

    layer.customLayerData = vt_dictionary({"fiton": {**dict(record or {}), "step": "look",
                                                     "avatar": _relative(avatar_path, out_dir),
                                                     "default": {s: selection[s] for s in slots},
                                                     "poseCorrectiveChannels": channels,
                                                     "garments": figures}})
    fitted_layer.customLayerData = vt_dictionary({"fiton": {"step": _FITTED_STEP, "look": out_path.name}})
    for meta_layer in (fitted_layer,):  # Blender and other clients read units from whichever layer they open
        meta_layer.pseudoRoot.SetInfo("upAxis", UsdGeom.Tokens.y)
        meta_layer.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    with usd_write_errors(fitted_path), atomic_path(fitted_path) as tmp:
        if not fitted_layer.Export(str(tmp)):
            raise RunFailedError(f"USD could not write {str(fitted_path)!r}; nothing was replaced")
    atomic_write_text(out_path, layer.ExportToString(), **policy)
    log.info("wrote look %s with %d garments to %s", name, len(figures), out_path)
    return out_path


def _author_tint(garment: Sdf.PrimSpec, colour: tuple[float, float, float]) -> None:
    """Over the garment asset's fabric shader: ``diffuseColor`` = ``colour`` (linear RGB)."""
    shader = _child(_child(_child(garment, "Looks"), "Fabric"), "PreviewSurface")
    _attr(shader, "inputs:diffuseColor", Sdf.ValueTypeNames.Color3f, Gf.Vec3f(*colour))


def _author_lift(character: Sdf.PrimSpec, lift: float) -> None:
    """Raise the avatar's ``Character`` by ``lift`` metres (its shoes' soles on the floor, not its feet)."""
    _attr(character, "xformOp:translate:floorLift", Sdf.ValueTypeNames.Double3, Gf.Vec3d(0.0, lift, 0.0))
    _attr(character, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Vt.TokenArray(["xformOp:translate:floorLift"]),
          uniform=True)
