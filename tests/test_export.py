"""Mesh export: formats round-trip and failures leave nothing behind."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fiton_usd._atomic import atomic_path
from fiton_usd.errors import InputError, ShapeError
from fiton_usd.export import write_mesh

QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)


def test_obj_keeps_quads_and_face_varying_uvs(tmp_path):
    path = tmp_path / "q.obj"
    write_mesh(path, QUAD, np.array([[0, 1, 2, 3]]), uv=np.array([[0, 0], [1, 0], [1, 1], [0, 1]]),
               face_uv_indices=np.array([[3, 2, 1, 0]]))
    lines = path.read_text().splitlines()
    assert "f 1/4 2/3 3/2 4/1" in lines
    assert sum(line.startswith("vt ") for line in lines) == 4


def test_ply_round_trips_through_trimesh(tmp_path):
    path = tmp_path / "q.ply"
    write_mesh(path, QUAD, np.array([[0, 1, 2], [0, 2, 3]]))
    mesh = trimesh.load(path, process=False)
    np.testing.assert_allclose(mesh.vertices, QUAD)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3]])


def test_bad_meshes_are_refused_before_writing(tmp_path):
    with pytest.raises(ShapeError, match=r"\(V, 3\)"):
        write_mesh(tmp_path / "a.obj", QUAD[:, :2], np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="outside 0..3"):
        write_mesh(tmp_path / "a.obj", QUAD, np.array([[0, 1, 7]]))
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_the_old_file_untouched(tmp_path):
    path = tmp_path / "keep.txt"
    path.write_text("original")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert path.read_text() == "original"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_written_files_get_ordinary_permissions(tmp_path):
    import os

    path = tmp_path / "q.ply"
    write_mesh(path, QUAD, np.array([[0, 1, 2]]))
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
