"""Pattern files: the catalogue loads, bad files are refused with messages naming the field, Bézier geometry."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from fiton_usd.errors import InputError
from fiton_usd.garments import CATEGORIES, SLOTS
from fiton_usd.garments.pattern import FORMAT, edge_length, load_pattern, panel_area_cm2, parse_pattern
from fiton_usd.garments.placement import ANCHORS, anchor_frames, euler_xyz

ROOT = Path(__file__).resolve().parents[1]
CATALOGUE = ("tshirt", "longsleeve", "trousers", "shorts", "skirt", "dress", "jacket")
BAD = ROOT / "tests" / "data" / "patterns" / "bad"

TUBE = {
    "format": FORMAT,
    "info": {"id": "tube", "name": "Tube", "category": "skirt", "slot": "bottom"},
    "fabric": {"name": "cotton", "stretch": 2000, "shear": 200, "bend": 2e-6, "density": 0.18,
               "thickness": 0.001, "friction": 0.4},
    "panels": [
        {"name": "front", "vertices": [[-20, -20], [20, -20], [20, 20], [-20, 20]],
         "placement": {"anchor": "hips_front", "offset_cm": [0, 0, 22], "wrap_radius_cm": 20}},
        {"name": "back", "vertices": [[-20, -20], [20, -20], [20, 20], [-20, 20]],
         "placement": {"anchor": "hips_back", "offset_cm": [0, 0, 18], "wrap_radius_cm": 20}}],
    "stitches": [{"a": ["front", 1], "b": ["back", 3]}, {"a": ["front", 3], "b": ["back", 1]}],
}


@pytest.mark.parametrize("gid", CATALOGUE)
def test_every_catalogue_pattern_loads_with_valid_metadata(gid):
    p = load_pattern(ROOT / "catalog" / gid / f"{gid}.pattern.json")
    assert p.info.id == gid
    assert p.info.category in CATEGORIES and p.info.slot in SLOTS
    assert len(p.panels) >= 2 and p.stitches
    assert all(panel_area_cm2(panel) > 0 for panel in p.panels)


def test_catalogue_slots_and_layers_are_the_ones_the_look_needs():
    info = {gid: load_pattern(ROOT / "catalog" / gid / f"{gid}.pattern.json").info for gid in CATALOGUE}
    assert (info["tshirt"].category, info["tshirt"].slot, info["tshirt"].layer) == ("short_sleeve_top", "top", 0)
    assert info["longsleeve"].category == "long_sleeve_top"
    assert {info[g].slot for g in ("trousers", "shorts", "skirt")} == {"bottom"}
    assert info["dress"].slot == "full"
    assert (info["jacket"].category, info["jacket"].slot, info["jacket"].layer) == ("long_sleeve_outwear", "outer", 1)


@pytest.mark.parametrize("name, expected", [
    ("unknown_field", ["bad/unknown_field.json", "panels[1].placement.wrap_radius", "unknown field", "wrap_radius_cm"]),
    ("bad_category", ["info.category", "'jumpsuit'", "short_sleeve_top"]),
    ("stitch_length_mismatch", ["stitches[0]", "'front'", "'back'", "40.00 cm", "46.00 cm"]),
    ("self_intersecting_panel", ["panels[0].vertices", "'front'", "edges 1 and 3 cross"]),
    ("missing_field", ["fabric.density", "missing required field"]),
    ("edge_sewn_twice", ["stitches[2].b", "edge 3 of panel 'back'", "already sewn by stitches[0]"]),
    ("degenerate_edge", ["panels[0].edges[2]", "degenerate", "merge corners 2 and 3"]),
    ("unknown_anchor", ["panels[0].placement.anchor", "'belly'", "chest_front"]),
    ("wrong_type", ["panels[0].edges[1].curve[1]", "expected a list of 2 numbers", "'x'"]),
    ("non_positive_fabric", ["fabric.bend", "must be positive", "0"]),
])
def test_bad_fixtures_raise_input_error_naming_the_field(name, expected):
    with pytest.raises(InputError) as err:
        load_pattern(BAD / f"{name}.json")
    for text in expected:
        assert text in str(err.value), str(err.value)


def test_clockwise_panel_is_refused_with_the_fix():
    d = copy.deepcopy(TUBE)
    d["panels"][0]["vertices"] = d["panels"][0]["vertices"][::-1]
    with pytest.raises(InputError, match="clockwise.*counter-clockwise"):
        parse_pattern(d, "cw.json")


def test_unreadable_and_invalid_json_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        load_pattern(tmp_path / "missing.pattern.json")
    bad = tmp_path / "broken.pattern.json"
    bad.write_text("{\"format\": ")
    with pytest.raises(InputError, match="not valid JSON"):
        load_pattern(bad)


def test_a_bezier_quarter_circle_has_the_arc_length_and_area_of_the_circle():
    k = 0.5522847498 * 10.0  # the standard cubic approximation of a quarter circle of radius 10
    d = copy.deepcopy(TUBE)
    d["panels"][0] = {"name": "quarter", "vertices": [[0, 0], [10, 0], [0, 10]],
                      "edges": [{}, {"curve": [[10, k], [k, 10]]}, {}], "placement": {"anchor": "hips_front"}}
    d["stitches"] = []
    p = parse_pattern(d)
    assert edge_length(p.panels[0], 1) == pytest.approx(np.pi * 5.0, rel=1e-3)
    assert panel_area_cm2(p.panels[0]) == pytest.approx(np.pi * 25.0, rel=1e-3)


def test_a_stitch_within_the_length_tolerance_is_accepted():
    d = copy.deepcopy(TUBE)
    d["panels"][1]["vertices"] = [[-20, -20], [20, -20], [20, 21.5], [-20, 21.5]]  # 41.5 vs 40 cm: < 5 %
    assert len(parse_pattern(d).stitches) == 2


def test_anchor_frames_are_rotations_at_the_named_joints():
    from fiton_usd.models import load

    m = load("open-body")
    out = m.forward(shape=None)
    frames = anchor_frames(m.joint_names, out.joints)
    assert set(frames) == set(ANCHORS)
    for _origin, rot in frames.values():
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
    names = list(m.joint_names)
    np.testing.assert_allclose(frames["chest_front"][0], out.joints[names.index("spine_03")])
    bone = out.joints[names.index("lowerarm_l")] - out.joints[names.index("upperarm_l")]
    np.testing.assert_allclose(frames["upperarm_l"][1][:, 0], bone / np.linalg.norm(bone), atol=1e-12)
    assert frames["chest_back"][1][:, 2] @ [0, 0, 1] == pytest.approx(-1.0)


def test_euler_angles_apply_x_then_y_then_z():
    r = euler_xyz([90, 0, 90])
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1], atol=1e-12)   # x turns y to z, z leaves it
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)   # x leaves x, z turns it to y


def test_catalogue_files_are_plain_json_of_this_format():
    for gid in CATALOGUE:
        data = json.loads((ROOT / "catalog" / gid / f"{gid}.pattern.json").read_text())
        assert data["format"] == FORMAT
