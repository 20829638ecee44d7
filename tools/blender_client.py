"""Read a USD stage as Blender does and report what it made: the foreign-client check of our stages.

Run with the Python of the bpy venv (``make setup-bpy``, ``tools/setup_bpy.sh``),
never the project's: this script is the stand-in for a user's Blender, so it
imports neither ``fiton_usd`` nor ``pxr``, only ``bpy`` (5.0.1 from PyPI)::

    .venv-bpy/bin/python tools/blender_client.py looks/Pia.usda --out report.npz --frames 1,24

It resets Blender to its factory settings, imports the file with
``bpy.ops.wm.usd_import`` and the options a user leaves at their defaults
(skeletons, blend shapes, materials, the stage's ``metersPerUnit`` as a scale
and its ``upAxis`` as a rotation of the root objects, the frame range), then
writes:

- ``OUT.json``: Blender's version, the import's options and seconds, the
  scene's units, frame range and fps; every armature (bones and their parents, action), mesh
  (vertex groups, shape keys, modifiers), curves object and action (frame
  range, slots); each object's ``path``, the chain of its parents' names
  (Blender keeps no USD prim path on what it imports: an object is named after
  its prim, a clash gets a ``.001`` suffix, dropped here, and the stage's root
  prim may be merged away, so the chain is a suffix of the prim path);
- ``OUT.npz``: ``mesh_<i>``, ``(F, V, 3) float64``, Blender's units (metres at
  scale 1), Z up: each mesh's evaluated vertices (depsgraph: shape keys, then
  the armature modifier) in world space at each of the ``--frames``, ``i``
  the mesh's index in the JSON; ``curves_<i>``, ``(F, P, 3)``, each curves
  object's evaluated control points the same way.

Exit 0 on success, 1 when Blender's import fails, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

#: Blender makes an imported name unique with a ".NNN" suffix; USD prim names hold no ".".
_UNIQUE_SUFFIX = re.compile(r"\.\d{3,}$")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="import a USD stage with Blender's USD importer (bpy) and report its armatures, meshes, "
                    "shape keys, actions, units and evaluated vertices",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("usd", type=Path, help="the stage to import (.usda, .usdc, .usdz)")
    parser.add_argument("--out", type=Path, required=True,
                        help="report path: OUT.npz (vertices) and OUT.json (everything else) are written")
    parser.add_argument("--frames", default="1",
                        help="comma-separated frames at which the evaluated vertices are read")
    args = parser.parse_args(argv)
    if not args.usd.is_file():
        parser.error(f"no such stage: {str(args.usd)!r}")
    try:
        args.frames = [float(v) for v in args.frames.split(",") if v.strip()]
    except ValueError as exc:
        parser.error(f"--frames {args.frames!r}: expected numbers separated by commas ({exc})")
    if not args.frames:
        parser.error("--frames: give at least one frame")
    return args


def object_path(obj) -> str:
    """The object's parent chain as a path, Blender's uniqueness suffixes removed."""
    names = []
    while obj is not None:
        names.append(_UNIQUE_SUFFIX.sub("", obj.name))
        obj = obj.parent
    return "/" + "/".join(reversed(names))


def _action_record(action) -> dict:
    start, end = action.frame_range
    return {"name": action.name, "frame_range": [float(start), float(end)], "users": int(action.users),
            "slots": [slot.identifier for slot in getattr(action, "slots", ())]}


def _evaluated_world_points(bpy, obj) -> np.ndarray:
    """``(V, 3) float64`` world positions of ``obj``'s evaluated mesh (modifiers and shape keys applied)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        local = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", local)
    finally:
        evaluated.to_mesh_clear()
    matrix = np.array(evaluated.matrix_world, dtype=np.float64)  # column vectors: p' = M p
    local = local.reshape(-1, 3).astype(np.float64)
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def _evaluated_world_curve_points(bpy, obj) -> np.ndarray:
    """``(P, 3) float64`` world positions of ``obj``'s evaluated curves' control points."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    position = evaluated.data.attributes["position"]
    local = np.empty(len(position.data) * 3, dtype=np.float32)
    position.data.foreach_get("vector", local)
    matrix = np.array(evaluated.matrix_world, dtype=np.float64)
    return local.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]


def import_stage(bpy, path: Path) -> dict:
    """Import ``path`` into an empty factory scene; return the options and the seconds it took."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    options = {"import_skeletons": True, "import_blendshapes": True, "set_frame_range": True,
               "apply_unit_conversion_scale": True}  # Blender's defaults, stated
    start = time.perf_counter()
    result = bpy.ops.wm.usd_import(filepath=str(path.resolve()), **options)
    seconds = time.perf_counter() - start
    if "FINISHED" not in result:
        raise RuntimeError(f"Blender's USD import of {str(path)!r} returned {sorted(result)}")
    return {"options": options, "seconds": seconds}


def report(bpy, frames: list[float]) -> tuple[dict, dict[str, np.ndarray]]:
    """What the import made, and each mesh's evaluated world vertices at ``frames``."""
    scene = bpy.context.scene
    objects = sorted(bpy.data.objects, key=lambda o: object_path(o) + "\0" + o.name)
    armatures, meshes, curves, roots = [], [], [], []
    for obj in objects:
        if obj.parent is None:
            roots.append({"name": obj.name, "rotation_euler": list(obj.rotation_euler), "scale": list(obj.scale)})
        if obj.type == "ARMATURE":
            anim = obj.animation_data
            armatures.append({"name": obj.name, "path": object_path(obj),
                              "bones": [bone.name for bone in obj.data.bones],
                              "bone_parents": {bone.name: bone.parent.name if bone.parent else None
                                               for bone in obj.data.bones},
                              "action": anim.action.name if anim and anim.action else None})
        elif obj.type == "MESH":
            keys = obj.data.shape_keys
            key_anim = keys.animation_data if keys else None
            meshes.append({"name": obj.name, "path": object_path(obj), "vertices": len(obj.data.vertices),
                           "vertex_groups": [group.name for group in obj.vertex_groups],
                           "shape_keys": [k.name for k in keys.key_blocks if k != keys.reference_key] if keys else [],
                           "shape_key_action": key_anim.action.name if key_anim and key_anim.action else None,
                           "modifiers": [{"type": m.type, "object": getattr(getattr(m, "object", None), "name", None)}
                                         for m in obj.modifiers]})
        elif obj.type == "CURVES":
            curves.append({"name": obj.name, "path": object_path(obj), "points": len(obj.data.points),
                           "modifiers": [m.type for m in obj.modifiers]})
    points: dict[str, list[np.ndarray]] = {f"mesh_{i}": [] for i in range(len(meshes))}
    points |= {f"curves_{i}": [] for i in range(len(curves))}
    by_name = {obj.name: obj for obj in objects}
    for frame in frames:
        whole = int(np.floor(frame))
        scene.frame_set(whole, subframe=float(frame - whole))
        for i, mesh in enumerate(meshes):
            points[f"mesh_{i}"].append(_evaluated_world_points(bpy, by_name[mesh["name"]]))
        for i, curve in enumerate(curves):
            points[f"curves_{i}"].append(_evaluated_world_curve_points(bpy, by_name[curve["name"]]))
    units = scene.unit_settings
    info = {
        "blender": bpy.app.version_string,
        "scene": {"unit_system": units.system, "scale_length": float(units.scale_length),
                  "length_unit": units.length_unit, "frame_start": scene.frame_start, "frame_end": scene.frame_end,
                  "fps": scene.render.fps / scene.render.fps_base},
        "root_objects": roots,
        "armatures": armatures,
        "meshes": meshes,
        "curves": curves,
        "actions": [_action_record(a) for a in sorted(bpy.data.actions, key=lambda a: a.name)],
        "frames": frames,
    }
    return info, {k: np.stack(v) for k, v in points.items()}


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        import bpy
    except ModuleNotFoundError:
        print("blender_client: no module 'bpy' in this Python; run it with the bpy venv's python "
              "(make setup-bpy, then .venv-bpy/bin/python tools/blender_client.py ...)", file=sys.stderr)
        return 2
    try:
        imported = import_stage(bpy, args.usd)
    except RuntimeError as exc:
        print(f"blender_client: {exc}", file=sys.stderr)
        return 1
    info, points = report(bpy, args.frames)
    info = {"usd": str(args.usd), "import": imported, **info}
    out = args.out.with_suffix("")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out.with_suffix(".npz"), **points)
    out.with_suffix(".json").write_text(json.dumps(info, indent=1) + "\n")
    print(f"blender_client: {len(info['meshes'])} meshes, {len(info['armatures'])} armatures, "
          f"{len(info['actions'])} actions imported in {imported['seconds']:.2f} s; "
          f"wrote {out.with_suffix('.json')} and {out.with_suffix('.npz')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
