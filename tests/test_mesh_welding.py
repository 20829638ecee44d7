"""Meshes read the same whatever the file type: vertices welded by position before topology figures."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.cli.main import main
from fiton_usd.constants import WELD_TOLERANCE
from fiton_usd.geometry import weld_by_position
from fiton_usd.render.compare import load_other_mesh, mesh_figures


@pytest.fixture(scope="module")
def body_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    paths = {ext: folder / f"body.{ext}" for ext in ("obj", "ply")}
    for path in paths.values():
        assert main(["mesh", "--out", str(path)]) == 0
    return paths


def test_obj_and_ply_of_the_same_body_give_identical_figures(body_files):
    meshes = {ext: load_other_mesh(path) for ext, path in body_files.items()}
    figures = {ext: mesh_figures(v, f) for ext, (v, f, _) in meshes.items()}
    assert figures["obj"] == figures["ply"]
    assert figures["obj"]["components"] == 1 and figures["obj"]["holes"] == 0
    assert figures["obj"]["non_manifold_edges"] == 0
    # the same vertices (the OBJ reader split them at UV seams; welding undoes it)
    from scipy.spatial import cKDTree

    distance, nearest = cKDTree(meshes["ply"][0]).query(meshes["obj"][0])
    assert distance.max() < WELD_TOLERANCE and len(np.unique(nearest)) == len(nearest)


def test_weld_merges_copies_within_the_tolerance_and_keeps_the_rest():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    # the second triangle's copies of vertices 0 and 2: one within the tolerance, one just outside
    vertices = np.concatenate([square, square[[0]] + 0.4 * WELD_TOLERANCE, square[[2]] + 3 * WELD_TOLERANCE])
    faces = np.array([[0, 1, 2], [4, 5, 3]])
    welded, welded_faces, index_of = weld_by_position(vertices, faces)
    assert len(welded) == 5
    assert index_of.tolist() == [0, 1, 2, 3, 0, 4]
    assert welded_faces.tolist() == [[0, 1, 2], [0, 4, 3]]
    np.testing.assert_array_equal(welded, vertices[[0, 1, 2, 3, 5]])  # first copies, in input order


def test_a_mesh_without_copies_comes_back_unchanged():
    rng = np.random.default_rng(4)
    vertices = rng.uniform(-1, 1, (50, 3))
    faces = rng.integers(0, 50, (30, 3))
    welded, welded_faces, index_of = weld_by_position(vertices, faces)
    np.testing.assert_array_equal(welded, vertices)
    np.testing.assert_array_equal(welded_faces, faces)
    np.testing.assert_array_equal(index_of, np.arange(50))


def test_a_welded_vertex_colour_is_the_mean_of_its_copies(tmp_path):
    # two triangles of a square, split along their shared edge as an OBJ with seams is
    obj = tmp_path / "split.obj"
    obj.write_text("v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 1 1 0 1 0 0\n"
                   "v 0 0 0 0 0 1\nv 1 1 0 0 0 1\nv 0 1 0 0 0 1\n"
                   "f 1 2 3\nf 4 5 6\n")
    vertices, faces, colors = load_other_mesh(obj)
    assert len(vertices) == 4 and faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    np.testing.assert_allclose(colors[[0, 2]], [[0.5, 0, 0.5]] * 2)  # the seam's copies averaged
    np.testing.assert_allclose(colors[[1, 3]], [[1, 0, 0], [0, 0, 1]])
    assert mesh_figures(vertices, faces)["components"] == 1
