"""Garment assets: the stage written for a catalogue garment, read back, validated, listed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdShade

from fiton_usd.cli.main import main
from fiton_usd.errors import InputError
from fiton_usd.garments import ClothMesh, Fabric, Garment, GarmentInfo
from fiton_usd.imageio import write_image
from fiton_usd.usd.garment import get_garment, list_garments, read_garment, write_garment
from fiton_usd.usd.validate import validate_stage

CATALOG = Path(__file__).resolve().parents[1] / "catalog"


def tube_garment(garment_id="tshirt", *, slot="top", category="short_sleeve_top", layer=0, around=16, along=6,
                 radius=0.2, y=(1.0, 1.45), texture=None, regression=None) -> Garment:
    """A closed-around, open-ended tube about the Y axis: two panels (front, back), face-varying UVs."""
    angles = np.linspace(0, 2 * np.pi, around, endpoint=False)
    heights = np.linspace(y[0], y[1], along)
    a, h = np.meshgrid(angles, heights)
    points = np.stack([radius * np.sin(a), h, radius * np.cos(a)], axis=-1).reshape(-1, 3)
    tris, rest = [], []
    for r in range(along - 1):
        for c in range(around):
            i, j = r * around + c, r * around + (c + 1) % around
            # flat panel coordinates: arc length around (the seam column unwrapped), height (1 UV unit = 1 m)
            u0, u1 = radius * angles[c], radius * (angles[c] + 2 * np.pi / around)
            v0, v1 = heights[r], heights[r + 1]
            tris += [[i, j, j + around], [i, j + around, i + around]]
            rest += [[[u0, v0], [u1, v0], [u1, v1]], [[u0, v0], [u1, v1], [u0, v1]]]
    tris, rest = np.array(tris), np.array(rest)
    face_panel = (np.arange(len(tris)) // 2 % around >= around // 2).astype(np.int64)
    mesh = ClothMesh(points=points, triangles=tris, rest_xy=rest, face_panel=face_panel,
                     panel_names=("front", "back"), attachments={"hem": np.arange(around)})
    info = GarmentInfo(id=garment_id, name=garment_id.title(), category=category, slot=slot, layer=layer,
                       size="M", colour=(0.2, 0.3, 0.6), texture=texture)
    return Garment(info=info, fabric=Fabric(name="jersey", stretch=1500.0), mesh=mesh, pattern=None,
                   regression=regression)


def test_garment_asset_round_trips_through_write_and_read(tmp_path):
    regression = {"scale": np.arange(6, dtype=np.float32).reshape(2, 3), "shapes": 10}
    garment = tube_garment(regression=regression)
    path = write_garment(garment, tmp_path / "tshirt")
    assert path == tmp_path / "tshirt" / "tshirt.usda"
    back = read_garment(path)
    assert back.info == garment.info
    assert back.fabric == garment.fabric and back.template == "open-body" and back.pattern is None
    np.testing.assert_allclose(back.mesh.points, garment.mesh.points, atol=1e-6)  # float32 in the file
    np.testing.assert_array_equal(back.mesh.triangles, garment.mesh.triangles)
    np.testing.assert_allclose(back.uv, garment.uv)
    np.testing.assert_array_equal(back.mesh.face_panel, garment.mesh.face_panel)
    assert back.mesh.panel_names == ("front", "back")
    np.testing.assert_array_equal(back.mesh.attachments["hem"], np.arange(16))
    assert back.regression["shapes"] == 10 and back.regression["scale"].dtype == np.float32
    np.testing.assert_array_equal(back.regression["scale"], regression["scale"])
    assert back.correction is None  # untrained


def test_the_surface_correction_round_trips_to_a_tenth_of_a_millimetre(tmp_path):
    from pxr import Vt

    from fiton_usd.garments import DrapeCorrection

    garment = tube_garment()
    coef = np.random.default_rng(2).normal(0, 0.01, (5, len(garment.mesh.points), 3)).astype(np.float32)
    garment.correction = DrapeCorrection(coef=coef, shape_limit=np.array([0.6, 2.0, 1.5]), stature_squared=True,
                                         bodies=24,
                                         train_error_mm=3.25, relax_steps=8, validation_error_mm=6.5, ridge=0.3)
    path = write_garment(garment, tmp_path / "tshirt")
    back = read_garment(path).correction
    assert (back.shape_dims, back.stature_squared, back.bodies, back.train_error_mm) == (3, True, 24, 3.25)
    assert (back.relax_steps, back.validation_error_mm, back.ridge) == (8, 6.5, 0.3)
    np.testing.assert_array_equal(back.shape_limit, [0.6, 2.0, 1.5])
    np.testing.assert_allclose(back.coef, coef, atol=0.6e-4)
    # a correction that does not match the Cloth points is refused, naming the attribute and the fix
    stage = Usd.Stage.Open(str(path))
    attr = stage.GetDefaultPrim().GetAttribute("fiton:garment:correction")
    attr.Set(Vt.Vec3fArray.FromNumpy(coef.reshape(-1, 3)[:-1]))
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match="fiton:garment:correction has .* retrain it"):
        read_garment(path)


def test_garment_stage_is_a_component_with_its_metadata_and_material(tmp_path):
    path = write_garment(tube_garment(), tmp_path)
    stage = Usd.Stage.Open(str(path))
    root = stage.GetDefaultPrim()
    assert root.GetPath().pathString == "/tshirt" and Usd.ModelAPI(root).GetKind() == "component"
    assert root.HasAPI("FitOnGarmentAPI") and root.GetAttribute("fiton:garment:slot").Get() == "top"
    assert json.loads(root.GetAttribute("fiton:garment:fabric").Get())["stretch"] == 1500.0
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    cloth = UsdGeom.Mesh(stage.GetPrimAtPath("/tshirt/Cloth"))
    assert cloth.GetDoubleSidedAttr().Get() is True
    assert UsdGeom.PrimvarsAPI(cloth).GetPrimvar("st").GetInterpolation() == "faceVarying"
    material, _ = UsdShade.MaterialBindingAPI(cloth.GetPrim()).ComputeBoundMaterial()
    assert material.GetPath().pathString == "/tshirt/Looks/Fabric"
    hint = UsdGeom.ModelAPI(root).GetExtentsHint()
    assert hint[0][1] == pytest.approx(1.0) and hint[1][1] == pytest.approx(1.45)


def test_garment_texture_is_copied_beside_the_asset_and_resolves(tmp_path):
    write_image(tmp_path / "src" / "stripes.png", np.full((8, 8, 3), 0.5, dtype=np.float32))
    garment = tube_garment(texture=str(tmp_path / "src" / "stripes.png"))
    path = write_garment(garment, tmp_path / "out")
    assert (tmp_path / "out" / "tshirt_stripes.png").is_file()
    back = read_garment(path)
    assert back.info.texture == str(tmp_path / "out" / "tshirt_stripes.png")
    assert main(["validate", str(path)]) == 0


def test_garment_asset_passes_fiton_validate_and_usds_own_validators(tmp_path, capsys):
    path = write_garment(tube_garment(), tmp_path)
    assert main(["validate", str(path), "--strict"]) == 0, capsys.readouterr().out
    # usdchecker's validators (UsdValidation, which replaced its ComplianceChecker) find nothing either
    assert validate_stage(Usd.Stage.Open(str(path))) == []


def test_invalid_garment_metadata_is_refused_with_the_choices(tmp_path):
    bad = tube_garment(category="top")
    with pytest.raises(InputError, match="category 'top' is not one of short_sleeve_top"):
        write_garment(bad, tmp_path)
    with pytest.raises(InputError, match="slot 'upper'"):
        write_garment(tube_garment(slot="upper"), tmp_path)
    with pytest.raises(InputError, match="not a valid USD prim name"):
        write_garment(tube_garment("t-shirt"), tmp_path)
    assert not list(tmp_path.iterdir())


def test_catalogue_lists_its_garments_and_names_them_in_errors(tmp_path, monkeypatch, capsys):
    write_garment(tube_garment("tshirt"), tmp_path / "tshirt")
    write_garment(tube_garment("trousers", slot="bottom", category="trousers"), tmp_path / "trousers")
    (tmp_path / "notes.usda").write_text("#usda 1.0\ndef Xform \"Other\" {}\n")
    assert [g.id for g in list_garments(tmp_path)] == ["trousers", "tshirt"]
    monkeypatch.setenv("FITON_CATALOG", str(tmp_path))
    garment, path = get_garment("trousers")
    assert garment.info.slot == "bottom" and path == tmp_path / "trousers" / "trousers.usda"
    with pytest.raises(InputError, match="no garment 'jacket'.*garments there: trousers, tshirt"):
        get_garment("jacket")
    assert main(["garment", "list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [g["id"] for g in listed["garments"]] == ["trousers", "tshirt"]
    assert main(["garment", "list", "--catalog", str(tmp_path / "empty")]) == 0
    assert "no garments" in capsys.readouterr().out


def _tube_obj(path, *, around=24, along=10):
    """An OBJ tube around the template torso, in cm (what a modelling tool might export)."""
    a, h = np.meshgrid(np.linspace(0, 2 * np.pi, around, endpoint=False), np.linspace(100, 145, along))
    pts = np.stack([19 * np.sin(a), h, 2 + 19 * np.cos(a)], -1).reshape(-1, 3)
    lines = [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in pts]
    for r in range(along - 1):
        for c in range(around):
            i, j = r * around + c + 1, r * around + (c + 1) % around + 1
            lines += [f"f {i} {j} {j + around}", f"f {i} {j + around} {i + around}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_fiton_garment_import_then_dress_end_to_end(tmp_path, capsys):
    catalog = tmp_path / "catalog"
    argv = ["garment", "import", str(_tube_obj(tmp_path / "tube.obj")), "--id", "tube", "--category", "vest",
            "--slot", "top", "--units", "cm", "--catalog", str(catalog)]
    assert main(argv) == 0
    assert (catalog / "tube" / "tube.usda").is_file() and "240 points" in capsys.readouterr().out
    assert main(["garment", "list", "--catalog", str(catalog), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["garments"][0]["category"] == "vest"
    assert main(["avatar", "--name", "Ada", "--out", str(tmp_path / "Ada"), "--texture-size", "16"]) == 0
    look = tmp_path / "looks" / "Ada.usda"
    assert main(["dress", str(tmp_path / "Ada" / "Ada.usda"), "--garments", "tube", "--catalog", str(catalog),
                 "--out", str(look)]) == 0
    assert "tube" in capsys.readouterr().out
    assert main(["validate", str(look)]) == 0
    stage = Usd.Stage.Open(str(look))
    cloth = UsdGeom.Mesh(stage.GetPrimAtPath("/Ada/Character/Garments/top/tube/Cloth"))
    assert len(cloth.GetPointsAttr().Get()) == 240


def test_fiton_garment_import_refuses_a_bad_category_with_exit_2(tmp_path, capsys):
    argv = ["garment", "import", str(_tube_obj(tmp_path / "tube.obj")), "--id", "tube", "--category", "top",
            "--slot", "top", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert "'top'" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_fiton_garment_build_writes_what_the_builder_returns(tmp_path, monkeypatch, capsys):
    import fiton_usd.garments.build as build

    pattern = tmp_path / "tee.json"
    data = json.loads((CATALOG / "tshirt" / "tshirt.pattern.json").read_text())
    data["info"]["id"] = "tee"  # a real pattern (the command reads its id first), another id
    pattern.write_text(json.dumps(data))
    calls = []

    def fake_build(path, *, resolution_cm=None):
        calls.append((path, resolution_cm))
        return tube_garment("tee")

    monkeypatch.setattr(build, "build_garment", fake_build)
    assert main(["garment", "build", str(pattern), "--resolution", "2", "--catalog", str(tmp_path / "cat")]) == 0
    assert calls == [(pattern, 2.0)] and (tmp_path / "cat" / "tee" / "tee.usda").is_file()
    # the id exists now: a rebuild needs --force, and is refused before the builder runs
    assert main(["garment", "build", str(pattern), "--catalog", str(tmp_path / "cat")]) == 2
    assert "--force" in capsys.readouterr().err and len(calls) == 1
    assert main(["garment", "build", str(pattern), "--catalog", str(tmp_path / "cat"), "--force"]) == 0
    assert len(calls) == 2
    assert main(["garment", "build", str(tmp_path / "missing.json")]) == 2
