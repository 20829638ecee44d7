"""The head steps of an avatar asset, one layer each: cut, align, stitch, rig.

Over the body layer (the body with its own head), in build order (crate files
but ``align.usda``, see :data:`~fiton_usd.usd.avatar.CRATE_STEPS`):

- ``cut.usdc``: the body's ``Skin`` keeps only the faces below its neck loop,
  and of its ``primvars:st`` only the values those faces use;
  its own eyes are deactivated; ``Head`` (an Xform holding the head model's
  ``Skin`` and ``Eyes``, as the model gives them) appears.
- ``align.usda``: an ``xformOp:transform`` on ``Head`` places it on the neck;
  the method's figures ride along as the prim's ``customData``.
- ``stitch.usdc``: the merged ``Stitched`` mesh and the placed ``StitchedEyes``;
  the separate body skin and head are deactivated.
- ``rig.usdc``: the skeleton gains the head's jaw and eye joints, the stitched
  meshes their skin weights and expression blend shapes, every clip the
  expression weights, and the seam-test clips ``head_turn`` and ``neck_bend``.

Muting a layer shows the stage before that step.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from ..assemble import Avatar
from .avatar import (
    _author_clip,
    _author_geometry,
    _author_skinning,
    _set_layer_metadata,
    author_expression_weights,
    author_skeleton,
    compact_indexed,
    step_layer_name,
)

log = logging.getLogger(__name__)

__all__ = ["write_head_steps", "HEAD_STEPS"]

#: The layers, strongest first, as the root layer sublayers them (above the body layer).
HEAD_STEPS = ("rig", "stitch", "align", "cut")


def _paths(avatar: Avatar):
    character = Sdf.Path(f"/{avatar.name}/Character")
    body = character.AppendChild("Body")
    return character, body, body.AppendChild("Head")


def _finish(stage: Usd.Stage, step: str, figures: dict) -> dict:
    _set_layer_metadata(stage, step, figures)
    stage.GetRootLayer().Save()
    return figures


def _cut(path: Path, avatar: Avatar) -> dict:
    build = avatar.head
    stage = Usd.Stage.CreateNew(str(path))
    _, body, head = _paths(avatar)
    skin_path = body.AppendChild("Skin")
    if build.cut_part is not None:  # a plane cut made new vertices: the cut body replaces the skin
        _author_geometry(stage, skin_path, build.cut_part)
        _author_skinning(stage, skin_path, build.cut_part)
    else:  # an edge-loop cut: the same points, fewer faces
        skin = build.body.part("Skin")
        kept = build.kept_faces
        mesh = UsdGeom.Mesh(stage.OverridePrim(skin_path))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(kept), skin.faces.shape[1], np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(skin.faces[kept].astype(np.int32).ravel()))
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                     UsdGeom.Tokens.faceVarying)
        # the values the kept faces use, and no others (the cut faces' UVs go with them)
        uv, uv_indices = compact_indexed(skin.uv, skin.face_uv_indices[kept])
        st.Set(Vt.Vec2fArray.FromNumpy(uv))
        st.SetIndices(Vt.IntArray.FromNumpy(uv_indices))
    if any(p.name == "Eyes" for p in build.body.parts):  # the body's own eyes go with its head
        stage.OverridePrim(body.AppendChild("Eyes")).SetActive(False)
    UsdGeom.Xform.Define(stage, head)
    for part in build.head_parts:
        _author_geometry(stage, head.AppendChild(part.name), part)
    return _finish(stage, "cut", build.figures["cut"])


def _align(path: Path, avatar: Avatar) -> dict:
    build = avatar.head
    stage = Usd.Stage.CreateNew(str(path))
    _, _, head = _paths(avatar)
    xform = UsdGeom.Xform(stage.OverridePrim(head))
    # USD matrices act on row vectors: the transpose of the column-vector matrix
    xform.AddTransformOp().Set(Gf.Matrix4d(build.transform.T.tolist()))
    figures = {k: v for k, v in build.figures["align"].items() if isinstance(v, int | float | bool | str)}
    xform.GetPrim().SetCustomDataByKey("fiton:align", figures)
    return _finish(stage, "align", figures)


def _stitch(path: Path, avatar: Avatar) -> dict:
    stage = Usd.Stage.CreateNew(str(path))
    _, body, head = _paths(avatar)
    for part in avatar.parts:
        _author_geometry(stage, body.AppendChild(part.name), part)
    stage.OverridePrim(body.AppendChild("Skin")).SetActive(False)
    stage.OverridePrim(head).SetActive(False)
    return _finish(stage, "stitch", avatar.head.figures["stitch"])


def _rig(path: Path, avatar: Avatar) -> dict:
    build = avatar.head
    stage = Usd.Stage.CreateNew(str(path))
    character, body, _ = _paths(avatar)
    skel = UsdSkel.Skeleton(stage.OverridePrim(character.AppendChild("Skeleton")))
    joints, local = author_skeleton(skel, avatar)
    parents = np.asarray(avatar.parents)
    for part in avatar.parts:
        _author_skinning(stage, body.AppendChild(part.name), part)
    shapes = sorted({n for p in avatar.parts for n, o in p.blend_shapes.items() if np.abs(o).max() > 0})
    anims = character.AppendChild("Animations")
    root_joint = int(np.flatnonzero(parents < 0)[0])
    old = set(build.body.clips)
    for clip in avatar.clips.values():
        if clip.name in old:  # the body's clips keep their poses and gain the expression
            anim = UsdSkel.Animation(stage.OverridePrim(anims.AppendChild(clip.name)))
            author_expression_weights(anim, shapes, avatar.expression, float(clip.times[0]))
        else:
            _author_clip(stage, anims.AppendChild(clip.name), clip, joints, local, root_joint, shapes,
                         avatar.expression)
    root = stage.OverridePrim(f"/{avatar.name}")
    clip_set = root.GetVariantSets().AddVariantSet("clip")
    for name in avatar.clips:
        if name in old:
            continue
        clip_set.AddVariant(name)
        clip_set.SetVariantSelection(name)
        with clip_set.GetVariantEditContext():
            UsdSkel.BindingAPI(stage.OverridePrim(character.AppendChild("Skeleton"))).CreateAnimationSourceRel() \
                .SetTargets([anims.AppendChild(name)])
    if avatar.default_clip != build.body.default_clip:  # e.g. a build's photo clip: selected here
        clip_set.SetVariantSelection(avatar.default_clip)
    else:  # the body layer's selection stands
        clip_set.ClearVariantSelection()
    return _finish(stage, "rig", build.figures["rig"])


def write_head_steps(folder: Path, avatar: Avatar) -> dict[str, dict]:
    """Write ``cut``, ``align``, ``stitch`` and ``rig`` layers into ``folder``; their figures by step.

    File names by :func:`~fiton_usd.usd.avatar.step_layer_name` (``cut.usdc``, ``align.usda``, …).
    """
    writers = {"cut": _cut, "align": _align, "stitch": _stitch, "rig": _rig}
    return {step: writers[step](folder / step_layer_name(step), avatar) for step in reversed(HEAD_STEPS)}
