"""Defects a review found: bad fit reports, undecodable textures, Ctrl-C, and messages that misled."""

from __future__ import annotations

import json
import shutil

import pytest

from fiton_usd.assemble import body_avatar
from fiton_usd.cli import main as cli_main
from fiton_usd.cli.main import main
from fiton_usd.usd import write_avatar

#: Tiny renders: these tests are about messages and exit codes, not pixels.
TINY = ["--size", "16", "--spp", "1"]

#: A hand-written look-like stage: a garment slot ``top`` with two outfits.
SLOTTED = """#usda 1.0
(
    defaultPrim = "Look"
)

def Xform "Look" (
    variants = {
        string top = "none"
    }
    prepend variantSets = "top"
)
{
    variantSet "top" = {
        "none" {
        }
        "tshirt" {
        }
    }
}
"""


@pytest.fixture(scope="module")
def avatar(open_body, tmp_path_factory):
    """An avatar folder ``Ada/`` (16 px textures) and a fit report as `fiton build` writes it."""
    folder = tmp_path_factory.mktemp("review") / "Ada"
    root = write_avatar(body_avatar(open_body, name="Ada", texture_size=16), folder)
    camera = {"K": [[40.0, 0.0, 8.0], [0.0, 40.0, 8.0], [0.0, 0.0, 1.0]],
              "R": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], "t": [0.0, 0.9, 2.5],
              "width": 16, "height": 16}
    (folder / "fit.json").write_text(json.dumps({"camera": camera}))
    return root


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


# 1. fiton compare --fit


@pytest.mark.parametrize("content, says", [
    ("some notes\n", "not valid JSON"),
    ("{}", "has no 'camera' object"),
    ("[1, 2]", "holds a JSON list, not an object"),
    ('{"camera": {"K": [[1, 0, 0], [0, 1, 0]], "R": [], "t": [0, 0, 0], "width": 4, "height": 4}}',
     "camera 'K' is [[1, 0, 0], [0, 1, 0]], not 3x3"),
    ('{"camera": {"K": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], '
     '"t": [0, 0, 0], "width": 4, "height": 0}}', "camera 'height' is 0, not a positive integer"),
], ids=["text", "empty object", "list", "K not 3x3", "height zero"])
def test_compare_refuses_a_fit_report_that_is_not_fiton_builds(avatar, tmp_path, capsys, content, says):
    report = tmp_path / "notes.txt"
    report.write_text(content)
    argv = ["compare", "--avatar", str(avatar), "--fit", str(report), "--other", "o.obj",
            "--photo", "p.png", "--out", str(tmp_path / "c")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(report) in err and says in err and "fit.json `fiton build` wrote" in err
    assert "a bug" not in err and not (tmp_path / "c").exists()


# 2. a texture that is not an image


def test_a_texture_that_is_not_an_image_is_named_with_the_shader_that_reads_it(avatar, tmp_path, capsys):
    folder = shutil.copytree(avatar.parent, tmp_path / "Ada")
    (folder / "textures" / "skin.png").write_text("not a png but some text written into the file\n")
    assert main(["render", str(folder / "Ada.usda"), *TINY, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "textures/skin.png" in err and "</Ada/Character/Body/Looks/Skin/DiffuseTexture>" in err
    assert "replace it with a PNG" in err and "a bug" not in err


# 3. Ctrl-C


def test_a_ctrl_c_inside_mitsubas_render_exits_130_as_interrupted(avatar, tmp_path, capsys, monkeypatch):
    from mitsuba.python import util

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt  # where SIGINT lands in mi.render; drjit.custom wraps it in a RuntimeError

    monkeypatch.setattr(util._RenderOp, "eval", interrupted)
    assert main(["render", str(avatar), *TINY, "--out", str(tmp_path / "r")]) == 130
    err = capsys.readouterr().err
    assert "fiton render: interrupted" in err and "a bug" not in err


def test_a_ctrl_c_before_the_command_runs_exits_130_without_a_traceback(tmp_path, capsys, monkeypatch):
    def interrupted(command):
        raise KeyboardInterrupt  # e.g. while pxr is imported, outside the command's own handling

    monkeypatch.setattr(cli_main, "_usd_diagnostics", interrupted)
    monkeypatch.setattr("sys.argv", ["fiton", "avatar", "--name", "Ada", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit) as exc:
        cli_main.entry()
    assert exc.value.code == 130
    assert capsys.readouterr().err == "fiton: interrupted\n"


# 4. messages


def test_validate_of_a_folder_suggests_the_root_layer_in_it(avatar, capsys):
    assert main(["validate", str(avatar.parent)]) == 2
    err = capsys.readouterr().err
    assert "is a folder; give the stage's root layer" in err and f"e.g. {avatar}" in err
    assert "materials.usda" not in err  # a build step's layer is no stage to give
    assert main(["validate", str(avatar.parent.parent)]) == 2  # one folder up: Ada/Ada.usda
    assert f"e.g. {avatar}" in capsys.readouterr().err


def test_an_unknown_variant_is_quoted_once_with_the_valid_values(tmp_path, capsys):
    stage = tmp_path / "Look.usda"
    stage.write_text(SLOTTED)
    assert main(["inspect", str(stage), "--variant", "top=bogus"]) == 2
    assert "</Look>: no variant top='bogus'; valid: none, tshirt\n" in capsys.readouterr().err


def test_the_variant_example_names_a_slot_that_exists(capsys):
    err = _usage_error(["render", "A.usda", "--variant", "upper"], capsys)
    assert "e.g. --variant top=tshirt" in err and "upper=" not in err


def test_a_skin_tone_out_of_range_is_printed_as_typed(tmp_path, capsys):
    assert main(["avatar", "--name", "Ada", "--skin-tone", "2,0,0", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--skin-tone 2,0,0: 2 outside [0, 1]" in err and "array(" not in err


def test_compare_names_the_mesh_types_it_reads(avatar, tmp_path, capsys):
    other = tmp_path / "notes.txt"
    other.write_text("not a mesh\n")
    argv = ["compare", "--avatar", str(avatar), "--other", str(other), "--photo", "p.png",
            "--out", str(tmp_path / "c")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"mesh {str(other)!r}: .txt is not a mesh type fiton reads; give an OBJ, PLY" in err


@pytest.mark.parametrize("time", ["nan", "inf", "-inf"])
def test_a_time_that_is_not_finite_is_refused_when_parsed(time, capsys):
    assert "is not a finite time code" in _usage_error(["render", "A.usda", f"--time={time}"], capsys)


def test_a_time_beyond_the_stage_warns_once_naming_its_range(avatar, tmp_path, capsys):
    assert main(["render", str(avatar), "--time", "500", *TINY, "--out", str(tmp_path / "r")]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning: time")]
    assert warnings == [f"warning: time 500 is outside {avatar}'s time range 1 to 48; the end's pose is held"]


@pytest.mark.parametrize("argv", [["mesh", "--phenotype", "gender=0.3,gender=0.5"],
                                  ["mesh", "--expression", "jawOpen=0.3, jawOpen=0.5"]])
def test_a_name_given_twice_is_refused(argv, tmp_path, capsys):
    err = _usage_error([*argv, "--out", str(tmp_path / "x.obj")], capsys)
    assert "is given twice in" in err and ("'gender'" in err or "'jawOpen'" in err)
