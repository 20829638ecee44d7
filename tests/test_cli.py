"""The ``fiton`` command: output, exit codes, and no partial files on failure."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from fiton_usd import __version__
from fiton_usd.cli.main import main


def test_models_json_lists_the_embedded_models_with_counts(capsys):
    assert main(["models", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["open-body"]["vertices"] == 13380 and rows["open-body"]["joints"] == 53
    assert rows["open-body"]["shape"] >= 16 and rows["open-head"]["expression"] == 52
    assert "CC0" in rows["open-head"]["licence"]


def test_models_table_is_readable(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:3] == ["name", "kind", "vertices"]
    assert any(line.startswith("open-body") for line in out)


def test_models_describes_an_official_file(smpl_file, capsys):
    path, _ = smpl_file
    assert main(["models", str(path), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["family"] == "smpl" and row["joints"] == 24 and row["shape"] == 10


@pytest.mark.parametrize("argv, message", [
    (["models", "nope"], "available: open-body, open-head"),
    (["mesh", "--model", "open-body", "--shape", "1,2", "--out", "x.stl"], "valid: .obj, .ply"),
    (["mesh", "--model", "open-head", "--phenotype", "gender=1", "--out", "x.obj"], "needs a body model"),
    (["mesh", "--expression", "jawOpen=1", "--out", "x.obj"], "unknown unit"),
    (["mesh", "--phenotype", "shoe=3", "--out", "x.obj"], "valid: gender, age"),
    (["mesh", "--phenotype", "age=0.05", "--out", "x.obj"], "age must be 0.1875–1"),
    (["models", "missing.pkl"], "does not exist"),
])
def test_bad_input_exits_2_with_a_message_naming_it(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("argv", [["models", "--bogus"], ["mesh"], ["frobnicate"],
                                  ["mesh", "--shape", "a,b", "--out", "x.obj"]])
def test_usage_errors_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "usage: fiton" in capsys.readouterr().err


def test_mesh_writes_an_obj_with_the_phenotype_applied(tmp_path, open_body):
    out = tmp_path / "tall.obj"
    assert main(["mesh", "--phenotype", "height=1.0,gender=1", "--out", str(out)]) == 0
    text = out.read_text().splitlines()
    assert sum(line.startswith("v ") for line in text) == open_body.num_vertices
    assert sum(line.startswith("f ") for line in text) == len(open_body.polygons)
    mesh = trimesh.load(out, process=False)  # splits vertices at UV seams
    assert np.ptp(mesh.vertices[:, 1]) > np.ptp(open_body.template[:, 1]) + 0.1
    assert mesh.visual.uv is not None


def test_mesh_writes_a_ply_of_a_head_expression(tmp_path, open_head):
    out = tmp_path / "smile.ply"
    assert main(["mesh", "--model", "open-head", "--expression", "jawOpen=0.5", "--out", str(out)]) == 0
    mesh = trimesh.load(out, process=False)
    assert len(mesh.vertices) == open_head.num_vertices
    assert not np.allclose(mesh.vertices, open_head.template, atol=1e-4)


def test_version_and_help_run_as_a_program():
    done = subprocess.run([sys.executable, "-m", "fiton_usd.cli.main", "--version"],
                          capture_output=True, text=True, check=True)
    assert done.stdout.strip() == f"fiton-usd {__version__}"
    helped = subprocess.run([sys.executable, "-m", "fiton_usd.cli.main", "--help"],
                            capture_output=True, text=True, check=True)
    assert "models" in helped.stdout and "mesh" in helped.stdout


def test_a_file_that_is_not_a_model_exits_2_naming_the_missing_keys(tmp_path, capsys):
    path = tmp_path / "mesh_only.npz"
    np.savez(path, v_template=np.zeros((3, 3)), f=np.zeros((1, 3)))
    assert main(["models", str(path)]) == 2
    assert "missing keys ['shapedirs', 'J_regressor', 'weights', 'kintree_table']" in capsys.readouterr().err


def test_a_malicious_pickle_exits_2_and_runs_nothing(tmp_path, capsys):
    import os
    import pickle

    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    path = tmp_path / "SMPL_MALE.pkl"
    path.write_bytes(pickle.dumps(Payload(), protocol=2))
    assert main(["models", str(path)]) == 2
    assert "refused to load global" in capsys.readouterr().err
    assert not marker.exists()
