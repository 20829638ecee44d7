"""A real client reads our stages the same: Blender's USD import against UsdSkel's own skinning (issue 14).

Blender (``bpy`` 5.0.1 from PyPI, in the venv ``make setup-bpy`` makes) is driven
as a subprocess through ``tools/blender_client.py``, as a user's Blender would
open the file: a head-stitched avatar with hair, and a look of the catalogue's
garments, each through a small root layer that selects a clip and an outfit
(what a user writes to pick variants; Blender takes no session layer). Its
evaluated vertices (shape keys, then the armature modifier, world space, Z up)
are compared with :func:`fiton_usd.usd.skel.skinned_points` on the same
composed stage. ``make eval`` runs it; ``docs/clients.md`` has the figures.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from fiton_usd.cli.main import main
from fiton_usd.pipeline import AvatarRequest, make_avatar
from fiton_usd.usd import write_avatar
from fiton_usd.usd.look import NO_GARMENT, look_variants
from fiton_usd.usd.skel import skinned_points
from fiton_usd.usd.stage import prepare_stage

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
#: The bpy venv: ``make setup-bpy`` (tools/setup_bpy.sh) makes it; FITON_BPY_VENV points elsewhere.
BPY_VENV = Path(os.environ.get("FITON_BPY_VENV", ROOT / ".venv-bpy"))
CLIENT = ROOT / "tools" / "blender_client.py"
#: Blender and UsdSkel both skin float32 points (Blender in float32 throughout): 0.1 mm per vertex is
#: far above their rounding (measured ≤ 0.001 mm) and far below a visible difference (a wrong clip or
#: a dropped expression is centimetres).
VERTEX_TOLERANCE_M = 1e-4
#: The catalogue's wardrobe: every garment of every slot in one look (issue 14, item 1).
WARDROBE = "tshirt,longsleeve,trousers,shorts,skirt,dress,jacket"
#: The look of today's demo, for a dress command that takes one garment per slot.
DEMO_LOOK = "tshirt,trousers,jacket"
CLIP = "arms_raise"
NAME = "Kai"


def _bpy_python() -> Path:
    python = BPY_VENV / "bin" / "python"
    if not python.is_file():
        pytest.skip(f"no bpy venv at {BPY_VENV} (Blender's Python module, 1 GB, kept apart from .venv); "
                    "run `make setup-bpy` (tools/setup_bpy.sh) to make it")
    return python


def blender_import(usd: Path, out: Path, frames) -> tuple[dict, dict[str, np.ndarray]]:
    """Run the foreign client on ``usd``; return its report and, per mesh path, ``(F, V, 3)`` in USD's Y-up."""
    started = time.perf_counter()
    run = subprocess.run([str(_bpy_python()), str(CLIENT), str(usd), "--out", str(out),
                          "--frames", ",".join(f"{f:g}" for f in frames)], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, f"blender_client failed on {usd}:\n{run.stdout}\n{run.stderr}"
    info = json.loads(out.with_suffix(".json").read_text())
    info["process_seconds"] = time.perf_counter() - started
    arrays = np.load(out.with_suffix(".npz"))
    points = {}
    for i, mesh in enumerate(info["meshes"]):
        b = arrays[f"mesh_{i}"]
        points[mesh["path"]] = _y_up(b)
    info["curve_points"] = {c["path"]: _y_up(arrays[f"curves_{i}"]) for i, c in enumerate(info["curves"])}
    return info, points


def _y_up(points: np.ndarray) -> np.ndarray:
    """Blender's Z-up world (the importer turned the stage's Y up to Z) back to USD's Y up."""
    return np.stack([points[..., 0], points[..., 2], -points[..., 1]], axis=-1)


def selection_layer(path: Path, target: Path, selections: dict[str, str]) -> Path:
    """A root layer over ``target`` selecting ``selections`` on its default prim, with the stage metadata.

    Blender reads ``metersPerUnit``, ``upAxis``, the time codes and the frame
    range from the root layer only, so the layer a user opens carries them.
    """
    base = Sdf.Layer.FindOrOpen(str(target))
    layer = Sdf.Layer.CreateNew(str(path))
    layer.subLayerPaths = [os.path.relpath(target, path.parent)]
    for key in ("metersPerUnit", "upAxis", "startTimeCode", "endTimeCode", "timeCodesPerSecond",
                "framesPerSecond", "defaultPrim"):
        if base.pseudoRoot.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, base.pseudoRoot.GetInfo(key))
    over = Sdf.CreatePrimInLayer(layer, Sdf.Path(f"/{base.defaultPrim}"))
    over.specifier = Sdf.SpecifierOver
    over.variantSelections.update(selections)
    layer.Save()
    return path


def _outfits(variants: dict[str, list[str]]) -> list[dict[str, str]]:
    """Outfits that between them wear every garment of the look (a ``full`` garment with the outer layer only)."""
    layered = {s: [v for v in names if v != NO_GARMENT] for s, names in variants.items() if s != "full"}
    outfits = [{s: (names[k] if k < len(names) else NO_GARMENT) for s, names in layered.items()}
               for k in range(max((len(n) for n in layered.values()), default=0))]
    for outfit in outfits:
        if "full" in variants:
            outfit["full"] = NO_GARMENT
    for garment in [v for v in variants.get("full", []) if v != NO_GARMENT]:
        outfits.append({s: NO_GARMENT for s in layered} | {"full": garment}
                       | ({"outer": layered["outer"][0]} if layered.get("outer") else {}))
    return outfits


@pytest.fixture(scope="module", autouse=True)
def bpy_python() -> Path:
    """Skip before any avatar is built when there is no bpy venv."""
    return _bpy_python()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("blender")


@pytest.fixture(scope="module")
def avatar_path(open_body, work):
    """A head-stitched avatar (the open head, an expression held by every clip) with short02 hair."""
    avatar = make_avatar(AvatarRequest(name=NAME, model=open_body, head="open-head",
                                       identity=np.array([1.0, -0.5, 0.5]),
                                       expression={"jawOpen": 0.3, "mouthSmileLeft": 0.5, "eyeBlinkRight": 0.4},
                                       hair="short02", texture_size=64))
    return write_avatar(avatar, work / NAME)


@pytest.fixture(scope="module")
def look_path(avatar_path, work):
    """The wardrobe look, or today's demo look while ``fiton dress`` takes one garment per slot."""
    out = work / "looks" / f"{NAME}.usda"
    code = main(["dress", str(avatar_path), "--garments", WARDROBE, "--out", str(out)])
    if code != 0:
        code = main(["dress", str(avatar_path), "--garments", DEMO_LOOK, "--out", str(out), "--force"])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def figures():
    """Measured figures, written to renders/eval/blender_client.json when the module ends."""
    out: dict = {"vertex_mm": {}, "hair_strands_mm": {}, "import_seconds": {}}
    yield out
    if out["vertex_mm"]:  # a run that measured something
        target = ROOT / "renders" / "eval" / "blender_client.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


def _record(figures: dict, label: str, info: dict) -> None:
    figures["import_seconds"][label] = {"import": round(info["import"]["seconds"], 3),
                                        "process": round(info["process_seconds"], 3)}


def _clip_times(stage: Usd.Stage, clip: str) -> list[float]:
    anim = UsdSkel.Animation(stage.GetPrimAtPath(f"/{NAME}/Character/Animations/{clip}"))
    return list(anim.GetRotationsAttr().GetTimeSamples())


@pytest.fixture(scope="module")
def avatar_in_blender(avatar_path, work):
    """Blender's report of the avatar in the clip, at its first, middle and last frames."""
    stage = prepare_stage(avatar_path, clip=CLIP)
    times = _clip_times(stage, CLIP)
    frames = [times[0], times[len(times) // 2], times[-1]]
    usd = selection_layer(work / "avatar_clip.usda", avatar_path, {"clip": CLIP})
    info, points = blender_import(usd, work / "avatar_clip", frames)
    return stage, frames, info, points


def _compare(stage: Usd.Stage, frames, info, points, label: str, figures: dict) -> dict[str, float]:
    """Blender's vertices against UsdSkel's per mesh and frame; fails past the tolerance. Returns max mm."""
    worst = {}
    for f_index, frame in enumerate(frames):
        reference = skinned_points(stage, frame)
        meshes = reference  # the meshes UsdSkel draws: active, in the selected outfit
        blender_paths = set(points)
        for usd_path, expected in meshes.items():
            match = [b for b in blender_paths if usd_path.endswith(b)]
            assert len(match) == 1, f"<{usd_path}>: Blender imported {match or 'no mesh'} for it; " \
                                    f"its meshes: {sorted(blender_paths)}"
            actual = points[match[0]][f_index]
            assert actual.shape == expected.shape, f"<{usd_path}>: Blender has {len(actual)} vertices, " \
                                                   f"USD {len(expected)}"
            distance = np.linalg.norm(actual - expected, axis=1)
            key = f"{label} frame {frame:g} {usd_path}"
            figures["vertex_mm"][key] = {"max": round(float(distance.max() * 1e3), 5),
                                         "median": round(float(np.median(distance) * 1e3), 5)}
            worst[key] = float(distance.max())
        unmatched = {b for b in blender_paths if not any(p.endswith(b) for p in meshes)}
        assert not unmatched, f"Blender imported meshes UsdSkel does not draw: {sorted(unmatched)}"
    for mesh in info["meshes"]:  # every blend shape a mesh binds (expressions, garments' pose correctives)
        (usd_path,) = [p for p in _mesh_paths(stage) if p.endswith(mesh["path"])]
        shapes = UsdSkel.BindingAPI(stage.GetPrimAtPath(usd_path)).GetBlendShapesAttr().Get()
        assert mesh["shape_keys"] == list(shapes or []), f"<{usd_path}>: Blender's shape keys differ"
    bad = {k: f"{v * 1e3:.3f} mm" for k, v in worst.items() if v > VERTEX_TOLERANCE_M}
    assert not bad, f"Blender's skinned vertices differ from UsdSkel's by more than " \
                    f"{VERTEX_TOLERANCE_M * 1e3:g} mm: {bad}"
    return worst


def _mesh_paths(stage: Usd.Stage) -> list[str]:
    return [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]


def test_blender_reads_the_stage_in_metres_with_y_up_turned_to_its_z_up(avatar_in_blender):
    _, _, info, _ = avatar_in_blender
    assert info["scene"]["unit_system"] == "METRIC" and info["scene"]["scale_length"] == 1.0
    (root,) = info["root_objects"]
    assert np.allclose(root["rotation_euler"], [np.pi / 2, 0, 0], atol=1e-6)  # upAxis Y → Blender's Z
    assert np.allclose(root["scale"], 1.0, atol=1e-6)  # metersPerUnit 1 → no unit scale


def test_the_armature_has_a_bone_per_skeleton_joint(avatar_in_blender):
    stage, _, info, _ = avatar_in_blender
    joints = list(UsdSkel.Skeleton(stage.GetPrimAtPath(f"/{NAME}/Character/Skeleton")).GetJointsAttr().Get())
    (armature,) = info["armatures"]
    assert len(armature["bones"]) == len(joints)

    def joint_path(bone):
        parent = armature["bone_parents"][bone]
        return bone if parent is None else f"{joint_path(parent)}/{bone}"

    assert sorted(joint_path(b) for b in armature["bones"]) == sorted(joints)  # names and hierarchy


def test_every_vertex_group_is_a_joint_of_the_skeleton(avatar_in_blender):
    stage, _, info, _ = avatar_in_blender
    joints = {j.rsplit("/", 1)[-1] for j in
              UsdSkel.Skeleton(stage.GetPrimAtPath(f"/{NAME}/Character/Skeleton")).GetJointsAttr().Get()}
    for mesh in info["meshes"]:
        assert mesh["vertex_groups"], f"{mesh['path']}: no vertex groups"
        assert set(mesh["vertex_groups"]) <= joints, f"{mesh['path']}: {set(mesh['vertex_groups']) - joints}"
        assert [m["type"] for m in mesh["modifiers"]] == ["ARMATURE"]


def test_the_stitched_head_has_the_arkit_shape_keys_the_stage_authors(avatar_in_blender, open_head):
    stage, _, info, _ = avatar_in_blender
    stitched = next(m for m in info["meshes"] if m["path"].endswith("/Body/Stitched"))
    authored = list(UsdSkel.BindingAPI(stage.GetPrimAtPath(f"/{NAME}/Character/Body/Stitched"))
                    .GetBlendShapesAttr().Get())
    arkit = list(open_head.expression_names)
    assert len(arkit) == 52 and "eyeBlinkLeft" in stitched["shape_keys"]
    assert stitched["shape_keys"] == authored
    # all 52 ARKit channels, the still ones too (the open head's tongueOut moves no skin vertex)
    assert set(stitched["shape_keys"]) == set(arkit) and len(stitched["shape_keys"]) == 52
    assert stitched["shape_key_action"] is not None  # the held expression comes in as a shape-key action


def test_the_clip_comes_in_as_an_action_over_its_frame_range(avatar_in_blender):
    stage, _, info, _ = avatar_in_blender
    times = _clip_times(stage, CLIP)
    (armature,) = info["armatures"]
    assert armature["action"] == CLIP
    action = next(a for a in info["actions"] if a["name"] == CLIP)
    assert action["frame_range"] == [times[0], times[-1]]
    assert info["scene"]["fps"] == stage.GetTimeCodesPerSecond()
    assert [info["scene"]["frame_start"], info["scene"]["frame_end"]] == \
        [stage.GetStartTimeCode(), stage.GetEndTimeCode()]


def test_blender_leaves_the_hair_strands_unskinned(avatar_path, work, figures):
    """Blender 5.0.1 imports BasisCurves as curves objects without an armature: in a clip the strands stay at
    rest while the head turns (docs/clients.md). The scalp cap, a mesh, follows. Fails when Blender learns it."""
    stage = prepare_stage(avatar_path, clip="head_turn")
    times = _clip_times(stage, "head_turn")
    frames = [times[0], times[len(times) // 4]]  # the start, and the turn's extreme
    usd = selection_layer(work / "avatar_head_turn.usda", avatar_path, {"clip": "head_turn"})
    info, points = blender_import(usd, work / "avatar_head_turn", frames)
    strands = [c for c in info["curves"] if c["path"].endswith("/Strands")]
    assert strands and all(c["modifiers"] == [] for c in strands)
    for f_index, frame in enumerate(frames):
        reference = skinned_points(stage, frame, schema=UsdGeom.BasisCurves)
        for curve in strands:
            (usd_path,) = [p for p in reference if p.endswith(curve["path"])]
            distance = np.linalg.norm(info["curve_points"][curve["path"]][f_index] - reference[usd_path], axis=1)
            figures["hair_strands_mm"][f"head_turn frame {frame:g} {usd_path}"] = {
                "max": round(float(distance.max() * 1e3), 3), "median": round(float(np.median(distance) * 1e3), 3)}
            if f_index == 0:
                assert distance.max() <= VERTEX_TOLERANCE_M, f"<{usd_path}> at rest: {distance.max() * 1e3:.3f} mm"
            else:
                assert np.median(distance) > 0.01, f"<{usd_path}>: Blender skins strands now; update docs/clients.md"
    _compare(stage, frames, info, points, "avatar head_turn", figures)  # the skin and the cap do follow


def test_the_arkit_package_with_hair_cards_is_skinned_in_blender_as_in_usdskel(avatar_path, work, figures):
    """The workaround for the strands: ``fiton package --arkit`` bakes them into skinned card meshes."""
    package = work / "Kai_arkit.usdz"
    assert main(["package", str(avatar_path), "--usdz", str(package), "--arkit", "--variant", "clip=head_turn"]) == 0
    stage = Usd.Stage.Open(str(package))
    times = _clip_times(stage, "head_turn")
    frames = [times[0], times[len(times) // 4]]
    info, points = blender_import(package, work / "arkit", frames)
    _record(figures, "arkit package clip=head_turn", info)
    assert info["curves"] == []  # no curves left: cards
    assert sum(m["path"].endswith("/Cards") for m in info["meshes"]) == 3  # head hair, brows, lashes
    assert [info["scene"]["frame_start"], info["scene"]["frame_end"]] == \
        [stage.GetStartTimeCode(), stage.GetEndTimeCode()]
    _compare(stage, frames, info, points, "arkit package head_turn", figures)


def test_blender_skins_the_stitched_avatar_as_usdskel_does_mid_clip(avatar_in_blender, figures):
    stage, frames, info, points = avatar_in_blender
    _record(figures, f"avatar clip={CLIP}", info)
    stitched = next(m for m in info["meshes"] if m["path"].endswith("/Body/Stitched"))
    figures["counts"] = {"bones": len(info["armatures"][0]["bones"]), "shape_keys": len(stitched["shape_keys"]),
                         "actions": [a["name"] for a in info["actions"]],
                         "vertex_groups": {m["path"]: len(m["vertex_groups"]) for m in info["meshes"]}}
    _compare(stage, frames, info, points, f"avatar {CLIP}", figures)


@pytest.mark.parametrize("which", ["avatar", "look"])
def test_blender_opens_our_root_layers_as_written(avatar_path, look_path, work, which, figures):
    """No selection layer: the file a user opens, its default clip and outfit, its own units."""
    path = avatar_path if which == "avatar" else look_path
    info, points = blender_import(path, work / f"{which}_as_written", [1.0])
    _record(figures, f"{which} as written", info)
    assert np.allclose(info["root_objects"][0]["scale"], 1.0, atol=1e-6)
    _compare(Usd.Stage.Open(str(path)), [1.0], info, points, f"{which} as written", figures)


@pytest.mark.parametrize("clip", ["rest", "tpose"])
def test_blender_poses_the_avatar_in_a_static_clip(avatar_path, work, clip, figures):
    stage = prepare_stage(avatar_path, clip=clip)
    usd = selection_layer(work / f"avatar_{clip}.usda", avatar_path, {"clip": clip})
    info, points = blender_import(usd, work / f"avatar_{clip}", [1.0])
    _record(figures, f"avatar clip={clip}", info)
    _compare(stage, [1.0], info, points, f"avatar {clip}", figures)


def test_blender_skins_every_garment_of_the_look_as_usdskel_does(look_path, work, figures):
    variants = look_variants(prepare_stage(look_path))
    outfits = _outfits(variants)
    worn = set()
    for k, outfit in enumerate(outfits):
        for clip in ("rest", CLIP):
            selections = {"clip": clip, **outfit}
            stage = prepare_stage(look_path, clip=clip, variants=outfit)
            times = _clip_times(stage, clip) or [1.0]
            frames = [times[len(times) // 2]]
            usd = selection_layer(work / f"look_{k}_{clip}.usda", look_path, selections)
            info, points = blender_import(usd, work / f"look_{k}_{clip}", frames)
            label = f"look {','.join(f'{s}={v}' for s, v in sorted(outfit.items()))} {clip}"
            _record(figures, label, info)
            worst = _compare(stage, frames, info, points, label, figures)
            worn |= {key.split("/Garments/", 1)[1].split("/")[1] for key in worst if "/Garments/" in key}
    garments = {v for names in variants.values() for v in names if v != NO_GARMENT}
    assert worn == garments, f"garments never compared: {sorted(garments - worn)}"
