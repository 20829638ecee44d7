"""A separate head stitched onto the body: seam, rig, expressions, stage, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from fiton_usd.assemble import assemble_avatar
from fiton_usd.cli.main import main
from fiton_usd.errors import InputError
from fiton_usd.models import HeadModel
from fiton_usd.models._topology import boundary_loops
from fiton_usd.usd import write_avatar
from fiton_usd.usd.skel import skinned_points
from fiton_usd.usd.validate import validate_stage

SWING_TIMES = (12.75, 36.25)  # +45° and -45° of the head_turn and neck_bend clips


@pytest.fixture(scope="module")
def avatar(open_body, open_head):
    return assemble_avatar(open_body, open_head, name="Kai", phenotype={"gender": 0.7, "weight": 0.6},
                           identity=np.array([1.2, -0.8, 0.5, 0.6]), expression={"jawOpen": 0.2},
                           texture_size=32)


@pytest.fixture(scope="module")
def stage_path(avatar, tmp_path_factory):
    return write_avatar(avatar, tmp_path_factory.mktemp("avatars") / "Kai")


def _face_normals(points, tris):
    v = points[tris]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-15)


def _band_folds(points, tris, band):
    """Adjacent triangle pairs around the seam whose normals turn by more than 90°."""
    in_band = np.isin(tris, band).any(axis=1)
    sel = np.flatnonzero(in_band)
    normals = _face_normals(points, tris[sel])
    edges = {}
    for k, t in enumerate(tris[sel].tolist()):
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            edges.setdefault((min(a, b), max(a, b)), []).append(k)
    pairs = [f for f in edges.values() if len(f) == 2]
    return sum(float(normals[i] @ normals[j]) <= 0 for i, j in pairs), len(pairs)


def test_stitched_neck_has_no_boundary_edges(avatar):
    skin = avatar.part("Stitched")
    assert boundary_loops(skin.faces) == []
    assert avatar.record["stitch"]["welded"]


def test_seam_neither_folds_at_rest_nor_at_45_degree_bends_and_turns(avatar, stage_path):
    from fiton_usd.assemble.stitch import vertex_rings

    skin = avatar.part("Stitched")
    loop = _seam_vertices(avatar)
    ring = np.concatenate(vertex_rings(skin.faces, loop, 3, len(skin.points)))
    folds, pairs = _band_folds(skin.points.astype(np.float64), skin.faces, ring)
    assert folds == 0 and pairs > 100
    stage = Usd.Stage.Open(str(stage_path))
    for clip in ("head_turn", "neck_bend"):
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            stage.GetDefaultPrim().GetVariantSet("clip").SetVariantSelection(clip)
        for t in SWING_TIMES:
            posed = skinned_points(stage, t)["/Kai/Character/Body/Stitched"]
            folds, _ = _band_folds(posed, skin.faces, ring)
            assert folds == 0, f"{clip} at {t}: {folds} folded triangle pairs at the seam"
            assert boundary_loops(skin.faces) == []  # topology is not touched by posing


def _seam_vertices(avatar):
    skin = avatar.part("Stitched")
    head_faces = skin.subsets["head"][0]
    head_v = np.unique(skin.faces[head_faces].ravel())
    body_faces = np.setdiff1d(np.arange(len(skin.faces)), head_faces)
    body_v = np.unique(skin.faces[body_faces].ravel())
    return np.intersect1d(head_v, body_v)


def test_expressions_move_only_head_vertices(avatar):
    skin = avatar.part("Stitched")
    head_v = np.unique(skin.faces[skin.subsets["head"][0]].ravel())
    moved = set()
    for offsets in skin.blend_shapes.values():
        moved |= set(np.flatnonzero(np.abs(offsets).max(axis=1) > 0).tolist())
    assert moved and moved <= set(head_v.tolist())
    jaw = skin.blend_shapes["jawOpen"]
    assert jaw[:, 1].min() < -0.005  # the jaw drops


def test_jaw_and_eye_joints_join_the_skeleton_under_the_head(avatar):
    names = list(avatar.joint_names)
    head = names.index("head")
    for j in ("jaw", "eye_l", "eye_r"):
        assert avatar.parents[names.index(j)] == head
    eyes = avatar.part("StitchedEyes")
    assert set(eyes.joint_indices.ravel()) == {names.index("eye_l"), names.index("eye_r")}
    # the eyes sit in the head: between the ears, in front of the head joint
    centre = eyes.points.mean(axis=0)
    assert abs(centre[0]) < 0.01 and centre[2] > avatar.rest_joints[head][2]


def test_the_stitched_avatar_validates_and_poses_its_expression(stage_path, avatar):
    stage = Usd.Stage.Open(str(stage_path))
    assert [f for f in validate_stage(stage) if f.severity == "error"] == []
    skin = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Kai/Character/Body/Stitched"))
    assert "jawOpen" in skin.GetBlendShapesAttr().Get()
    posed = skinned_points(stage, 1)["/Kai/Character/Body/Stitched"]
    expected = avatar.part("Stitched").points + 0.2 * avatar.part("Stitched").blend_shapes["jawOpen"]
    assert np.abs(posed - expected).max() < 1e-4  # rest clip: blend shapes only


def test_both_alignment_methods_assemble(open_body, open_head):
    for method in ("procrustes", "paper"):
        a = assemble_avatar(open_body, open_head, name="A", align=method, texture_size=16)
        assert a.record["align"]["method"] == method
        assert boundary_loops(a.part("Stitched").faces) == []


def _head_variant(head: HeadModel, *, scale=1.0, faces=None) -> HeadModel:
    import copy

    data = copy.copy(head.data)
    data.template = head.data.template * scale
    data.shapedirs = head.data.shapedirs * scale
    data.expression_dirs = head.data.expression_dirs * scale
    if faces is not None:
        data.faces = np.asarray(faces)
    data.name = f"{head.name}-x{scale}"
    return HeadModel(data)


def test_loops_of_very_different_sizes_need_allow_scale(open_body, open_head):
    big = _head_variant(open_head, scale=1.5)
    with pytest.raises(InputError, match=r"neck loops differ by 50 %: head 'open-head-x1.5' .* cm, body "
                                         r"'open-body' .* cm .*--allow-scale"):
        assemble_avatar(open_body, big, name="B", texture_size=16)
    fine = assemble_avatar(open_body, big, name="B", allow_scale=True, texture_size=16)
    assert abs(fine.record["align"]["scale"] - 1 / 1.5) < 0.05


def test_a_head_in_other_units_is_refused(open_body, open_head):
    with pytest.raises(InputError, match="different units"):
        assemble_avatar(open_body, _head_variant(open_head, scale=1000.0), name="C", texture_size=16)


def test_a_head_with_no_boundary_loop_is_refused(open_body, open_head):
    closed = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]]  # a tetrahedron: no way in at the neck
    with pytest.raises(InputError, match="has no boundary loop"):
        assemble_avatar(open_body, _head_variant(open_head, faces=closed), name="D", texture_size=16)


def test_avatar_command_stitches_a_head(tmp_path, capsys):
    out = tmp_path / "Lu"
    assert main(["avatar", "--head", "open-head", "--expression", "mouthSmileLeft=0.5", "--name", "Lu",
                 "--out", str(out), "--texture-size", "32"]) == 0
    assert "56 joints" in capsys.readouterr().out
    assert main(["avatar", "--expression", "jawOpen=1", "--name", "Lu2", "--out", str(tmp_path / "x")]) == 2
    assert "needs --head" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_each_head_step_is_a_layer_and_muting_one_shows_the_stage_before_it(stage_path):
    from fiton_usd.usd.stage import prepare_stage

    stage = Usd.Stage.Open(str(stage_path))
    steps = [s for s in stage.GetRootLayer().customLayerData["fiton"]["steps"]]
    assert steps == ["materials", "rig", "stitch", "align", "cut", "body"]
    assert stage.GetPrimAtPath("/Kai/Character/Body/Stitched").IsActive()
    assert not stage.GetPrimAtPath("/Kai/Character/Body/Skin").IsActive()
    before_stitch = prepare_stage(stage_path, mute=("stitch",))
    assert before_stitch.GetPrimAtPath("/Kai/Character/Body/Head/Skin").IsActive()
    assert not before_stitch.GetPrimAtPath("/Kai/Character/Body/Stitched").IsDefined()
    head = UsdGeom.Xformable(before_stitch.GetPrimAtPath("/Kai/Character/Body/Head"))
    assert head.GetOrderedXformOps()  # the alignment
    assert before_stitch.GetPrimAtPath("/Kai/Character/Body/Head").GetCustomDataByKey("fiton:align")["method"] \
        == "procrustes"
    before_align = prepare_stage(stage_path, mute=("stitch", "align"))
    assert not UsdGeom.Xformable(before_align.GetPrimAtPath("/Kai/Character/Body/Head")).GetOrderedXformOps()
    before_cut = prepare_stage(stage_path, mute=("stitch", "align", "cut"))
    assert not before_cut.GetPrimAtPath("/Kai/Character/Body/Head").IsDefined()
    skin = before_cut.GetPrimAtPath("/Kai/Character/Body/Skin")
    assert len(skin.GetAttribute("faceVertexCounts").Get()) == 13378  # the whole body again
    assert [f for f in validate_stage(before_stitch) if f.severity == "error"] == []



def test_every_used_uv_texel_is_covered(avatar):
    for part in avatar.parts:
        uv = part.uv[np.unique(part.face_uv_indices)]
        assert uv.min() >= 0.0 and uv.max() <= 1.0, part.name
        materials = {part.material} | {m for _, m in part.subsets.values()}
        for material in materials:
            tex = avatar.textures[material]
            h, w = tex.shape[:2]
            px = np.clip((uv[:, 0] * w).astype(int), 0, w - 1)
            py = np.clip(((1 - uv[:, 1]) * h).astype(int), 0, h - 1)
            texels = tex[py, px]
            assert texels.min() > 0.01, f"{part.name}/{material}: untextured texels"


@pytest.mark.parametrize("body_spec, head_spec", [
    ("smpl", "flame"), ("smpl", "open-head"), ("open-body", "flame"),
])
def test_official_layouts_and_mixed_pairs_assemble(body_spec, head_spec, open_body, open_head,
                                                   smpl_layout_body, flame_layout_head, tmp_path):
    from fiton_usd import models

    body = open_body if body_spec == "open-body" else models.load(smpl_layout_body)
    head = open_head if head_spec == "open-head" else models.load(flame_layout_head)
    avatar = assemble_avatar(body, head, name="Mix", expression={"jawOpen": 0.3} if head.expression_names else None,
                             texture_size=16)
    skin = avatar.part("Stitched")
    assert boundary_loops(skin.faces) == []  # closed at the neck
    assert avatar.record["align"]["loop_rms_m"] < 0.01
    from fiton_usd.assemble.stitch import vertex_rings

    ring = np.concatenate(vertex_rings(skin.faces, _seam_vertices(avatar), 3, len(skin.points)))
    folds, pairs = _band_folds(skin.points.astype(np.float64), skin.faces, ring)
    kind = "welded" if avatar.record["stitch"]["welded"] else "bridged"
    assert folds == 0 and pairs > 50, f"{folds} folded pairs at a {kind} seam"
    root = write_avatar(avatar, tmp_path / "Mix")
    stage = Usd.Stage.Open(str(root))
    assert [f for f in validate_stage(stage) if f.severity == "error"] == []
    assert "jaw" in avatar.joint_names
    # muting the stitch shows the cut body and the placed head
    from fiton_usd.usd.stage import prepare_stage

    before = prepare_stage(root, mute=("stitch",))
    assert before.GetPrimAtPath("/Mix/Character/Body/Head/Skin").IsActive()


def test_the_seam_band_does_not_intersect_itself(avatar, open_body, open_head, smpl_layout_body, flame_layout_head):
    from fiton_usd import geometry, models
    from fiton_usd.assemble.stitch import vertex_rings

    bridged = assemble_avatar(models.load(smpl_layout_body), models.load(flame_layout_head), name="Br",
                              texture_size=16)
    for a in (avatar, bridged):
        skin = a.part("Stitched")
        ring = np.concatenate(vertex_rings(skin.faces, _seam_vertices(a), 3, len(skin.points)))
        band = skin.faces[np.isin(skin.faces, ring).all(axis=1)]
        assert len(band) > 100
        assert geometry.self_intersections(skin.points, band) == 0


def test_self_intersection_counter_sees_a_crossing():
    from fiton_usd import geometry

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5]], float)
    assert geometry.self_intersections(pts, np.array([[0, 1, 2], [3, 4, 5]])) > 0
    pts[3:, 2] += 1.0  # lift the second triangle clear of the first
    assert geometry.self_intersections(pts, np.array([[0, 1, 2], [3, 4, 5]])) == 0


def test_the_stitched_meshs_material_subsets_cover_every_face_once(stage_path):
    # Blender's USD import binds subsets only: a face in none of them would take the head's material
    from pxr import Usd, UsdGeom, UsdShade

    stage = Usd.Stage.Open(str(stage_path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Kai/Character/Body/Stitched"))
    subsets = UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, "materialBind")
    faces = np.concatenate([np.asarray(s.GetIndicesAttr().Get()) for s in subsets])
    assert sorted(faces.tolist()) == list(range(len(mesh.GetFaceVertexCountsAttr().Get())))
    bound = {s.GetPrim().GetName(): UsdShade.MaterialBindingAPI(s.GetPrim()).ComputeBoundMaterial()[0].GetPath().name
             for s in subsets}
    assert bound == {"body": "Skin", "head": "Head"}
