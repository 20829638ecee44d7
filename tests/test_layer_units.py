"""Every layer fiton writes states its units: ``metersPerUnit = 1`` and ``upAxis = "Y"`` (issue 14).

A user may open any of them on its own: an avatar's build step, a look's fitted
garments, a garment's or a hairstyle's data layer. Blender's USD import reads
the units from the layer it opens only (``docs/clients.md``), so a layer
without them comes in at Blender's defaults: centimetres read as metres or Z up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, UsdGeom

from fiton_usd.cli.main import main
from fiton_usd.hair.catalog import load_style
from fiton_usd.hair.strands import grow_strands
from fiton_usd.hair.transfer import grow_for_avatar
from fiton_usd.pipeline import AvatarRequest, make_avatar
from fiton_usd.usd import write_avatar
from fiton_usd.usd.garment import read_garment, write_garment
from fiton_usd.usd.hair import write_hair_asset

ROOT = Path(__file__).resolve().parents[1]
USD_SUFFIXES = (".usda", ".usdc", ".usdz")


@pytest.fixture(scope="module")
def written(open_body, tmp_path_factory) -> Path:
    """A folder holding one of each output: a head-stitched avatar with hair, a look, a package, assets."""
    out = tmp_path_factory.mktemp("units")
    avatar = make_avatar(AvatarRequest(name="Kai", model=open_body, head="open-head",
                                       expression={"jawOpen": 0.2}, texture_size=64))
    # hair as make_avatar grows it, thinned: the layer is what is checked, not the strands
    avatar.hair = {"short01": grow_for_avatar("short01", open_body, np.asarray(avatar.record["shape"]), avatar,
                                              density=0.05)}
    avatar.hair_selection = "short01"
    root = write_avatar(avatar, out / "Kai")
    assert main(["dress", str(root), "--garments", "tshirt", "--out", str(out / "looks" / "Kai.usda")]) == 0
    assert main(["package", str(root), "--usdz", str(out / "Kai.usdz")]) == 0
    write_garment(read_garment(ROOT / "catalog" / "tshirt" / "tshirt.usda"), out / "garments" / "tshirt")
    strands = grow_strands(load_style("short01"), open_body, None, density=0.05)
    write_hair_asset(strands, out / "hair" / "short01" / "short01.usda")
    return out


def _units(layer: Sdf.Layer) -> tuple:
    info = layer.pseudoRoot
    return (info.GetInfo(UsdGeom.Tokens.metersPerUnit) if info.HasInfo(UsdGeom.Tokens.metersPerUnit) else None,
            info.GetInfo(UsdGeom.Tokens.upAxis) if info.HasInfo(UsdGeom.Tokens.upAxis) else None)


def test_every_layer_a_user_opens_states_metres_and_y_up(written):
    layers = sorted(p for p in written.rglob("*") if p.suffix in USD_SUFFIXES)
    names = {p.relative_to(written).as_posix() for p in layers}
    # one of each kind was written: build steps, the look's fitted garments, data layers, the package
    assert {"Kai/Kai.usda", "Kai/body.usdc", "Kai/rig.usdc", "Kai/hair.usdc", "looks/Kai.usda",
            "looks/Kai.fitted.usdc", "Kai.usdz", "garments/tshirt/tshirt.data.usdc",
            "hair/short01/short01.data.usdc"} <= names
    wrong = {}
    for path in layers:
        layer = Sdf.Layer.FindOrOpen(str(path))
        assert layer is not None, f"{path}: USD cannot open it"
        meters, up = _units(layer)
        if meters is None or not np.isclose(meters, 1.0) or up != "Y":
            wrong[path.relative_to(written).as_posix()] = {"metersPerUnit": meters, "upAxis": up}
    assert not wrong, f"layers without metersPerUnit = 1 and upAxis = 'Y' authored: {wrong}"
