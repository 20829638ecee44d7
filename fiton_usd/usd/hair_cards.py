"""Hair cards in USD: a ``BasisCurves`` hair prim baked into a skinned card ``Mesh`` with a strand-alpha material.

For clients that draw no curves (ARKit's Quick Look and RealityKit: ``fiton package --arkit``).
:func:`bake_hair_cards` replaces, on a flattened stage (one layer), every ``BasisCurves`` prim
``…/<style>/Strands`` by::

    …/<style>/Cards        Mesh: the cards of :func:`fiton_usd.hair.cards.bake_cards` (one per guide
                           strand), quads, doubleSided, points (metres, the curves' space), normals
                           (vertex), primvars:st (vertex), primvars:displayColor (constant: the root
                           colour); UsdSkelBindingAPI as the curves had it: the same skel:joints and
                           skel:geomBindTransform (the skeleton bound on the SkelRoot skins it),
                           primvars:skel:jointIndices/jointWeights (vertex, the curves' elementSize)
    …/<style>/Looks/Cards  UsdPreviewSurface: diffuseColor from the texture's rgb, opacity from its
                           alpha, opacityThreshold (a cutout); UsdUVTexture (sRGB) reading primvars:st
                           through UsdPrimvarReader_float2

and writes the texture (RGBA PNG, straight alpha) into a folder next to the layer. The curves'
own viewer material (``Looks/Hair``, read from displayColor) goes with them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from ..errors import FitonError
from ..hair import constants as HC
from ..hair._types import HairColour, HairStrands, HairStyle
from ..hair.cards import HairCards, bake_cards, scalp_normals
from ..imageio import SOFTWARE_TAG, linear_to_srgb, srgb_to_linear
from .hair import GUIDE_PRIMVAR, read_style

log = logging.getLogger(__name__)

__all__ = ["BakedCards", "bake_hair_cards", "curves_strands", "author_cards", "write_card_texture", "CARDS_PRIM"]

#: The card mesh's name, beside the curves it replaces (``…/<style>/Strands``).
CARDS_PRIM = "Cards"
#: The cards' material, in the style's ``Looks`` scope.
_MATERIAL = "Cards"
#: UsdPreviewSurface roughness of the cards: rougher than the curves' viewer material (0.35), because a
#: flat card mirrors a whole sheet where a strand's highlight is a thin line (0.35 rendered them grey).
_CARD_ROUGHNESS = 0.6
#: Strands a grown style has per guide, to pick guides from curves that mark none (foreign curves).
_FALLBACK_GUIDE_EVERY = HC.CHILDREN_PER_GUIDE + 1


@dataclass(frozen=True)
class BakedCards:
    """One baked prim: the curves replaced, the card mesh, how many cards, the texture written."""

    curves: str
    mesh: str
    cards: int
    strands: int
    texture: str


def _matrix(m) -> np.ndarray:
    return np.asarray(m, dtype=np.float64).reshape(4, 4) if m is not None else np.eye(4)


def _apply(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ m[:3, :3] + m[3, :3]


def curves_strands(prim: Usd.Prim) -> HairStrands:
    """The strands a ``BasisCurves`` ``prim`` holds (its authored, rest-pose points), as :class:`HairStrands`.

    Joint indices are the prim's own (into its ``skel:joints``); colours are sRGB (displayColor is
    linear); a prim without ``primvars:fiton:guide`` takes every 12th strand as a guide; the style
    is its parent's FitOnHairAPI (else named after the parent).
    """
    curves = UsdGeom.BasisCurves(prim)
    code = Usd.TimeCode.Default()
    points = np.asarray(curves.GetPointsAttr().Get(code), dtype=np.float32)
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(code), dtype=np.int32)
    n = len(points)
    widths = curves.GetWidthsAttr().Get(code)
    widths = np.asarray(widths, dtype=np.float32) if widths is not None and len(widths) == n \
        else np.full(n, HC.ROOT_WIDTH_M, np.float32)
    display = curves.GetDisplayColorPrimvar()
    linear = np.asarray(display.ComputeFlattened(code), dtype=np.float32) if display and display.HasValue() \
        else np.empty((0, 3), np.float32)
    if len(linear) == len(counts):  # uniform: one per curve
        linear = np.repeat(linear, counts, axis=0)
    if len(linear) != n:
        linear = np.tile(srgb_to_linear(np.asarray(HairColour().display_srgb))[None], (n, 1))
    guide = UsdGeom.PrimvarsAPI(prim).GetPrimvar(GUIDE_PRIMVAR)
    guides = np.asarray(guide.Get(code), dtype=bool) if guide and guide.HasValue() else None
    if guides is None or guides.shape != counts.shape:
        guides = np.arange(len(counts)) % _FALLBACK_GUIDE_EVERY == 0
    binding = UsdSkel.BindingAPI(prim)
    ji_pv, jw_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    if ji_pv and ji_pv.HasValue() and jw_pv and jw_pv.HasValue():
        k = max(1, ji_pv.GetElementSize())
        ji = np.asarray(ji_pv.Get(code), dtype=np.int32).reshape(-1, k)
        jw = np.asarray(jw_pv.Get(code), dtype=np.float32).reshape(-1, k)
        if ji_pv.GetInterpolation() == UsdGeom.Tokens.constant:
            ji, jw = np.repeat(ji[:1], n, axis=0), np.repeat(jw[:1], n, axis=0)
    else:
        ji, jw = np.zeros((n, 1), np.int32), np.ones((n, 1), np.float32)
    style_colour = read_style(prim.GetParent())
    style, colour = style_colour if style_colour else (HairStyle(id=prim.GetParent().GetName()), HairColour())
    cubic = curves.GetTypeAttr().Get() == UsdGeom.Tokens.cubic
    return HairStrands(style=style, points=points, counts=counts, widths=widths,
                       colours=linear_to_srgb(linear), guides=guides, joint_indices=ji, joint_weights=jw,
                       basis="bspline" if cubic else "linear", colour=colour)


def _body_surface(stage: Usd.Stage, skip: set) -> tuple[np.ndarray, np.ndarray] | None:
    """Every mesh's rest points (skeleton space: ``skel:geomBindTransform`` applied) and triangles."""
    verts, tris, base = [], [], 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh) or str(prim.GetPath()) in skip:
            continue
        mesh = UsdGeom.Mesh(prim)
        pts = mesh.GetPointsAttr().Get()
        counts, flat = mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get()
        if not pts or not counts or flat is None:
            continue
        pts = _apply(_matrix(UsdSkel.BindingAPI(prim).GetGeomBindTransformAttr().Get()), np.asarray(pts, float))
        counts, flat = np.asarray(counts, np.int64), np.asarray(flat, np.int64)
        offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
        for k in range(1, int(counts.max()) - 1):  # fan triangles
            sel = offsets[counts > k + 1]
            tris.append(base + np.stack([flat[sel], flat[sel + k], flat[sel + k + 1]], axis=1))
        verts.append(pts)
        base += len(pts)
    if not verts:
        return None
    return np.concatenate(verts), np.concatenate(tris)


def write_card_texture(path: str | Path, texture: np.ndarray) -> Path:
    """Write a cards' ``(H, W, 4) uint8`` texture as an RGBA PNG with straight alpha (as PNG holds it).

    Raises:
        FitonError: the file cannot be written.
    """
    import OpenImageIO as oiio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w, c = texture.shape
    spec = oiio.ImageSpec(w, h, c, oiio.UINT8)
    spec.alpha_channel = 3
    spec.attribute("oiio:UnassociatedAlpha", 1)  # the colour is not premultiplied: write it as it is
    spec.attribute("oiio:ColorSpace", "sRGB")
    spec.attribute("Software", SOFTWARE_TAG)
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec) or not out.write_image(np.ascontiguousarray(texture)):
        raise FitonError(f"cannot write the hair cards' texture {str(path)!r}: {oiio.geterror()}")
    out.close()
    return path


def _author_material(stage: Usd.Stage, looks: Sdf.Path, texture_asset: str, root_linear) -> UsdShade.Material:
    UsdGeom.Scope.Define(stage, looks)
    mat = UsdShade.Material.Define(stage, looks.AppendChild(_MATERIAL))
    surface = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("StReader"))
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    st = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
    tex = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("StrandTexture"))
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture_asset))
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
    for wrap in ("wrapS", "wrapT"):
        tex.CreateInput(wrap, Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*map(float, root_linear), 1.0))
    rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    alpha = tex.CreateOutput("a", Sdf.ValueTypeNames.Float)
    surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    surface.CreateInput("opacity", Sdf.ValueTypeNames.Float).ConnectToSource(alpha)
    surface.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(HC.CARD_OPACITY_THRESHOLD)
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(_CARD_ROUGHNESS)
    mat.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    return mat


def author_cards(stage: Usd.Stage, curves_prim: Usd.Prim, cards: HairCards, texture_asset: str) -> UsdGeom.Mesh:
    """Define the card mesh beside ``curves_prim`` and its material (see the module docstring); return the mesh.

    The mesh takes the curves' skinning: ``skel:joints``, ``skel:geomBindTransform``, an authored
    ``skel:skeleton``, and ``cards.joint_indices`` / ``joint_weights`` as its influence primvars.
    """
    style_path = curves_prim.GetPath().GetParentPath()
    mesh = UsdGeom.Mesh.Define(stage, style_path.AppendChild(CARDS_PRIM))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(True)  # a card is seen from both sides
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(cards.points))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(cards.face_vertex_counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(cards.face_vertex_indices))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(cards.normals))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    lo, hi = cards.points.min(axis=0), cards.points.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    primvars = UsdGeom.PrimvarsAPI(mesh)
    primvars.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex).Set(
        Vt.Vec2fArray.FromNumpy(cards.st))
    root_linear = srgb_to_linear(cards.texture[:8, :, :3].reshape(-1, 3).mean(axis=0) / 255.0)
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, root_linear))]))
    source = UsdSkel.BindingAPI(curves_prim)
    joints = source.GetJointsAttr().Get()
    if joints:
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateJointsAttr(joints)
        k = cards.joint_indices.shape[1]
        binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(cards.joint_indices.ravel()))
        binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(cards.joint_weights.ravel()))
        binding.CreateGeomBindTransformAttr(source.GetGeomBindTransformAttr().Get() or Gf.Matrix4d(1.0))
        targets = source.GetSkeletonRel().GetTargets()
        if targets:
            binding.CreateSkeletonRel().SetTargets(targets)
    material = _author_material(stage, style_path.AppendChild("Looks"), texture_asset, root_linear)
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return mesh


def bake_hair_cards(stage: Usd.Stage, texture_folder: str | Path, *, seed: int = 0) -> list[BakedCards]:
    """Replace every ``BasisCurves`` prim of ``stage`` (one flattened layer, edited in place) by its cards.

    Each prim's texture is ``texture_folder/hair_<style>.png``, referenced by its absolute path
    (a packager localises it). Roots take the normals of the stage's meshes (the body) where
    there are meshes, else of a sphere through the roots.

    Returns:
        one :class:`BakedCards` per prim replaced, in stage order.
    """
    prims = [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    if not prims:
        return []
    body = _body_surface(stage, skip=set())
    folder = Path(texture_folder)
    baked, names = [], set()
    for prim in prims:
        strands = curves_strands(prim)
        normals = None
        if body is not None:
            bind = _matrix(UsdSkel.BindingAPI(prim).GetGeomBindTransformAttr().Get())
            roots = _apply(bind, strands.roots[strands.guides].astype(np.float64)) if strands.guides.any() else None
            if roots is not None:
                normals = scalp_normals(roots, *body) @ np.linalg.inv(bind[:3, :3])
        cards = bake_cards(strands, root_normals=normals, seed=seed)
        name = f"hair_{strands.style.id}"
        while name in names:
            name += "_"
        names.add(name)
        texture = write_card_texture(folder / f"{name}.png", cards.texture)
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        mesh = author_cards(stage, prim, cards, str(texture.resolve()))
        path = str(prim.GetPath())
        stage.RemovePrim(prim.GetPath())
        if bound and bound.GetPath().HasPrefix(prim.GetPath().GetParentPath()) and \
                bound.GetPath() != mesh.GetPrim().GetPath():
            stage.RemovePrim(bound.GetPath())  # the curves' own viewer material, bound to nothing now
        baked.append(BakedCards(curves=path, mesh=str(mesh.GetPath()), cards=cards.num_cards,
                                strands=strands.num_strands, texture=texture.name))
        log.info("baked <%s> (%d strands) into <%s>: %d cards, %s", path, strands.num_strands, mesh.GetPath(),
                 cards.num_cards, texture.name)
    return baked
