"""Looks: an avatar referenced with one variant set per garment slot, garments skinned to its skeleton."""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel
from scipy.spatial import cKDTree

from fiton_usd.assemble import body_avatar
from fiton_usd.cli.main import main
from fiton_usd.errors import InputError
from fiton_usd.garments import ClothMesh, Fabric, FittedGarment, Garment, GarmentInfo
from fiton_usd.usd import write_avatar
from fiton_usd.usd.garment import write_garment
from fiton_usd.usd.look import look_variants, read_body, write_look
from fiton_usd.usd.skel import skinned_points

GARMENTS = "/Look/Character/Garments"


def tube(p0, p1, radius, *, around=12, along=5):
    """Points, triangles and flat panel corners of an open tube from ``p0`` to ``p1`` (metres)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = (p1 - p0) / np.linalg.norm(p1 - p0)
    side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(axis, side)
    angles = np.linspace(0, 2 * np.pi, around, endpoint=False)
    ts = np.linspace(0, 1, along)
    ring = radius * (np.cos(angles)[:, None] * side + np.sin(angles)[:, None] * up)
    points = (p0 + ts[:, None, None] * (p1 - p0) + ring[None]).reshape(-1, 3)
    length = np.linalg.norm(p1 - p0)
    tris, rest = [], []
    for r in range(along - 1):
        for c in range(around):
            i, j = r * around + c, r * around + (c + 1) % around
            u0, u1 = radius * angles[c], radius * (angles[c] + 2 * np.pi / around)
            v0, v1 = length * ts[r], length * ts[r + 1]
            tris += [[i, j, j + around], [i, j + around, i + around]]
            rest += [[[u0, v0], [u1, v0], [u1, v1]], [[u0, v0], [u1, v1], [u0, v1]]]
    return points, np.array(tris), np.array(rest)


def garment_of_tubes(gid, slot, category, layer, tubes) -> Garment:
    parts = [tube(*t) for t in tubes]
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])[:-1]
    mesh = ClothMesh(points=np.concatenate([p[0] for p in parts]),
                     triangles=np.concatenate([p[1] + o for p, o in zip(parts, offsets, strict=True)]),
                     rest_xy=np.concatenate([p[2] for p in parts]),
                     face_panel=np.concatenate([np.full(len(p[1]), k) for k, p in enumerate(parts)]),
                     panel_names=tuple(f"panel{k}" for k in range(len(parts))))
    info = GarmentInfo(id=gid, name=gid, category=category, slot=slot, layer=layer, colour=(0.3, 0.3, 0.5))
    return Garment(info=info, fabric=Fabric(), mesh=mesh)


SHOULDER_L, ELBOW_L = (0.175, 1.38, 0.025), (0.349, 1.19, 0.035)
SHOULDER_R, ELBOW_R = (-0.175, 1.38, 0.025), (-0.349, 1.19, 0.035)
CATALOGUE = {
    "tshirt": ("top", "short_sleeve_top", 0, [((0, 1.0, 0.02), (0, 1.45, 0.02), 0.19),
                                               (SHOULDER_L, ELBOW_L, 0.06), (SHOULDER_R, ELBOW_R, 0.06)]),
    "trousers": ("bottom", "trousers", 0, [((0.11, 0.91, 0), (0.145, 0.5, 0.04), 0.09),
                                            ((-0.11, 0.91, 0), (-0.145, 0.5, 0.04), 0.09)]),
    "dress": ("full", "short_sleeve_dress", 0, [((0, 0.55, 0.02), (0, 1.45, 0.02), 0.25)]),
    "jacket": ("outer", "long_sleeve_outwear", 1, [((0, 1.0, 0.02), (0, 1.45, 0.02), 0.22),
                                                    (SHOULDER_L, ELBOW_L, 0.075), (SHOULDER_R, ELBOW_R, 0.075)]),
}


def synthetic_fit(garment: Garment, body, method="surface", under=()) -> FittedGarment:
    """Stands in for ``garments.fit``: keep the points, copy each vertex's nearest skin vertex's influences."""
    _, nearest = cKDTree(body.points).query(garment.mesh.points)
    return FittedGarment(garment=garment, points=garment.mesh.points.astype(np.float32),
                         joint_indices=body.joint_indices[nearest], joint_weights=body.joint_weights[nearest],
                         joint_names=body.joint_names, method=method,
                         figures={"inside_share": 0.0, "under": len(under)})


@pytest.fixture(scope="module")
def dressed(open_body, tmp_path_factory):
    base = tmp_path_factory.mktemp("look")
    avatar = write_avatar(body_avatar(open_body, name="Ada", texture_size=16), base / "avatars" / "Ada")
    body = read_body(avatar)
    garments = {gid: garment_of_tubes(gid, *spec) for gid, spec in CATALOGUE.items()}
    for gid, g in garments.items():
        write_garment(g, base / "catalog" / gid)
    second_top = garment_of_tubes("vest", "top", "vest", 0, CATALOGUE["tshirt"][3][:1])
    write_garment(second_top, base / "catalog" / "vest")
    fitted = [synthetic_fit(g, body) for g in [*garments.values(), second_top]]
    look = write_look(avatar, fitted, base / "looks" / "Look.usda", catalog=base / "catalog")
    return {"base": base, "avatar": avatar, "look": look, "body": body, "fitted": fitted}


def compose(look, **selection) -> Usd.Stage:
    stage = Usd.Stage.Open(str(look))
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        for slot, value in selection.items():
            stage.GetDefaultPrim().GetVariantSet(slot).SetVariantSelection(value)
    return stage


def garment_prims(stage) -> set[str]:
    """Names of the garment prims the composed stage shows (``Character/Garments/<slot>/<id>``)."""
    garments = stage.GetDefaultPrim().GetPath().AppendPath("Character/Garments")
    return {p.GetName() for p in stage.Traverse() if p.GetPath().GetParentPath().GetParentPath() == garments}


def test_read_body_gives_the_avatars_rest_skin_and_skeleton(dressed, open_body):
    body = dressed["body"]
    out = open_body.forward(shape=None)
    np.testing.assert_allclose(body.points, out.vertices, atol=1e-6)
    assert body.joint_names == tuple(open_body.joint_names)
    np.testing.assert_array_equal(body.parents, open_body.parents)
    np.testing.assert_allclose(body.rest_joints, out.joints, atol=1e-6)
    polygons = np.asarray(open_body.polygons)
    assert body.triangles.shape == ((polygons.shape[1] - 2) * len(polygons), 3)  # quads fanned into two
    np.testing.assert_array_equal(body.triangles[:2], [polygons[0, [0, 1, 2]], polygons[0, [0, 2, 3]]])
    np.testing.assert_allclose(body.joint_weights.sum(axis=1), 1.0, atol=1e-5)
    assert body.model == "open-body" and body.shape.shape == (open_body.num_shape,)


def test_each_variant_composes_exactly_that_garments_prims(dressed):
    variants = look_variants(Usd.Stage.Open(str(dressed["look"])))
    assert variants == {"full": ["none", "dress"], "outer": ["none", "jacket"], "top": ["none", "tshirt", "vest"],
                        "bottom": ["none", "trousers"]}
    nothing = {slot: "none" for slot in variants}
    for slot, names in variants.items():
        for name in names[1:]:
            stage = compose(dressed["look"], **{**nothing, slot: name})
            assert garment_prims(stage) == {name}, (slot, name)
            cloth = UsdGeom.Mesh(stage.GetPrimAtPath(f"{GARMENTS}/{slot}/{name}/Cloth"))
            fitted = next(f for f in dressed["fitted"] if f.garment.info.id == name)
            np.testing.assert_array_equal(np.asarray(cloth.GetPointsAttr().Get()), fitted.points)


def test_none_in_every_slot_composes_no_garment(dressed):
    stage = compose(dressed["look"], full="none", outer="none", top="none", bottom="none")
    assert garment_prims(stage) == set()
    assert stage.GetPrimAtPath("/Look/Character/Body/Skin").IsActive()


def test_a_full_garment_deactivates_top_and_bottom(dressed):
    stage = compose(dressed["look"], full="dress", top="tshirt", bottom="trousers", outer="jacket")
    assert garment_prims(stage) == {"dress", "jacket"}
    assert not stage.GetPrimAtPath(f"{GARMENTS}/top").IsActive()
    assert not stage.GetPrimAtPath(f"{GARMENTS}/bottom").IsActive()
    stage = compose(dressed["look"], full="none", top="tshirt", bottom="trousers", outer="jacket")
    assert garment_prims(stage) == {"tshirt", "trousers", "jacket"}


def test_default_selection_is_the_first_garment_of_each_slot_on_the_look_root(dressed):
    stage = Usd.Stage.Open(str(dressed["look"]))
    spec = stage.GetRootLayer().GetPrimAtPath(Sdf.Path("/Look"))
    assert dict(spec.variantSelections) == {"full": "dress", "outer": "jacket", "top": "tshirt", "bottom": "trousers"}
    assert list(stage.GetDefaultPrim().GetVariantSets().GetNames())[:4] == ["full", "outer", "top", "bottom"]
    assert "clip" in stage.GetDefaultPrim().GetVariantSets().GetNames()  # the avatar's, through the reference


def test_every_garment_prim_is_a_model(dressed):
    outfits = [{"full": "dress", "outer": "jacket"}, {"full": "none", "outer": "jacket", "top": "vest"},
               {"full": "none", "top": "tshirt", "bottom": "trousers"}]
    for outfit in outfits:
        stage = compose(dressed["look"], **outfit)
        for slot, name in outfit.items():
            if name == "none":
                continue
            prim = stage.GetPrimAtPath(f"{GARMENTS}/{slot}/{name}")
            assert Usd.ModelAPI(prim).IsModel() and Usd.ModelAPI(prim).GetKind() == "component", prim
            assert prim.HasAPI("FitOnGarmentAPI") and prim.IsA(UsdGeom.Xform)
            assert Usd.ModelAPI(prim.GetParent()).IsGroup()


def test_each_garment_mesh_has_its_own_joint_order_and_the_skeleton_is_bound_once(dressed):
    stage = compose(dressed["look"], full="none")
    skel_joints = list(UsdSkel.Skeleton(stage.GetPrimAtPath("/Look/Character/Skeleton")).GetJointsAttr().Get())
    cloth = stage.GetPrimAtPath(f"{GARMENTS}/top/tshirt/Cloth")
    binding = UsdSkel.BindingAPI(cloth)
    own = list(binding.GetJointsAttr().Get())
    assert 0 < len(own) < len(skel_joints) and own == sorted(own, key=skel_joints.index)
    indices = np.asarray(binding.GetJointIndicesPrimvar().Get())
    assert indices.max() < len(own) and binding.GetJointIndicesPrimvar().GetInterpolation() == "vertex"
    assert not binding.GetSkeletonRel().HasAuthoredTargets()
    bound = [p.GetPath().pathString for p in stage.Traverse() if UsdSkel.BindingAPI(p).GetSkeletonRel()
             and UsdSkel.BindingAPI(p).GetSkeletonRel().HasAuthoredTargets()]
    assert bound == ["/Look/Character"]


def test_the_look_validates(dressed, capsys):
    assert main(["validate", str(dressed["look"])]) == 0, capsys.readouterr().out


def test_garment_points_follow_the_arms_raise_clip_like_the_skin_under_them(dressed):
    stage = compose(dressed["look"], full="none", clip="arms_raise")
    rest = compose(dressed["look"], full="none", clip="rest")
    raised, still = skinned_points(stage, 24.0), skinned_points(rest, 1.0)
    key = f"{GARMENTS}/top/tshirt/Cloth"
    move = np.linalg.norm(raised[key] - still[key], axis=1)
    sleeves = slice(60, 180)  # the two sleeve tubes, after the 60 torso points
    assert np.median(move[sleeves]) > 0.05 and np.median(move[:12]) < 0.01  # sleeves rise, the hem stays
    # a garment vertex moves as the skin vertex whose influences it copied
    body_key = "/Look/Character/Body/Skin"
    _, nearest = cKDTree(still[body_key]).query(still[key])
    skin_move = raised[body_key][nearest] - still[body_key][nearest]
    offset = np.linalg.norm((raised[key] - still[key]) - skin_move, axis=1)
    assert np.median(offset[sleeves]) < 0.15 * np.median(move[sleeves]), (np.median(offset[sleeves]),
                                                                          np.median(move[sleeves]))


def test_switching_variants_in_the_session_layer_leaves_the_look_file_alone(dressed):
    before = dressed["look"].read_bytes()
    stage = compose(dressed["look"], top="vest")
    assert stage.GetDefaultPrim().GetVariantSet("top").GetVariantSelection() == "vest"
    assert not stage.GetRootLayer().dirty and dressed["look"].read_bytes() == before


def test_write_look_refuses_a_garment_outside_the_catalogue_and_writes_nothing(dressed, tmp_path):
    odd = synthetic_fit(garment_of_tubes("scarf", "outer", "vest", 2, CATALOGUE["dress"][3]), dressed["body"])
    with pytest.raises(InputError, match="no garment 'scarf'.*dress, jacket, trousers, tshirt, vest"):
        write_look(dressed["avatar"], [odd], tmp_path / "x.usda", catalog=dressed["base"] / "catalog")
    wrong = dressed["fitted"][0]
    with pytest.raises(InputError, match="fills slot 'top', not 'bottom'"):
        write_look(dressed["avatar"], {"bottom": [wrong]}, tmp_path / "x.usda", catalog=dressed["base"] / "catalog")
    assert not list(tmp_path.iterdir())


@pytest.fixture
def fake_fit(monkeypatch):
    module = types.ModuleType("fiton_usd.garments.fit")
    module.fit_garment = synthetic_fit
    module.METHODS = ("surface", "regression", "drape")
    module.COLLISION_CLEARANCE = 0.002
    monkeypatch.setitem(sys.modules, "fiton_usd.garments.fit", module)


def test_fiton_dress_fits_inner_layers_first_and_writes_the_look(dressed, tmp_path, fake_fit, capsys):
    out = tmp_path / "looks" / "Day.usda"
    argv = ["dress", str(dressed["avatar"]), "--garments", "jacket,tshirt,trousers", "--out", str(out),
            "--catalog", str(dressed["base"] / "catalog")]
    assert main(argv) == 0
    text = capsys.readouterr().out
    lines = [line.split()[0] for line in text.splitlines()]
    # the shirt over the trousers, the jacket over both
    assert lines[:3] == ["trousers", "tshirt", "jacket"] and "over tshirt, trousers" in text
    stage = Usd.Stage.Open(str(out))
    assert look_variants(stage) == {"outer": ["none", "jacket"], "top": ["none", "tshirt"],
                                    "bottom": ["none", "trousers"]}
    assert garment_prims(stage) == {"tshirt", "trousers", "jacket"}
    assert main(["validate", str(out)]) == 0


@pytest.mark.parametrize(("garments", "method", "message"), [
    ("tshirt,cape", "surface", "no garment 'cape'.*garments there: dress, jacket, trousers, tshirt, vest"),
    ("tshirt,vest,tshirt", "surface", "tshirt given twice"),
    ("tshirt", "magic", "--method 'magic': choose one of surface, regression, drape"),
])
def test_fiton_dress_refuses_bad_input_with_exit_2(dressed, tmp_path, fake_fit, capsys, garments, method, message):
    out = tmp_path / "bad.usda"
    argv = ["dress", str(dressed["avatar"]), "--garments", garments, "--method", method, "--out", str(out),
            "--catalog", str(dressed["base"] / "catalog")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert __import__("re").search(message, err), err
    assert not out.exists()


def test_a_wardrobe_holds_every_garment_of_a_slot_as_a_variant_with_a_default_outfit(dressed, tmp_path, fake_fit,
                                                                                       capsys):
    out = tmp_path / "looks" / "All.usda"
    argv = ["dress", str(dressed["avatar"]), "--garments", "tshirt,vest,trousers,dress,jacket", "--out", str(out),
            "--catalog", str(dressed["base"] / "catalog")]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "jacket" in text and "over tshirt, vest, trousers, dress" in text  # the envelope of every inner option
    stage = Usd.Stage.Open(str(out))
    assert look_variants(stage) == {"full": ["none", "dress"], "outer": ["none", "jacket"],
                                    "top": ["none", "tshirt", "vest"], "bottom": ["none", "trousers"]}
    record = dict(stage.GetRootLayer().customLayerData)["fiton"]
    # a dress would hide the top and bottom given: the default outfit leaves it off
    assert dict(record["default"]) == {"top": "tshirt", "bottom": "trousers", "full": "none", "outer": "jacket"}
    root = stage.GetDefaultPrim()
    assert {s: root.GetVariantSet(s).GetVariantSelection() for s in record["default"]} == dict(record["default"])
    argv[-3:-2] = [str(tmp_path / "looks" / "Party.usda")]
    assert main([*argv, "--default", "full=dress"]) == 0
    party_stage = Usd.Stage.Open(str(tmp_path / "looks" / "Party.usda"))
    party = dict(party_stage.GetRootLayer().customLayerData)["fiton"]
    assert dict(party["default"]) == {"top": "none", "bottom": "none", "full": "dress", "outer": "jacket"}
    capsys.readouterr()
    assert main([*argv, "--default", "top=dress", "--force"]) == 2
    assert "'dress' is not a top garment of the look; choose one of tshirt, vest, none" in capsys.readouterr().err


def test_fiton_inspect_switches_variants_in_the_session_layer(dressed, capsys):
    assert main(["inspect", str(dressed["look"]), "--variant", "full=none", "--variant", "top=vest", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    meshes = {m["path"] for m in info["meshes"]}
    assert f"{GARMENTS}/top/vest/Cloth" in meshes and f"{GARMENTS}/top/tshirt/Cloth" not in meshes
    root = next(p for p in info["prims"] if p["path"] == "/Look")
    assert root["variantSets"]["top"]["selection"] == "vest"
    assert main(["inspect", str(dressed["look"]), "--variant", "top=cape"]) == 2
    assert "valid: none, tshirt, vest" in capsys.readouterr().err


def test_outfits_are_the_product_of_the_slots_or_a_reduced_set_of_whole_outfits():
    from fiton_usd.render.render import outfit_label, outfits

    small = outfits({"top": ["none", "tshirt"], "bottom": ["none", "trousers"]})
    assert [outfit_label(o) for o in small] == ["bottom-trousers", "top-tshirt", "top-tshirt_bottom-trousers"]
    variants = {"full": ["none", "dress"], "outer": ["none", "jacket"], "top": ["none", "tshirt", "vest"],
                "bottom": ["none", "trousers"]}
    default = {"full": "dress", "outer": "jacket", "top": "tshirt", "bottom": "trousers"}
    big = outfits(variants, default, limit=12)  # 13 distinct pictures > 12: reduced
    labels = [outfit_label(o) for o in big]
    assert labels[:4] == ["full-dress_outer-jacket", "full-dress", "outer-jacket_top-tshirt_bottom-trousers",
                          "outer-jacket_top-vest_bottom-trousers"]  # the default, then one slot changed
    assert len(labels) == 12 and len(outfits(variants, default)) == 13  # 16 by default: the whole product
    assert not any("full" in label and "top" in label for label in labels)  # a dress hides the top


def test_render_all_variants_writes_one_still_per_outfit_and_a_sheet(dressed, tmp_path, capsys):
    look = write_look(dressed["avatar"], [f for f in dressed["fitted"] if f.garment.info.id in ("tshirt", "trousers")],
                      tmp_path / "Two.usda", catalog=dressed["base"] / "catalog")
    argv = ["render", str(look), "--all-variants", "--size", "32", "--spp", "1", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    names = sorted(p.name for p in (tmp_path / "r").glob("*.png"))
    assert names == ["Two_bottom-trousers.png", "Two_outfits_sheet.png", "Two_top-tshirt.png",
                     "Two_top-tshirt_bottom-trousers.png"]
    from fiton_usd.imageio import read_image

    sheet = read_image(tmp_path / "r" / "Two_outfits_sheet.png")
    assert sheet.shape[1] == 64 and sheet.shape[0] > 64  # 2x2 stills of 32 px, each over its label band
    assert main(["render", str(dressed["avatar"]), "--all-variants", "--out", str(tmp_path / "r2")]) == 2
