"""``fiton inspect`` and ``fiton package`` on a generated avatar."""

from __future__ import annotations

import json
import zipfile

import pytest
from pxr import Usd

from fiton_usd.assemble import body_avatar
from fiton_usd.cli.main import main
from fiton_usd.usd import write_avatar


@pytest.fixture(scope="module")
def stage_path(open_body, tmp_path_factory):
    return write_avatar(body_avatar(open_body, name="Ivo", texture_size=32),
                        tmp_path_factory.mktemp("avatars") / "Ivo")


def test_inspect_json_reports_what_a_td_looks_at(stage_path, capsys):
    assert main(["inspect", "--json", "--history", str(stage_path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["defaultPrim"] == "/Ivo" and info["upAxis"] == "Y" and info["timeRange"] == [1.0, 48.0]
    root = next(p for p in info["prims"] if p["path"] == "/Ivo")
    assert root["kind"] == "assembly" and root["variantSets"]["clip"]["selection"] == "rest"
    assert info["skeletons"][0]["joints"] == 53
    skin = next(m for m in info["meshes"] if m["path"].endswith("/Skin"))
    assert skin["points"] == 13380 and skin["skinning"]["interpolation"] == "vertex"
    assert all(t["resolved"] for m in info["materials"] for t in m["textures"])
    assert {c["path"].rsplit("/", 1)[-1]: c["frames"] for c in info["clips"]}["arms_raise"] == 48
    assert [h["step"] for h in info["history"]] == ["root", "materials", "body"]
    assert info["history"][2]["figures"]["joints"] == 53


def test_inspect_text_names_the_layers(stage_path, capsys):
    assert main(["inspect", "--history", str(stage_path)]) == 0
    out = capsys.readouterr().out
    assert "Skin (Mesh)" in out and "build layers" in out and "materials.usda" in out


def test_package_keeps_variant_sets_and_textures(stage_path, tmp_path, capsys):
    out = tmp_path / "Ivo.usdz"
    assert main(["package", str(stage_path), "--usdz", str(out)]) == 0
    assert "usdz validators passed" in capsys.readouterr().out
    names = zipfile.ZipFile(out).namelist()
    assert names[0] == "Ivo.usda" and "textures/skin.png" in names
    stage = Usd.Stage.Open(str(out))
    assert set(stage.GetDefaultPrim().GetVariantSet("clip").GetVariantNames()) >= {"rest", "tpose"}


def test_arkit_package_flattens_one_selection(stage_path, tmp_path, capsys):
    out = tmp_path / "Ivo_ar.usdz"
    assert main(["package", str(stage_path), "--usdz", str(out), "--arkit", "--variant", "clip=tpose"]) == 0
    stage = Usd.Stage.Open(str(out))
    assert not stage.GetDefaultPrim().GetVariantSets().GetNames()
    assert zipfile.ZipFile(out).namelist()[0] == "Ivo.usdc"


def test_package_bad_input_exits_2_and_writes_nothing(stage_path, tmp_path, capsys):
    assert main(["package", str(stage_path), "--usdz", str(tmp_path / "x.zip")]) == 2
    assert main(["package", str(stage_path), "--usdz", str(tmp_path / "x.usdz"), "--arkit",
                 "--variant", "clip=moonwalk"]) == 2
    assert "valid: apose, arms_raise, rest, tpose" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
