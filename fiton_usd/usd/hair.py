"""Hair as USD: strands as skinned ``BasisCurves``, the avatar's ``hair`` build step and variant set, catalogue assets.

A style (hair, brows or lashes) is one prim, the same in a catalogue asset and in an avatar::

    <id>                  Xform, kind component, FitOnHairAPI (id, kind, length, volume, tied,
                          coverage, source; eumelanin, pheomelanin, roughness: the hair BSDF's)
      Strands             BasisCurves: type cubic, basis bspline, wrap pinned (the curve starts on its
                          root, at the scalp) — or type linear; curveVertexCounts, points (metres),
                          widths (vertex, metres), primvars:displayColor (vertex: the root-to-tip
                          gradient, linear RGB), primvars:fiton:guide (uniform bool: the guide
                          strands; the others are interpolated children); in an avatar also
                          UsdSkelBindingAPI, skel:joints (the joints this prim uses, its own order),
                          primvars:skel:jointIndices/jointWeights (vertex, elementSize K),
                          primvars:skel:geomBindTransform (identity)
      Looks/Hair          UsdPreviewSurface for viewers: diffuseColor read from displayColor

The avatar's hair is the build step ``hair`` (``hair.usdc``, a crate file: heavy arrays), the
strongest sublayer of the avatar's root layer. It composes to::

    /NAME                 variant set "hair": "none" plus one variant per style grown for this body
      Character/Hair      Xform, kind group (inside the SkelRoot: the skeleton bound there skins it)
        <id>              the selected style (a "hair" variant), see above
        <brows id>, …     eyebrows and eyelashes: outside the variant set, always shown

Muting ``hair.usdc`` shows the bald avatar (the variant set goes with the layer). Switch styles
in a session layer (``fiton render --variant hair=bob01``). The strands' points are in skeleton
space, the body's rest pose: UsdSkel moves them with every clip.

A catalogue asset is ``CATALOG/hair/<id>/<id>.usda`` (text: metadata, the prim, FitOnHairAPI,
the material) over ``<id>.data.usdc`` (crate: the strands grown on the template body, shape zero,
rest pose, no skinning); ``fiton hair build`` writes it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from ..errors import InputError
from ..hair._types import HairCap, HairColour, HairStrands, HairStyle
from ..imageio import srgb_to_linear
from ._schemas import HAIR_API
from .avatar import compact_indexed

log = logging.getLogger(__name__)

__all__ = ["HAIR_STEP", "HAIR_VARIANT_SET", "NO_HAIR", "HairCurves", "author_style", "write_hair_layer",
           "read_style", "read_hair_curves", "write_hair_asset", "hair_asset_path", "check_strands",
           "GUIDE_PRIMVAR", "HAIR_ASSET_KIND", "hair_asset_kind"]

#: The build step (and layer stem) holding the avatar's hair.
HAIR_STEP = "hair"
#: The variant set on the avatar root that chooses the hairstyle.
HAIR_VARIANT_SET = "hair"
#: The variant of the ``hair`` set that shows no hair.
NO_HAIR = "none"
#: The primvar that marks guide strands (uniform: one value per curve).
GUIDE_PRIMVAR = "fiton:guide"
#: UsdPreviewSurface roughness of hair for viewers (a glossy fibre; the renderer uses the hair BSDF).
_VIEWER_ROUGHNESS = 0.35
#: The scalp cap is matt: dense roots scatter, they do not shine.
_CAP_ROUGHNESS = 0.8
_BASES = ("bspline", "linear")


# ---------------------------------------------------------------------------------- checks
def check_strands(strands: HairStrands, *, num_joints: int | None = None) -> None:
    """Refuse strands whose arrays disagree (the message names the style and the array).

    Raises:
        InputError: shapes that do not match ``points``/``counts``, a basis not ``bspline`` or
            ``linear``, too few points per strand for the basis, joints outside the skeleton.
    """
    sid = strands.style.id
    points = np.asarray(strands.points)
    counts = np.asarray(strands.counts)
    n = len(points)
    if points.ndim != 2 or points.shape[1] != 3 or not n:
        raise InputError(f"hair {sid!r}: points have shape {points.shape}, expected (N, 3)")
    if counts.ndim != 1 or not len(counts) or int(counts.sum()) != n:
        raise InputError(f"hair {sid!r}: counts (curveVertexCounts) sum to {int(counts.sum())}, "
                         f"not the {n} points")
    if strands.basis not in _BASES:
        raise InputError(f"hair {sid!r}: basis {strands.basis!r} is not one of {', '.join(_BASES)}")
    least = 4 if strands.basis == "bspline" else 2
    if counts.min() < least:
        raise InputError(f"hair {sid!r}: a {strands.basis} strand needs at least {least} control points; "
                         f"the shortest has {int(counts.min())}")
    for name, expected in (("widths", (n,)), ("colours", (n, 3)), ("guides", (len(counts),))):
        shape = np.shape(getattr(strands, name))
        if shape != expected:
            raise InputError(f"hair {sid!r}: {name} has shape {shape}, expected {expected}")
    ji, jw = np.asarray(strands.joint_indices), np.asarray(strands.joint_weights)
    if ji.shape != jw.shape or ji.ndim != 2 or len(ji) != n:
        raise InputError(f"hair {sid!r}: joint_indices {ji.shape} and joint_weights {jw.shape} must both be "
                         f"({n}, K)")
    if num_joints is not None and ji.size and (ji.min() < 0 or ji.max() >= num_joints):
        raise InputError(f"hair {sid!r}: joint indices {int(ji.min())}..{int(ji.max())} lie outside the "
                         f"skeleton's 0..{num_joints - 1}")


# --------------------------------------------------------------------------------- authoring
def _extent(points: np.ndarray, widths: np.ndarray) -> Vt.Vec3fArray:
    pad = float(np.max(widths)) * 0.5 if len(widths) else 0.0
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    return Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))])


def _set_api(prim: Usd.Prim, style: HairStyle, colour: HairColour) -> None:
    prim.ApplyAPI(HAIR_API)
    values = {"id": style.id, "kind": style.kind, "length": style.length, "volume": style.volume,
              "tied": bool(style.tied), "coverage": float(style.coverage), "source": style.source,
              "eumelanin": float(colour.eumelanin), "pheomelanin": float(colour.pheomelanin),
              "roughness": float(colour.roughness)}
    for key, value in values.items():
        prim.GetAttribute(f"fiton:hair:{key}").Set(value)


def _author_material(stage: Usd.Stage, style_path: Sdf.Path, colour: HairColour) -> UsdShade.Material:
    looks = UsdGeom.Scope.Define(stage, style_path.AppendChild("Looks"))
    mat = UsdShade.Material.Define(stage, looks.GetPath().AppendChild("Hair"))
    surface = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("DisplayColorReader"))
    reader.CreateIdAttr("UsdPrimvarReader_float3")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("displayColor")
    fallback = srgb_to_linear(np.asarray(colour.display_srgb, dtype=np.float64))
    reader.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(*map(float, fallback)))
    result = reader.CreateOutput("result", Sdf.ValueTypeNames.Float3)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(result)
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(_VIEWER_ROUGHNESS)
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    return mat


def _author_skinning(curves: UsdGeom.Gprim, strands: HairStrands, joint_names: Sequence[str],
                     skeleton_joints: Sequence[str]) -> dict:
    """skel:joints (the joints used, skeleton order), joint influences and geomBindTransform on ``curves``
    (the strands, or their cap: ``strands`` need only ``style``, ``joint_indices`` and ``joint_weights``)."""
    sid = strands.style.id
    by_name = {p.rsplit("/", 1)[-1]: p for p in skeleton_joints}
    indices = np.asarray(strands.joint_indices, dtype=np.int64)
    weights = np.asarray(strands.joint_weights, dtype=np.float32)
    used = np.unique(indices[weights > 0]) if np.any(weights > 0) else np.unique(indices)
    missing = [joint_names[i] for i in used if joint_names[i] not in by_name]
    if missing:
        raise InputError(f"hair {sid!r}: joints {missing[:5]} are not in the avatar's skeleton")
    order = sorted(range(len(used)), key=lambda k: list(skeleton_joints).index(by_name[joint_names[used[k]]]))
    used = used[order]
    remap = np.zeros(int(indices.max()) + 1, dtype=np.int32)
    remap[used] = np.arange(len(used), dtype=np.int32)
    local = np.where(weights > 0, remap[indices], 0).astype(np.int32)
    k = indices.shape[1]
    binding = UsdSkel.BindingAPI.Apply(curves.GetPrim())
    binding.CreateJointsAttr(Vt.TokenArray([by_name[joint_names[i]] for i in used]))
    binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(local.ravel()))
    binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(weights.ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    return {"joints": [joint_names[i] for i in used], "influences": int(k)}


def author_style(stage: Usd.Stage, path: str | Sdf.Path, strands: HairStrands, *,
                 joint_names: Sequence[str] | None = None, skeleton_joints: Sequence[str] | None = None) -> dict:
    """Define the style prim ``path`` holding ``strands`` (see the module docstring); return its figures.

    Args:
        stage: the stage (or its current edit target, e.g. a variant) to author in.
        path: the style prim, named after the style id.
        strands: the strands, in the body's rest pose (metres, skeleton space).
        joint_names: the body's joint names that ``strands.joint_indices`` index; with
            ``skeleton_joints`` (the Skeleton's joint paths) the strands are skinned.

    Raises:
        InputError: inconsistent strands (:func:`check_strands`) or joints not in the skeleton.
    """
    check_strands(strands, num_joints=None if joint_names is None else len(joint_names))
    path = Sdf.Path(str(path))
    style, colour = strands.style, strands.colour
    xform = UsdGeom.Xform.Define(stage, path)
    Usd.ModelAPI(xform).SetKind(Kind.Tokens.component)
    _set_api(xform.GetPrim(), style, colour)
    points = np.asarray(strands.points, dtype=np.float32)
    widths = np.asarray(strands.widths, dtype=np.float32)
    curves = UsdGeom.BasisCurves.Define(stage, path.AppendChild("Strands"))
    if strands.basis == "bspline":
        curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
        curves.CreateBasisAttr(UsdGeom.Tokens.bspline)
        curves.CreateWrapAttr(UsdGeom.Tokens.pinned)  # a pinned curve starts at its first point: the root
    else:
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(strands.counts, dtype=np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    curves.CreateExtentAttr(_extent(points, widths))
    linear = srgb_to_linear(np.clip(np.asarray(strands.colours, dtype=np.float64), 0.0, 1.0)).astype(np.float32)
    # indexed: a gradient repeats its few colours over many strands
    values, indices = compact_indexed(linear, np.arange(len(linear)))
    display = curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
    display.Set(Vt.Vec3fArray.FromNumpy(values))
    display.SetIndices(Vt.IntArray.FromNumpy(indices))
    guide = UsdGeom.PrimvarsAPI(curves).CreatePrimvar(GUIDE_PRIMVAR, Sdf.ValueTypeNames.BoolArray,
                                                       UsdGeom.Tokens.uniform)
    guide.Set(Vt.BoolArray([bool(g) for g in np.asarray(strands.guides)]))
    material = _author_material(stage, path, colour)
    UsdShade.MaterialBindingAPI.Apply(curves.GetPrim()).Bind(material)
    figures = {"strands": strands.num_strands, "guides": int(np.count_nonzero(strands.guides)),
               "points": int(len(points)), "basis": strands.basis}
    skinned = joint_names is not None and skeleton_joints is not None
    if skinned:
        figures.update(_author_skinning(curves, strands, joint_names, skeleton_joints))
    if strands.cap is not None:
        cap = _author_cap(stage, path, strands.cap, colour)
        figures["cap_triangles"] = int(len(strands.cap.triangles))
        if skinned:
            _author_skinning(cap, SimpleNamespace(style=style, joint_indices=strands.cap.joint_indices,
                                                  joint_weights=strands.cap.joint_weights),
                             joint_names, skeleton_joints)
    return figures


def _author_cap(stage: Usd.Stage, style_path: Sdf.Path, cap: HairCap, colour: HairColour) -> UsdGeom.Mesh:
    """The style's scalp cap (:mod:`fiton_usd.hair.cap`): a triangle mesh ``Cap`` in the hair's albedo."""
    mesh = UsdGeom.Mesh.Define(stage, style_path.AppendChild("Cap"))
    points = np.asarray(cap.points, dtype=np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(cap.triangles), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(cap.triangles, dtype=np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(cap.normals, dtype=np.float32)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateExtentAttr(_extent(points, np.zeros(1)))
    albedo = srgb_to_linear(np.asarray(colour.display_srgb, dtype=np.float64))
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, albedo))]))
    looks = style_path.AppendChild("Looks")
    mat = UsdShade.Material.Define(stage, looks.AppendChild("Cap"))
    surface = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*map(float, albedo)))
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(_CAP_ROUGHNESS)
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
    return mesh


def write_hair_layer(path: str | Path, avatar_name: str, styles: Mapping[str, HairStrands], *,
                     joint_names: Sequence[str], skeleton_joints: Sequence[str],
                     selection: str | None = None) -> dict:
    """Write the avatar's ``hair`` build-step layer at ``path`` (see the module docstring); return its figures.

    Args:
        path: the layer file (``hair.usdc`` in the avatar folder).
        avatar_name: the avatar's root prim name.
        styles: style id → strands grown on this body. Styles of kind ``hair`` become variants of
            the ``hair`` variant set; ``eyebrows`` and ``eyelashes`` are always shown.
        joint_names: the body's joint names (what the strands' ``joint_indices`` index).
        skeleton_joints: the Skeleton's joint paths (``Root/pelvis/…``), in skeleton order.
        selection: the ``hair`` variant selected in the layer (default: the first hair style,
            ``none`` when there is none).

    Raises:
        InputError: a style id that is not a prim name or is ``none``, a selection that is not
            a style, or inconsistent strands.
    """
    from .avatar import _set_layer_metadata

    hair_ids = [sid for sid, s in styles.items() if s.style.kind == "hair"]
    for sid, strands in styles.items():
        if not Sdf.Path.IsValidIdentifier(sid) or sid == NO_HAIR:
            raise InputError(f"hair style id {sid!r} is not a valid variant and prim name (letters, digits, _; "
                             f"{NO_HAIR!r} is reserved)")
        if strands.style.id != sid:
            raise InputError(f"hair style {sid!r}: its strands are of style {strands.style.id!r}")
        check_strands(strands, num_joints=len(joint_names))
    selection = selection or (hair_ids[0] if hair_ids else NO_HAIR)
    if selection != NO_HAIR and selection not in hair_ids:
        raise InputError(f"hair selection {selection!r} is not one of the styles written: "
                         f"{', '.join([NO_HAIR, *hair_ids])}")
    stage = Usd.Stage.CreateNew(str(path))
    root = stage.OverridePrim(f"/{avatar_name}")
    hair_path = Sdf.Path(f"/{avatar_name}/Character/Hair")

    def hair_group():
        group = UsdGeom.Xform.Define(stage, hair_path)
        Usd.ModelAPI(group).SetKind(Kind.Tokens.group)

    figures: dict = {"styles": {}, "selection": selection}
    stage.OverridePrim(hair_path.GetParentPath())
    hair_group()
    for sid, strands in styles.items():  # brows and lashes: always there
        if strands.style.kind != "hair":
            figures["styles"][sid] = author_style(stage, hair_path.AppendChild(sid), strands,
                                                  joint_names=joint_names, skeleton_joints=skeleton_joints)
    vset = root.GetVariantSets().AddVariantSet(HAIR_VARIANT_SET)
    vset.AddVariant(NO_HAIR)
    for sid in hair_ids:
        vset.AddVariant(sid)
        vset.SetVariantSelection(sid)
        with vset.GetVariantEditContext():
            hair_group()
            figures["styles"][sid] = author_style(stage, hair_path.AppendChild(sid), styles[sid],
                                                  joint_names=joint_names, skeleton_joints=skeleton_joints)
    vset.SetVariantSelection(selection)
    _ancestors_as_overs(stage.GetRootLayer())
    _set_layer_metadata(stage, HAIR_STEP, figures)
    stage.GetRootLayer().Save()
    log.info("wrote hair layer %s: styles %s, selected %s", path, ", ".join(styles) or "none", selection)
    return figures


def _ancestors_as_overs(layer: Sdf.Layer) -> None:
    """Typeless ``def`` specs (the ancestors Define made: the avatar root, Character) become ``over``:
    the layer adds to prims the body layer defines, it does not define them."""
    def visit(path):
        spec = layer.GetObjectAtPath(path)
        if isinstance(spec, Sdf.PrimSpec) and spec.specifier == Sdf.SpecifierDef and not spec.typeName:
            spec.specifier = Sdf.SpecifierOver

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)


# ----------------------------------------------------------------------------------- reading
def read_style(prim: Usd.Prim) -> tuple[HairStyle, HairColour] | None:
    """The style and colour a FitOnHairAPI prim records (None when ``prim`` has none)."""
    if not prim or not prim.HasAPI(HAIR_API):
        return None

    def get(key):
        return prim.GetAttribute(f"fiton:hair:{key}").Get()

    style = HairStyle(id=str(get("id")), kind=str(get("kind")), length=str(get("length")),
                      volume=str(get("volume")), tied=bool(get("tied")), coverage=float(get("coverage")),
                      source=str(get("source")))
    colour = HairColour(eumelanin=float(get("eumelanin")), pheomelanin=float(get("pheomelanin")),
                        roughness=float(get("roughness")))
    return style, colour


@dataclass
class HairCurves:
    """A BasisCurves prim posed at a time code, ready for a renderer.

    Attributes:
        path: the prim path.
        points: ``(N, 3) float32`` world-space control points, metres.
        counts: ``(S,)`` control points per curve.
        widths: ``(N,) float32`` metres, per control point.
        colours: ``(N, 3) float32`` linear RGB (displayColor), per control point.
        basis: ``bspline`` (cubic) or ``linear``.
        pinned: a cubic curve that starts and ends on its end points (USD's ``wrap = pinned``).
        colour: the hair BSDF's colour (the style's FitOnHairAPI), or None for foreign curves.
    """

    path: str
    points: np.ndarray
    counts: np.ndarray
    widths: np.ndarray
    colours: np.ndarray
    basis: str
    pinned: bool
    colour: HairColour | None


def _per_point(values, interpolation: str, counts: np.ndarray, n: int, default) -> np.ndarray:
    """A primvar's values spread to one per control point (constant, uniform or vertex)."""
    values = np.asarray(values if values is not None else default, dtype=np.float32)
    if interpolation == UsdGeom.Tokens.constant or len(values) == 1:
        return np.repeat(values[:1], n, axis=0)
    if interpolation == UsdGeom.Tokens.uniform and len(values) == len(counts):
        return np.repeat(values, counts, axis=0)
    if len(values) == n:
        return values
    return np.repeat(np.asarray(default, dtype=np.float32)[:1], n, axis=0)


def read_hair_curves(stage: Usd.Stage, time=None) -> list[HairCurves]:
    """Every visible, rendered ``BasisCurves`` prim of ``stage`` at ``time``, skinned by UsdSkel, world space.

    Raises:
        InputError: a skinned curves prim that UsdSkel cannot skin (the message names it).
    """
    from .skel import skinned_points

    code = Usd.TimeCode.Default() if time is None else (time if isinstance(time, Usd.TimeCode) else Usd.TimeCode(time))
    posed = skinned_points(stage, code, schema=UsdGeom.BasisCurves)
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        img = UsdGeom.Imageable(prim)
        if img.ComputeVisibility(code) == UsdGeom.Tokens.invisible or \
                img.ComputePurpose() not in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render):
            continue
        curves = UsdGeom.BasisCurves(prim)
        pts = posed.get(str(prim.GetPath()))  # skinned, or carried by its own transform
        if pts is None:
            continue
        counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(code), dtype=np.int64)
        n = len(pts)
        widths = _per_point(curves.GetWidthsAttr().Get(code), curves.GetWidthsInterpolation(), counts, n, [1e-4])
        display = curves.GetDisplayColorPrimvar()
        colours = _per_point(display.ComputeFlattened(code) if display and display.HasValue() else None,
                             display.GetInterpolation() if display else UsdGeom.Tokens.constant, counts, n,
                             [[0.05, 0.035, 0.025]])
        cubic = curves.GetTypeAttr().Get() == UsdGeom.Tokens.cubic
        basis = curves.GetBasisAttr().Get() if cubic else "linear"
        if cubic and basis != UsdGeom.Tokens.bspline:
            log.warning("<%s>: cubic basis %r is drawn as a B-spline", prim.GetPath(), basis)
        style = None
        parent = prim.GetParent()
        while parent and not parent.IsPseudoRoot() and style is None:
            style = read_style(parent)
            parent = parent.GetParent()
        out.append(HairCurves(path=str(prim.GetPath()), points=pts.astype(np.float32), counts=counts,
                              widths=widths.astype(np.float32), colours=colours.astype(np.float32),
                              basis="bspline" if cubic else "linear",
                              pinned=cubic and curves.GetWrapAttr().Get() == UsdGeom.Tokens.pinned,
                              colour=style[1] if style else None))
    return out


# ------------------------------------------------------------------------------- catalogue assets
def hair_asset_path(hair_folder: str | Path, style_id: str) -> Path:
    """``HAIR/<id>/<id>.usda``: where a catalogue style's asset lives (``HAIR``: ``catalog/hair``)."""
    return Path(hair_folder) / style_id / f"{style_id}.usda"


#: What :func:`hair_asset_kind` calls a hair asset's layers (the output policy's kind).
HAIR_ASSET_KIND = "hair asset"


def hair_asset_kind(path: str | Path) -> str | None:
    """``"hair asset"`` when ``path`` is a layer of a hair asset fiton wrote, else None (for the output policy)."""
    from pxr import Tf

    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
    except Tf.ErrorException:
        return None
    record = dict(layer.customLayerData or {}).get("fiton") if layer is not None else None
    return HAIR_ASSET_KIND if record is not None and "hair" in dict(record) else None


def write_hair_asset(strands: HairStrands, out: str | Path, *, force: bool = False) -> Path:
    """Write the catalogue asset of ``strands`` (grown on the template body): ``out`` over ``<id>.data.usdc``.

    ``out`` is the root layer (``…/<id>/<id>.usda``); the data layer is written beside it.
    Both are written atomically, by the output policy (:mod:`fiton_usd._atomic`): a hair asset
    fiton wrote is replaced, anything else only with ``force``.

    Raises:
        InputError: inconsistent strands, or ``out`` not named ``<id>.usda``.
        OutputConflictError: the policy refuses ``out`` or its data layer (nothing is written).
    """
    from .._atomic import atomic_path, atomic_write_text, check_output_file
    from .avatar import vt_dictionary
    from .outputs import usd_write_errors

    out = Path(out)
    sid = strands.style.id
    if out.name != f"{sid}.usda":
        raise InputError(f"hair asset {str(out)!r}: a style's asset is named after it, {sid}.usda")
    data_name = f"{sid}.data.usdc"
    policy = {"kind": HAIR_ASSET_KIND, "force": force, "recognise": hair_asset_kind}
    for path in (out, out.with_name(data_name)):
        check_output_file(path, **policy)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = Usd.Stage.CreateInMemory(data_name)
    UsdGeom.SetStageUpAxis(data, UsdGeom.Tokens.y)  # a user may open the data layer alone, too
    UsdGeom.SetStageMetersPerUnit(data, 1.0)
    author_style(data, f"/{sid}", strands)
    data.GetRootLayer().customLayerData = vt_dictionary({"fiton": {"hair": sid, "step": "hairData"}})
    root = Usd.Stage.CreateInMemory(f"{sid}.usda")
    layer = root.GetRootLayer()
    layer.subLayerPaths = [f"./{data_name}"]
    UsdGeom.SetStageUpAxis(root, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(root, 1.0)
    layer.defaultPrim = sid
    layer.customLayerData = vt_dictionary({"fiton": {"hair": sid}})
    # the readable root: the prim, its kind and FitOnHairAPI values (the data layer has them too)
    over = root.DefinePrim(f"/{sid}", "Xform")
    Usd.ModelAPI(over).SetKind(Kind.Tokens.component)
    _set_api(over, strands.style, strands.colour)
    with usd_write_errors(out), atomic_path(out.with_name(data_name)) as tmp:
        data.GetRootLayer().Export(str(tmp))
    atomic_write_text(out, layer.ExportToString())
    log.info("wrote hair asset %s (%d strands)", out, strands.num_strands)
    return out
