"""Shoes: the catalogue's MakeHuman pairs fitted rigidly to any open body, out of the foot, soles on the floor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from fiton_usd.assemble import body_avatar
from fiton_usd.errors import InputError
from fiton_usd.garments import shoes
from fiton_usd.garments.body import body_of_shape, template_body
from fiton_usd.garments.skinning import linear_blend_skin, pose_body
from fiton_usd.hair._surface import signed_distance
from fiton_usd.models.mhclo import parse_mhclo, place_proxy
from fiton_usd.usd import write_avatar
from fiton_usd.usd.garment import get_garment, list_garments, read_garment, write_garment
from fiton_usd.usd.look import write_look
from fiton_usd.usd.skel import skinned_points

SHOES = ("shoes01", "shoes02", "shoes03")
#: open-body shapes (σ): the template, 2.05 m, 1.41 m, and a heavy build (β₁, β₂ at +2σ).
BODIES = {"default": None, "tall": [1.0], "short": [-1.0], "heavy": [0.0, 2.0, 2.0]}
#: The issue's figures: soles within 5 mm of the floor, ≤ 0.5 % of shoe points > 1 mm inside the skin.
SOLE_TOLERANCE = 0.005
INSIDE_DEPTH = 0.001
INSIDE_SHARE = 0.005


@pytest.fixture(scope="module")
def fits():
    """``(shoe id, body name) → (FittedGarment, BodySurface)``, fitted once."""
    out = {}
    for sid in SHOES:
        garment, _ = get_garment(sid)
        for name, shape in BODIES.items():
            body = body_of_shape(None if shape is None else np.array(shape, dtype=float))
            out[sid, name] = shoes.fit_shoe(garment, body), body
    return out


def inside_share(points, body) -> float:
    d = signed_distance(np.asarray(points, dtype=np.float64), body.points, body.triangles, within=0.05)
    return float(np.mean(d < -INSIDE_DEPTH))


def test_catalogue_has_three_shoes_in_the_feet_slot():
    infos = {info.id: info for info in list_garments()}
    for sid in SHOES:
        assert (infos[sid].slot, infos[sid].category, infos[sid].layer) == ("feet", "shoes", 0)
        assert infos[sid].texture is None and max(infos[sid].colour) > 0.02  # procedural, not black


@pytest.mark.parametrize("name", list(BODIES))
@pytest.mark.parametrize("sid", SHOES)
def test_soles_rest_on_the_floor_after_the_lift(fits, sid, name):
    fitted, body = fits[sid, name]
    lift = fitted.figures["floor_lift_m"]
    assert lift > 0.005  # every pair has a sole under the foot
    for side, mask in shoes.shoe_sides(fitted.points).items():
        assert abs(fitted.points[mask, 1].min() + lift) <= SOLE_TOLERANCE, side


@pytest.mark.parametrize("name", list(BODIES))
@pytest.mark.parametrize("sid", SHOES)
def test_shoe_keeps_out_of_the_foot_and_covers_it(fits, sid, name):
    fitted, body = fits[sid, name]
    assert inside_share(fitted.points, body) <= INSIDE_SHARE
    assert fitted.figures["inside_share"] <= INSIDE_SHARE
    assert fitted.figures["skin_showing"] <= 10  # of ~2,000 skin points under the pair


def test_a_taller_body_gets_longer_shoes_and_a_thicker_sole(fits):
    short, tall = fits["shoes02", "short"][0], fits["shoes02", "tall"][0]
    assert np.ptp(tall.points[:, 2]) > np.ptp(short.points[:, 2]) * 1.1
    assert tall.figures["floor_lift_m"] > short.figures["floor_lift_m"]


def test_shoe_points_follow_the_foot_under_a_pose(fits):
    fitted, body = fits["shoes01", "default"]
    names = list(body.joint_names)
    pose = np.zeros((len(names), 3))
    pose[names.index("foot_l")] = [0.35, 0.0, 0.0]  # the left ankle bends 20°
    posed_body, transforms = pose_body(body, pose)
    posed = linear_blend_skin(fitted.points, fitted.joint_indices, fitted.joint_weights, transforms)
    left = shoes.shoe_sides(fitted.points)["l"]
    moved = np.linalg.norm(posed[left] - fitted.points[left], axis=1)
    assert np.median(moved) > 0.01  # the left shoe turned with the foot ...
    # ... the right one stayed (to 0.1 mm: open-body's own skin weights leak up to 0.2 % across the feet)
    assert np.allclose(posed[~left], fitted.points[~left], atol=1e-4)
    posed_surface = dataclasses.replace(body, points=posed_body)
    assert inside_share(posed[left], posed_surface) <= INSIDE_SHARE


def test_shoe_asset_round_trips_with_slot_feet(tmp_path):
    garment, _ = get_garment("shoes03")
    back = read_garment(write_garment(garment, tmp_path / "shoes03"))
    assert (back.info.slot, back.info.category, back.info.name) == ("feet", "shoes", "Black oxford")
    np.testing.assert_allclose(back.mesh.points, garment.mesh.points, atol=1e-6)
    np.testing.assert_array_equal(back.mesh.triangles, garment.mesh.triangles)


def test_catalogue_shoe_material_is_a_preview_surface_with_its_own_roughness():
    _, path = get_garment("shoes03")
    stage = Usd.Stage.Open(str(path))
    shader = stage.GetPrimAtPath("/shoes03/Looks/Fabric/PreviewSurface")
    assert shader.GetAttribute("info:id").Get() == "UsdPreviewSurface"
    assert shader.GetAttribute("inputs:roughness").Get() == pytest.approx(0.35)


def test_shoe_on_an_avatar_of_another_body_model_names_it():
    body = dataclasses.replace(template_body(), model="SMPL_NEUTRAL.npz")
    garment, _ = get_garment("shoes01")
    with pytest.raises(InputError, match="SMPL_NEUTRAL.npz"):
        shoes.fit_shoe(garment, body)


def test_fit_shoe_refuses_a_garment_of_another_slot():
    garment, _ = get_garment("shoes01")
    top = dataclasses.replace(garment, info=dataclasses.replace(garment.info, slot="top"))
    with pytest.raises(InputError, match="'top'"):
        shoes.fit_shoe(top, template_body())


def test_shod_look_stands_on_the_floor_in_every_frame_of_arms_raise(tmp_path, open_body):
    avatar = write_avatar(body_avatar(open_body, name="Ada", texture_size=16), tmp_path / "avatars" / "Ada")
    from fiton_usd.usd.look import read_body

    body = read_body(avatar)
    fitted = shoes.fit_shoe(get_garment("shoes02")[0], body)
    stage = Usd.Stage.Open(str(write_look(avatar, [fitted], tmp_path / "looks" / "shod.usda")))
    stage.GetDefaultPrim().GetVariantSet("clip").SetVariantSelection("arms_raise")
    mesh = "/shod/Character/Garments/feet/shoes02/Cloth"
    assert UsdGeom.Mesh(stage.GetPrimAtPath(mesh))
    for frame in range(int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()) + 1, 8):
        points = skinned_points(stage, frame)
        assert abs(points[mesh][:, 1].min()) <= SOLE_TOLERANCE, frame
        skin = max((p for k, p in points.items() if "/Body/" in k), key=len)
        assert skin[:, 1].min() >= fitted.figures["floor_lift_m"] - SOLE_TOLERANCE  # the bare foot is lifted


MHCLO = """# a proxy of three vertices on a four-vertex base mesh
name tiny
obj_file tiny.obj
x_scale 0 1 1.0
y_scale 0 2 1.0
z_scale 0 3 2.0
verts 0
0 1 2  0.5 0.25 0.25  0.0 1.0 0.0
3
1 2 3  1.0 0.0 0.0  0.0 0.0 1.0
delete_verts
0 - 2 3
"""


def test_mhclo_places_proxy_vertices_by_weights_and_scaled_offsets():
    proxy = parse_mhclo(MHCLO)
    assert proxy.name == "tiny" and proxy.header["obj_file"] == "tiny.obj"
    np.testing.assert_array_equal(proxy.delete_verts, [0, 1, 2, 3])
    base = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 4.0]])  # decimetres
    placed = place_proxy(proxy, base)
    ground = -np.array([0.0, -8.18305, 0.0]) * 0.1  # MakeHuman's ground to y = 0, decimetres to metres
    expected = np.array([[0.5, 0.75 + 3.0, 0.0], [0.0, 0.0, 4.0], [2.0, 0.0, 4.0 / 2.0]]) * 0.1 + ground
    np.testing.assert_allclose(placed, expected, atol=1e-12)


def test_mhclo_without_vertices_is_refused_naming_the_file():
    with pytest.raises(InputError, match="broken.mhclo"):
        parse_mhclo("name broken\nx_scale 0 1 1\n", source="broken.mhclo")
