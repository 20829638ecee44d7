"""Reading posed geometry back from a stage with UsdSkel's own skinning.

``skinned_points`` gives what usdview would draw at a time code: every mesh
bound under a ``SkelRoot`` deformed by its blend shapes and skinned by UsdSkel
(``UsdSkelBlendShapeQuery``, ``UsdSkelSkinningQuery``), in world space; meshes
outside a SkelRoot are returned with their own transform.
"""

from __future__ import annotations

import logging

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["skinned_points", "skel_roots", "clip_key_poses"]


def skel_roots(stage: Usd.Stage) -> list[Usd.Prim]:
    """Every ``SkelRoot`` prim of the composed stage."""
    return [p for p in stage.Traverse() if p.IsA(UsdSkel.Root)]


def _world(prim: Usd.Prim, time: Usd.TimeCode) -> np.ndarray:
    m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time) if prim.IsA(UsdGeom.Xformable) \
        else None
    return np.eye(4) if m is None else np.array(m, dtype=np.float64)


def _apply(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    # USD matrices act on row vectors: p' = p M
    return points @ m[:3, :3] + m[3, :3]


def _apply_blend_shapes(target, anim_query, points, time) -> None:
    """Deform ``points`` in place by the animation's blend-shape weights (before skinning)."""
    weights = anim_query.ComputeBlendShapeWeights(time)
    if not weights:
        return
    mesh_weights = target.GetBlendShapeMapper().Remap(weights)
    query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(target.GetPrim()))
    sub_weights, blend_indices, sub_indices = query.ComputeSubShapeWeights(mesh_weights)
    query.ComputeDeformedPoints(sub_weights, blend_indices, sub_indices,
                                query.ComputeBlendShapePointIndices(), query.ComputeSubShapePointOffsets(), points)


def skinned_points(stage: Usd.Stage, time: float | Usd.TimeCode | None = None, *,
                   schema=UsdGeom.Mesh) -> dict[str, np.ndarray]:
    """World-space points ``(V, 3) float64`` of every ``schema`` prim at ``time`` (default: the default time).

    Keyed by prim path. ``schema`` is ``UsdGeom.Mesh`` (blend shapes applied before
    skinning) or ``UsdGeom.BasisCurves`` (hair strands: their control points).

    Raises:
        InputError: a skinned prim fails to skin (broken binding); the message
            names the prim.
    """
    if time is None:
        time = Usd.TimeCode.Default()
    time = time if isinstance(time, Usd.TimeCode) else Usd.TimeCode(time)
    out: dict[str, np.ndarray] = {}
    cache = UsdSkel.Cache()
    skinned = set()
    for root_prim in skel_roots(stage):
        root = UsdSkel.Root(root_prim)
        cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skel_query = cache.GetSkelQuery(binding.GetSkeleton())
            transforms = skel_query.ComputeSkinningTransforms(time)
            skel_world = _world(binding.GetSkeleton().GetPrim(), time)
            for target in binding.GetSkinningTargets():
                prim = target.GetPrim()
                if not prim.IsA(schema) or not target.HasJointInfluences():
                    continue  # unskinned prims under the SkelRoot are drawn with their own transform
                points = UsdGeom.PointBased(prim).GetPointsAttr().Get(time)
                if points is None:
                    raise InputError(f"<{prim.GetPath()}> has no points")
                if target.HasBlendShapes() and skel_query.GetAnimQuery():
                    _apply_blend_shapes(target, skel_query.GetAnimQuery(), points, time)
                if not target.ComputeSkinnedPoints(transforms, points, time):
                    raise InputError(f"<{prim.GetPath()}>: UsdSkel could not skin the {prim.GetTypeName()}; "
                                     "check its joint indices, weights and skeleton binding")
                out[str(prim.GetPath())] = _apply(skel_world, np.asarray(points, dtype=np.float64))
                skinned.add(prim.GetPath())
    for prim in stage.Traverse():
        if prim.IsA(schema) and prim.GetPath() not in skinned:
            pts = UsdGeom.PointBased(prim).GetPointsAttr().Get(time)
            if pts is not None:
                out[str(prim.GetPath())] = _apply(_world(prim, time), np.asarray(pts, dtype=np.float64))
    return out


def clip_key_poses(avatar_path, skin_path: str | None = None, *, step: int | None = None,
                   skip: tuple[str, ...] = ("rest",)):
    """The key poses of every clip of an avatar, as UsdSkel computes them (for pose correctives).

    Args:
        avatar_path: the avatar's root layer.
        skin_path: the skin mesh whose posed points each key holds (default: the one
            :func:`fiton_usd.usd.look.read_body` reads).
        step: frames between keys (default :data:`fiton_usd.garments.correctives.KEY_STEP_FRAMES`).
        skip: clips left out (``rest`` is the bind pose the garments were fitted in).

    Returns:
        ``[KeyPose]`` (:class:`fiton_usd.garments.correctives.KeyPose`): per clip of the
        ``clip`` variant set, its key frames (``key_frames`` of its joint rotations' time
        samples; one pose, time None, for a clip without samples), with the skinning
        transforms in skeleton order and the skin's points in skeleton space.

    Raises:
        InputError: not an avatar (no ``clip`` variant set, no skeleton).
    """
    from ..garments.correctives import KEY_STEP_FRAMES, KeyPose, key_frames
    from .look import skin_mesh_path
    from .validate import open_stage

    stage = open_stage(avatar_path)
    root = stage.GetDefaultPrim()
    if not root or not root.GetVariantSets().HasVariantSet("clip"):
        raise InputError(f"{str(avatar_path)!r} has no clip variant set: it is not an avatar")
    skin_path = skin_path or skin_mesh_path(stage)
    clip_set = root.GetVariantSets().GetVariantSet("clip")
    clips = [c for c in clip_set.GetVariantNames() if c not in skip]
    out = []
    for clip in clips:
        with Usd.EditContext(stage, stage.GetSessionLayer()):  # one stage: the clip switched in its session layer
            clip_set.SetVariantSelection(clip)
        cache = UsdSkel.Cache()
        skel_root = UsdSkel.Root(stage.GetPrimAtPath(skin_path).GetParent())
        while skel_root.GetPrim() and not skel_root.GetPrim().IsA(UsdSkel.Root):
            skel_root = UsdSkel.Root(skel_root.GetPrim().GetParent())
        cache.Populate(skel_root, Usd.PrimDefaultPredicate)
        bindings = cache.ComputeSkelBindings(skel_root, Usd.PrimDefaultPredicate)
        if not bindings:
            raise InputError(f"{str(avatar_path)!r}: <{skel_root.GetPath()}> binds no skeleton")
        query = cache.GetSkelQuery(bindings[0].GetSkeleton())
        anim = query.GetAnimQuery()
        times = list(anim.GetJointTransformTimeSamples()) if anim else []
        skel_world = np.linalg.inv(_world(bindings[0].GetSkeleton().GetPrim(), Usd.TimeCode.Default()))
        for t in key_frames(times, step or KEY_STEP_FRAMES):
            code = Usd.TimeCode.Default() if t is None else Usd.TimeCode(t)
            transforms = np.array([np.array(m) for m in query.ComputeSkinningTransforms(code)], dtype=np.float64)
            body = _apply(skel_world, skinned_points(stage, code)[skin_path])
            out.append(KeyPose(clip=clip, time=t, transforms=np.transpose(transforms, (0, 2, 1)), body=body))
    return out
