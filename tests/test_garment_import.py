"""Importing garment meshes made elsewhere: formats, units, up axis, repair, registration, refusals."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

import fiton_usd.usd  # noqa: F401  (registers the importer's USD reader)
from fiton_usd.errors import InputError
from fiton_usd.garments import Garment
from fiton_usd.garments.body import template_body
from fiton_usd.garments.importer import (
    SUPPORTED_EXTENSIONS,
    UNITS,
    clean_mesh,
    import_garment,
    isometric_rest_xy,
    orient_outward,
)

DATA = Path(__file__).parent / "data" / "garments"
_spec = importlib.util.spec_from_file_location("make_fixtures", DATA / "make_fixtures.py")
fixtures = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fixtures)

ARGS = {"garment_id": "tube_shirt", "category": "vest", "slot": "top"}


@pytest.fixture(scope="module")
def body():
    return template_body()


def run(path, body, **kwargs):
    return import_garment(path, body=body, **{**ARGS, **kwargs})


def edge_lengths_3d(points, triangles):
    tri = points[triangles]
    return np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)


def edge_lengths_flat(rest_xy):
    return np.linalg.norm(rest_xy[:, [1, 2, 0]] - rest_xy, axis=2)


def outward_fraction(points, triangles):
    """Share of triangles whose normal points away from the tube's vertical axis."""
    tri = points[triangles]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centroid = tri.mean(axis=1)
    radial = centroid - points.mean(axis=0)
    radial[:, 1] = 0.0
    return float(np.mean(np.einsum("fi,fi->f", normal, radial) > 0))


def write_obj(path, points, faces):
    fixtures.write_obj(path, points, faces)
    return path


def test_an_obj_in_cm_is_detected_as_cm_and_registered(body):
    garment, report = run(DATA / "tube_shirt_cm.obj", body)
    assert isinstance(garment, Garment)
    assert (report["units"], report["units_source"], report["metres_per_unit"]) == ("cm", "detected", 0.01)
    # the fixture sits 3 cm right of the body centre: registration moves it back, not up or down
    np.testing.assert_allclose(report["registration_offset_m"], [-0.03, 0.0, 0.0], atol=1e-3)
    expected, _ = fixtures.tube(centre=(0.0, fixtures.body_centre_z()))
    np.testing.assert_allclose(np.sort(garment.mesh.points, axis=0), np.sort(expected, axis=0), atol=2e-6)
    assert report["polygons_triangulated"] == fixtures.AROUND * fixtures.ROWS
    assert garment.mesh.triangles.shape == (2 * fixtures.AROUND * fixtures.ROWS, 3)
    assert garment.mesh.panel_names == ("imported",) and garment.mesh.seams.shape == (0, 2)
    assert garment.pattern is None and garment.template == "open-body"
    assert report["boundary_edges"] == 2 * fixtures.AROUND  # hem and neckline
    assert json.loads(json.dumps(report)) == report  # JSON-ready for --json


def test_rest_xy_is_the_isometric_layout_of_each_imported_triangle(body):
    garment, report = run(DATA / "tube_shirt_cm.obj", body)
    mesh = garment.mesh
    assert mesh.rest_xy.shape == (len(mesh.triangles), 3, 2)
    np.testing.assert_allclose(edge_lengths_flat(mesh.rest_xy), edge_lengths_3d(mesh.points, mesh.triangles),
                               rtol=1e-12)
    assert np.all(mesh.rest_xy[:, 0] == 0.0) and np.all(mesh.rest_xy[:, 1, 1] == 0.0)
    assert np.all(mesh.rest_xy[:, 2, 1] > 0.0)  # counter-clockwise in the flat layout
    assert report["uv"] == "none in the file"


def test_isometric_rest_xy_matches_a_law_of_cosines_reference():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(30, 3))
    triangles = np.array([rng.choice(30, 3, replace=False) for _ in range(40)])
    fast = isometric_rest_xy(points, triangles)
    for f, (a, b, c) in enumerate(triangles):
        ab, ac, bc = (np.linalg.norm(points[q] - points[p]) for p, q in ((a, b), (a, c), (b, c)))
        x = (ab**2 + ac**2 - bc**2) / (2 * ab)  # law of cosines: projection of ac on ab
        np.testing.assert_allclose(fast[f], [[0, 0], [ab, 0], [x, np.sqrt(ac**2 - x**2)]], atol=1e-12)


def test_a_glb_loads(body):
    garment, report = run(DATA / "tube_shirt.glb", body)
    assert sorted(report["parts"]) == ["lower", "upper"]
    assert (report["up_axis"], report["up_source"], report["units"]) == ("y", "file", "m")
    # the halves are authored around the origin: their node transforms put them at chest height
    y = garment.mesh.points[:, 1]
    assert y.min() == pytest.approx(fixtures.Y_BOTTOM, abs=1e-6) and y.max() == pytest.approx(fixtures.Y_TOP, abs=1e-6)
    # the ring the halves share is welded: one tube with only the hem and the neckline open
    assert report["merged_vertices"] == fixtures.AROUND
    assert report["boundary_edges"] == 2 * fixtures.AROUND
    np.testing.assert_allclose(report["registration_offset_m"], 0.0, atol=1e-6)


def test_a_usda_with_meters_per_unit_0_01_and_up_axis_z_loads_upright_in_metres(body):
    garment, report = run(DATA / "tube_shirt_zup_cm.usda", body)
    assert (report["up_axis"], report["up_source"]) == ("z", "file")
    assert (report["units"], report["units_source"]) == ("cm", "file")
    assert report["parts"] == ["/Garment/Lower", "/Garment/Upper"]
    np.testing.assert_allclose(report["extent_m"], [2 * fixtures.RADIUS_X, 0.5, 2 * fixtures.RADIUS_Z], atol=1e-4)
    expected, _ = fixtures.tube(centre=(0.0, fixtures.body_centre_z()))
    np.testing.assert_allclose(np.sort(garment.mesh.points, axis=0), np.sort(expected, axis=0), atol=1e-5)
    # upright and facing forward: the tube's front (θ = 0) is at +z
    assert outward_fraction(garment.mesh.points, garment.mesh.triangles) == 1.0
    assert "replaced" in report["uv"]


def test_duplicated_vertices_get_merged_and_reported(body):
    garment, report = run(DATA / "tube_shirt_soup.obj", body)
    vertices = (fixtures.ROWS + 1) * fixtures.AROUND
    triangles = 2 * fixtures.AROUND * fixtures.ROWS
    assert report["merged_vertices"] == 3 * triangles - vertices
    assert report["vertices"] == vertices and len(garment.mesh.points) == vertices
    assert report["boundary_edges"] == 2 * fixtures.AROUND


def test_normals_written_into_the_body_are_turned_outward(body):
    garment, report = run(DATA / "tube_shirt_soup.obj", body)
    assert report["flipped_triangles"] == len(garment.mesh.triangles)
    assert outward_fraction(garment.mesh.points, garment.mesh.triangles) == 1.0


def test_degenerate_and_duplicate_triangles_are_dropped_and_counted():
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]], dtype=float)
    triangles = np.array([[0, 1, 2], [2, 1, 0], [1, 3, 2], [0, 1, 4], [3, 3, 2]])
    out_points, out_triangles, counts = clean_mesh(points, triangles)
    assert counts == {"merged_vertices": 1, "dropped_degenerate_triangles": 2, "dropped_duplicate_triangles": 1,
                      "dropped_unreferenced_vertices": 0}
    assert out_triangles.tolist() == [[0, 1, 2], [1, 3, 2]] and len(out_points) == 4


def test_a_non_manifold_fixture_is_refused_naming_the_problem(body):
    with pytest.raises(InputError, match=r"1 non-manifold edge\(s\) \(shared by more than two triangles\)") as err:
        run(DATA / "tube_shirt_fin.obj", body)
    assert "tube_shirt_fin.obj" in str(err.value)
    # the example edge is the fin's: between rings 2 and 3 at the front (x = 0, z = front of the tube)
    x, y, z = (float(v) for v in re.search(r"edge at \(([^,]+), ([^,]+), ([^)]+)\)", str(err.value)).groups())
    ring_y = np.linspace(fixtures.Y_BOTTOM, fixtures.Y_TOP, fixtures.ROWS + 1)
    assert (x, y, z) == pytest.approx((0.0, 0.5 * (ring_y[2] + ring_y[3]),
                                       fixtures.body_centre_z() + fixtures.RADIUS_Z), abs=1e-3)


def test_a_garment_2_m_away_is_refused_with_the_offset_in_the_message(body, tmp_path):
    points, quads = fixtures.tube(centre=(0.0, fixtures.body_centre_z()))
    path = write_obj(tmp_path / "far.obj", points + [2.0, 0.0, 0.0], quads)
    with pytest.raises(InputError, match=r"far from the body: offset \(-2\.000, \+0\.000, [+-]0\.000\) m"):
        run(path, body)


def test_a_garment_modelled_around_the_origin_is_refused_as_far_from_the_body(body, tmp_path):
    # its top edge (y = 0.25) would have to rise to the chest, 0.9 m up
    points, quads = fixtures.tube(centre=(0.0, 0.0), y_range=(-0.25, 0.25))
    with pytest.raises(InputError, match=r"far from the body: offset \(\+0\.000, \+0\.9\d\d, .*--units/--up"):
        run(write_obj(tmp_path / "origin.obj", points, quads), body)


def test_a_text_file_with_obj_extension_is_refused_naming_the_file(body, tmp_path):
    path = tmp_path / "notes.obj"
    path.write_text("shopping list\nmilk\neggs\n")
    with pytest.raises(InputError, match=r"notes\.obj.*no mesh in the file"):
        run(path, body)


def test_an_unsupported_extension_is_refused_listing_the_supported_ones(body, tmp_path):
    path = tmp_path / "shirt.fbx"
    path.write_bytes(b"Kaydara FBX Binary")
    with pytest.raises(InputError, match=r"shirt\.fbx.*'\.fbx'.*supported: \.obj, \.glb") as err:
        run(path, body)
    assert all(ext in str(err.value) for ext in SUPPORTED_EXTENSIONS)


def test_a_bad_units_string_is_refused_listing_the_valid_units(body):
    with pytest.raises(InputError, match=r"unknown units 'feet'; use one of m, cm, mm, in"):
        run(DATA / "tube_shirt_cm.obj", body, units="feet")


def test_units_given_as_metres_per_unit_override_detection(body):
    by_name, _ = run(DATA / "tube_shirt_cm.obj", body, units="cm")
    by_number, report = run(DATA / "tube_shirt_cm.obj", body, units="0.01")
    assert report["units_source"] == "given" and report["units"] == "cm"
    np.testing.assert_array_equal(by_name.mesh.points, by_number.mesh.points)


def test_a_wrong_unit_is_refused_with_the_measured_scale(body):
    with pytest.raises(InputError, match=r"garment is 1\d\d\.\d\d× the body's depth .* with m \(1 m per unit\)"):
        run(DATA / "tube_shirt_cm.obj", body, units="m")


def test_ambiguous_units_are_refused_with_the_candidates(body, tmp_path):
    points, quads = fixtures.tube(centre=(0.0, 0.0), y_range=(-0.25, 0.25))
    path = write_obj(tmp_path / "origin_cm.obj", points * 100.0, quads)
    with pytest.raises(InputError, match=r"ambiguous units: the largest extent is 50 file units, .*as cm \(0\.5 m\), "
                                         r"in \(1\.27 m\); pass --units"):
        run(path, body)


def test_a_z_up_obj_is_detected_and_turned_upright(body, tmp_path):
    # trousers-like tube, hips to ankles-ish, written Z-up (x, -z, y) with no metadata
    points, quads = fixtures.tube(centre=(0.0, fixtures.body_centre_z()), y_range=(0.3, 1.0))
    zup = np.stack([points[:, 0], -points[:, 2], points[:, 1]], axis=1)
    garment, report = run(write_obj(tmp_path / "zup.obj", zup, quads), body, slot="bottom", category="trousers")
    assert (report["up_axis"], report["up_source"]) == ("z", "detected")
    offset = np.array(report["registration_offset_m"])
    assert offset[:2] == pytest.approx([0.0, 0.0], abs=1e-6) and abs(offset[2]) < 0.02  # upright, on the legs
    np.testing.assert_allclose(np.sort(garment.mesh.points, axis=0), np.sort(points + offset, axis=0), atol=1e-4)
    # the same file with --up y is lying down: far too deep for the body's legs
    with pytest.raises(InputError, match=r"garment is \d\.\d\d× the body's depth .* or --up"):
        run(tmp_path / "zup.obj", body, slot="bottom", category="trousers", up="y")


def test_a_usd_stage_without_meshes_is_refused(body, tmp_path):
    path = tmp_path / "empty.usda"
    path.write_text('#usda 1.0\n(\n    metersPerUnit = 0.01\n)\n\ndef Xform "Garment"\n{\n}\n')
    with pytest.raises(InputError, match=r"empty\.usda.*no mesh in the stage"):
        run(path, body)


def test_bad_metadata_arguments_are_refused_listing_the_choices(body):
    with pytest.raises(InputError, match=r"unknown garment slot 'hat'; choose one of: top, bottom, full, outer"):
        run(DATA / "tube_shirt_cm.obj", body, slot="hat")
    with pytest.raises(InputError, match=r"unknown garment category 'toga'; choose one of: short_sleeve_top"):
        run(DATA / "tube_shirt_cm.obj", body, category="toga")
    with pytest.raises(InputError, match=r"garment id '1 shirt' is not a valid USD identifier"):
        run(DATA / "tube_shirt_cm.obj", body, garment_id="1 shirt")
    with pytest.raises(InputError, match=r"unknown up axis 'x'; use one of y, z"):
        run(DATA / "tube_shirt_cm.obj", body, up="x")


def test_metadata_and_fabric_are_carried_into_the_garment(body):
    garment, _ = run(DATA / "tube_shirt_cm.obj", body, name="Tube shirt", size="L", colour=(0.2, 0.3, 0.4), layer=1)
    info = garment.info
    assert (info.id, info.name, info.category, info.slot, info.layer, info.size, info.colour) == (
        "tube_shirt", "Tube shirt", "vest", "top", 1, "L", (0.2, 0.3, 0.4))
    assert garment.fabric.name == "cotton"


def test_the_default_body_is_the_open_body_template():
    garment, report = import_garment(DATA / "tube_shirt_cm.obj", **ARGS)
    np.testing.assert_allclose(report["registration_offset_m"], [-0.03, 0.0, 0.0], atol=1e-3)
    assert garment.template == "open-body"


def test_the_input_file_is_never_modified(body):
    files = sorted(p for p in DATA.iterdir() if p.suffix in SUPPORTED_EXTENSIONS)
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in files}
    mtimes = {p: p.stat().st_mtime_ns for p in files}
    for p in files:
        try:
            run(p, body)
        except InputError:
            pass  # the fin fixture is refused; it must still be untouched
    assert {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in files} == before
    assert {p: p.stat().st_mtime_ns for p in files} == mtimes
    assert len(files) == 5 and set(UNITS) == {"m", "cm", "mm", "in"}


def mobius_band(n=48, centre_z=0.0):
    """A band around the chest with a half twist: manifold, but with no consistent winding."""
    t = 2 * np.pi * np.arange(n) / n
    ring = np.stack([0.2 * np.sin(t), np.full(n, 1.25), centre_z + 0.16 * np.cos(t)], axis=1)
    radial = np.stack([np.sin(t), np.zeros(n), np.cos(t)], axis=1)
    width = 0.1 * (np.cos(t / 2)[:, None] * np.array([0.0, 1.0, 0.0]) + np.sin(t / 2)[:, None] * radial)
    points = np.concatenate([ring - width, ring + width])  # inner edge i, outer edge n + i
    faces = []
    for i in range(n - 1):
        faces += [[i, i + 1, n + i + 1], [i, n + i + 1, n + i]]
    faces += [[n - 1, n, 0], [n - 1, 0, 2 * n - 1]]  # the half twist: inner n-1 meets outer 0, outer n-1 inner 0
    # checkerboard windings, so repair has something to try
    faces = [f if k % 3 else f[::-1] for k, f in enumerate(faces)]
    return points, np.array(faces)


def test_a_non_orientable_band_is_refused(body, tmp_path):
    points, faces = mobius_band(centre_z=fixtures.body_centre_z())
    with pytest.raises(InputError, match=r"mobius\.obj.*not orientable: \d+ edges join triangles of opposite winding"):
        run(write_obj(tmp_path / "mobius.obj", points, faces), body)


def test_guide_and_invisible_meshes_are_not_imported(body, tmp_path):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(DATA / "tube_shirt_zup_cm.usda"))
    for name, make in (("Guide", lambda m: m.CreatePurposeAttr(UsdGeom.Tokens.guide)),
                       ("Hidden", lambda m: m.CreateVisibilityAttr(UsdGeom.Tokens.invisible))):
        mesh = UsdGeom.Mesh.Define(stage, f"/Garment/{name}")
        mesh.CreatePointsAttr([(0, 0, 0), (500, 0, 0), (0, 500, 0)])
        mesh.CreateFaceVertexCountsAttr([3])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
        make(mesh)
    path = tmp_path / "with_guides.usda"
    stage.GetRootLayer().Export(str(path))
    _, report = run(path, body)
    assert report["parts"] == ["/Garment/Lower", "/Garment/Upper"]


def test_randomly_flipped_triangles_are_made_consistent_and_outward(body):
    points, quads = fixtures.tube(centre=(0.0, fixtures.body_centre_z()))
    triangles = fixtures.quads_to_triangles(quads)
    flipped = np.random.default_rng(7).random(len(triangles)) < 0.3
    scrambled = triangles.copy()
    scrambled[flipped] = scrambled[flipped][:, ::-1]
    out, changed = orient_outward(points, scrambled, body.points)
    assert changed == int(flipped.sum())
    np.testing.assert_array_equal(np.sort(out, axis=1), np.sort(triangles, axis=1))
    assert outward_fraction(points, out) == 1.0


@pytest.mark.parametrize(("name", "content", "problem"), [
    ("blank.glb", b"", r"the file is empty \(0 bytes\)"),
    ("junk.glb", b"not a glb", r"unreadable \.glb file \(\w+Error: .*\); re-export it"),
    ("junk.usda", b"not a layer", r"unreadable USD file \(.*is not a valid usda layer.*\); check it with usdchecker"),
])
def test_unreadable_or_empty_files_are_refused_naming_the_file(body, tmp_path, name, content, problem):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(InputError, match=re.escape(str(path)) + ".*" + problem):
        run(path, body)
