"""Our assets as an independent checker reads them: NVIDIA's Omniverse Asset Validator, every variant.

The four assets of issue 11 (a default avatar, a head-stitched one, a three-garment
look on it and a usdz) get 0 failures and 0 warnings from the validator's default
rules over every combination of their variant selections (its ``--variants``). The
look's 48 combinations (8 outfits x 6 clips) take 25-45 s that way; a clip variant
only retargets the skeleton's animation source, checked on the avatar the look
references, so the look is checked in each of its 8 outfits (selected in the session
layer), each in its default clip.
"""

from __future__ import annotations

import itertools
import logging
import sys

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

from fiton_usd.cli.main import main
from fiton_usd.usd import validate as validate_module
from fiton_usd.usd.validate import ASSET_VALIDATOR_PREFIX, asset_validator_findings, validate_stage

oav = pytest.importorskip("omni.asset_validator", reason="install fiton-usd[validate] (tools/setup_venv.sh does)")


@pytest.fixture(scope="module")
def assets(tmp_path_factory):
    """The four assets, written by the commands a user runs: name → file."""
    x = tmp_path_factory.mktemp("assets")
    commands = [
        ["avatar", "--name", "Default", "--texture-size", "256", "--out", str(x / "Default")],
        ["avatar", "--head", "open-head", "--head-identity", "1,-0.5,0.5", "--expression", "jawOpen=0.2",
         "--texture-size", "256", "--name", "Kai", "--out", str(x / "Kai")],
        ["dress", str(x / "Kai" / "Kai.usda"), "--garments", "tshirt,trousers,jacket",
         "--out", str(x / "looks" / "Kai.usda")],
        ["package", str(x / "Default" / "Default.usda"), "--usdz", str(x / "Default.usdz")],
    ]
    for argv in commands:
        assert main(argv) == 0, argv
    return {"default avatar": x / "Default" / "Default.usda", "head avatar": x / "Kai" / "Kai.usda",
            "three-garment look": x / "looks" / "Kai.usda", "usdz": x / "Default.usdz"}


@pytest.mark.parametrize("name", ["default avatar", "head avatar", "usdz"])
def test_asset_has_no_failures_or_warnings_in_any_variant(assets, name):
    findings = asset_validator_findings(Usd.Stage.Open(str(assets[name])), variants=True)
    assert findings == [], "\n".join(map(str, findings))


def test_look_has_no_failures_or_warnings_in_any_outfit(assets):
    stage = Usd.Stage.Open(str(assets["three-garment look"]))
    sets = stage.GetDefaultPrim().GetVariantSets()
    slots = [s for s in ("outer", "top", "bottom") if sets.HasVariantSet(s)]
    assert len(slots) == 3
    choices = [sets.GetVariantSet(s).GetVariantNames() for s in slots]
    for outfit in itertools.product(*choices):
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            for slot, value in zip(slots, outfit, strict=True):
                sets.GetVariantSet(slot).SetVariantSelection(value)
        findings = asset_validator_findings(stage)
        assert findings == [], f"{dict(zip(slots, outfit, strict=True))}:\n" + "\n".join(map(str, findings))


def test_a_packaged_look_passes_usdzs_and_the_validators_rules(assets, tmp_path):
    # the garments' patterns are named by a string, so the packager leaves the JSON out
    package = tmp_path / "Look.usdz"
    assert main(["package", str(assets["three-garment look"]), "--usdz", str(package)]) == 0
    stage = Usd.Stage.Open(str(package))
    assert not [f for f in validate_stage(stage) if f.severity == "error"]
    findings = asset_validator_findings(stage)
    assert findings == [], "\n".join(map(str, findings))


def test_avatar_layers_with_heavy_data_are_crate_files_and_the_rest_stays_text(assets):
    stage = Usd.Stage.Open(str(assets["head avatar"]))
    names = [p.rsplit("/", 1)[-1] for p in stage.GetRootLayer().subLayerPaths]
    assert names == ["materials.usda", "rig.usdc", "stitch.usdc", "align.usda", "cut.usdc", "body.usdc"]
    formats = {layer.realPath.rsplit("/", 1)[-1]: layer.GetFileFormat().formatId
               for layer in stage.GetLayerStack(includeSessionLayers=False)}
    assert formats == {"Kai.usda": "usda", "materials.usda": "usda", "align.usda": "usda",
                       "rig.usdc": "usdc", "stitch.usdc": "usdc", "cut.usdc": "usdc", "body.usdc": "usdc"}


def test_every_st_is_indexed_with_each_value_once_and_used(assets):
    stage = Usd.Stage.Open(str(assets["three-garment look"]))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) >= 5  # stitched skin and eyes, three garments
    for prim in meshes:
        st = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
        if not st or not st.HasValue():
            continue
        values, indices = np.asarray(st.Get()), np.asarray(st.GetIndices())
        assert st.IsIndexed(), prim.GetPath()
        assert len(np.unique(values, axis=0)) == len(values), prim.GetPath()
        assert np.array_equal(np.unique(indices), np.arange(len(values))), prim.GetPath()


def _unreferenced_st_stage() -> Usd.Stage:
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/M")
    stage.SetDefaultPrim(root.GetPrim())
    Usd.ModelAPI(root).SetKind("component")
    mesh = UsdGeom.Mesh.Define(stage, "/M/Tri")
    mesh.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (0, 1, 0)]))
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    mesh.CreateExtentAttr(Vt.Vec3fArray([(0, 0, 0), (1, 1, 0)]))
    mesh.CreateNormalsAttr(Vt.Vec3fArray([(0, 0, 1)] * 3))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                 UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray([(0, 0), (1, 0), (0, 1), (5, 5)]))  # the last value: no index uses it
    st.SetIndices(Vt.IntArray([0, 1, 2]))
    return stage


def test_validate_reports_the_validators_findings_as_ours_with_the_prim_path():
    findings = validate_stage(_unreferenced_st_stage())
    hits = [f for f in findings if f.rule == ASSET_VALIDATOR_PREFIX + "UnusedPrimvarChecker"]
    assert len(hits) == 1 and hits[0].severity == "warning" and hits[0].site == "/M/Tri"
    assert hits[0].message.startswith("</M/Tri>:")


def test_without_the_validator_validate_says_so_once_and_runs_our_rules(monkeypatch, caplog):
    monkeypatch.setitem(sys.modules, "omni.asset_validator", None)  # import raises ModuleNotFoundError
    monkeypatch.setattr(validate_module, "_missing_said", False)
    stage = _unreferenced_st_stage()
    with caplog.at_level(logging.INFO, logger=validate_module.__name__):
        first, second = validate_stage(stage), validate_stage(stage)
    said = [r for r in caplog.records if "Asset Validator is not installed" in r.getMessage()]
    assert len(said) == 1 and said[0].levelno == logging.INFO
    assert first == second and not any(f.rule.startswith(ASSET_VALIDATOR_PREFIX) for f in first)
