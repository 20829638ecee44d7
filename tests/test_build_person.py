"""``fiton build --sex/--height/--weight/--age``: the ranges, and the person record of ``fit.json``.

The builds run with ``--head none``: the person record and the stance come from the
body fit, and the head would add some 6 s to each of the three builds.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from fiton_usd.cli import build_cmd
from fiton_usd.cli._args import kilograms, years
from fiton_usd.cli.main import main
from fiton_usd.constants import PERSON_AGE_YEARS, PERSON_HEIGHT_M, PERSON_WEIGHT_KG

PHOTO = Path(__file__).resolve().parents[1] / "catalog" / "samples" / "synthetic_01.png"

GIVEN = ["--sex", "male", "--height", "1.80m", "--weight", "80kg", "--age", "40y"]


def _refused(argv, capsys) -> tuple[int, str]:
    """The exit code and stderr of a run that argparse (SystemExit) or the command (return) refuses."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, " ".join(capsys.readouterr().err.split())


@pytest.mark.parametrize("flags, message", [
    (["--weight", "0kg"], "--weight 0kg: must be 20–300 kg (a person's weight); e.g. 72kg"),
    (["--weight", "900lb"], "--weight 900lb: must be 20–300 kg, 44–661 lb"),
    (["--weight", "72"], "--weight 72: give the unit, kg or lb, within 20–300 kg; did you mean 72kg or 72lb?"),
    (["--sex", "robot"], "argument --sex: invalid choice: 'robot' (choose from 'female', 'male')"),
    (["--age", "300y"], "--age 300y: must be 18–90 years"),
    (["--height", "3m"], "--height 3m: must be 0.50–2.50 m (a person's height); e.g. 1.72m"),
    (["--height", "0.3m"], "--height 0.3m: must be 0.50–2.50 m (a person's height); e.g. 1.72m"),
    (["--hair", "mohawk"], "--hair 'mohawk': no such hairstyle; give auto, none or one of afro01"),
])
def test_person_flags_out_of_range_exit_2_naming_the_flag_and_range_and_write_nothing(flags, message, tmp_path,
                                                                                      capsys):
    code, err = _refused(["build", str(PHOTO), "--out", str(tmp_path / "a"), *flags], capsys)
    assert code == 2 and message in err
    assert list(tmp_path.iterdir()) == []


def test_weight_takes_kilograms_or_pounds_and_age_takes_years_with_or_without_the_unit():
    weight, age = kilograms("weight", "72kg"), years("age", "35y")
    assert weight("72kg")[0] == weight("72 kg")[0] == 72.0
    assert weight("158lb")[0] == pytest.approx(71.668, abs=1e-3)
    assert weight("72")[0] is None  # the unit is asked for
    assert age("35y")[0] == age("35")[0] == age("35 years")[0] == 35.0


def test_sex_choices_are_the_fit_s_sexes():
    from fiton_usd.fit.person import SEXES

    assert set(build_cmd.SEXES) == set(SEXES)


def test_help_states_each_person_range(capsys):
    with pytest.raises(SystemExit):
        main(["build", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "{female,male}" in text
    assert "0.50–2.50 m" in text and "20–300 kg" in text and "18–90 years" in text
    assert (PERSON_HEIGHT_M, PERSON_WEIGHT_KG, PERSON_AGE_YEARS) == ((0.5, 2.5), (20.0, 300.0), (18.0, 90.0))


def _build(out: Path, *flags: str) -> dict:
    """Run ``fiton build`` on the sample photo; its exit code, stdout, stderr and ``fit.json``."""
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["build", str(PHOTO), "--out", str(out), "--head", "none", *flags])
    fit = json.loads((out / "fit.json").read_text()) if code == 0 else None
    return {"code": code, "out": stdout.getvalue(), "err": stderr.getvalue(), "fit": fit}


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """Three builds of the sample photo (an adult of 1.75 m): all attributes given, none, a child's height."""
    root = tmp_path_factory.mktemp("builds")
    return {"given": _build(root / "given", *GIVEN), "estimated": _build(root / "estimated"),
            "short": _build(root / "short", "--height", "1.20m")}


def test_given_attributes_are_recorded_as_given_and_fitted(builds):
    run = builds["given"]
    assert run["code"] == 0, run["err"]
    person = run["fit"]["person"]
    assert person["sex"] == "male" and person["sex_source"] == "given"
    assert all(person[key]["source"] == "given" for key in ("height_m", "weight_kg", "age_years"))
    assert person["height_m"]["value"] == pytest.approx(1.80, abs=0.02)
    assert person["age_years"]["value"] == pytest.approx(40.0, abs=0.5)
    assert person["weight_kg"]["given"] == 80.0
    assert "person: male (given); fitted 1.80 m (given)" in run["out"]


def test_without_attributes_each_is_estimated(builds):
    run = builds["estimated"]
    assert run["code"] == 0, run["err"]
    person = run["fit"]["person"]
    assert person["sex_source"] == "estimated" and person["sex"] in build_cmd.SEXES
    assert 0.5 <= person["sex_confidence"] <= 1.0 and set(person["costs"]) == set(build_cmd.SEXES)
    assert all(person[key]["source"] == "estimated" and person[key]["given"] is None
               for key in ("height_m", "weight_kg", "age_years"))
    assert f"person: {person['sex']} (estimated, confidence {person['sex_confidence']:.2f})" in run["out"]
    # the hair is read from the photo by default: the sample's head is bald, so no style; a bald man
    # keeps his brows and lashes
    assert run["fit"]["hair"]["requested"] == "auto" and run["fit"]["hair"]["style"] is None
    assert run["fit"]["hair"]["brows"] == ["eyebrow001", "eyelashes01"]


def test_summary_line_reports_the_stance(builds):
    for run in builds.values():
        stance = run["fit"]["stance"]
        assert f"lean {stance['lean_deg']:.1f}°, camera pitch {stance['camera_pitch_deg']:.1f}°" in run["out"]


def test_a_child_s_height_on_an_adult_warns_with_the_mismatch_and_wins(builds):
    run = builds["short"]
    assert run["code"] == 0, run["err"]
    assert "warning: --height 1.20 m is" in run["err"] and "the photo's proportions suggest" in run["err"]
    assert any(w.startswith("--height 1.20 m") for w in run["fit"]["warnings"])
    height = run["fit"]["person"]["height_m"]
    assert height["source"] == "given" and height["value"] < 1.35  # as near as the model reaches


def test_build_reads_the_hair_of_a_photo_and_writes_it_as_the_hair_step(tmp_path):
    """A rendered avatar with short hair: the build reads a short style and grows it as the hair step."""
    from pxr import Usd

    quiet = {"stdout": io.StringIO(), "stderr": io.StringIO()}
    with contextlib.redirect_stdout(quiet["stdout"]), contextlib.redirect_stderr(quiet["stderr"]):
        assert main(["avatar", "--head", "open-head", "--hair", "short02", "--name", "Hairy",
                     "--out", str(tmp_path / "Hairy")]) == 0
        assert main(["render", str(tmp_path / "Hairy" / "Hairy.usda"), "--size", "512x768", "--spp", "16", "--denoise",
                     "--out", str(tmp_path / "photo")]) == 0
        assert main(["build", str(tmp_path / "photo" / "Hairy.png"), "--out", str(tmp_path / "Built")]) == 0
    hair = json.loads((tmp_path / "Built" / "fit.json").read_text())["hair"]
    assert hair["requested"] == "auto" and hair["style"] in ("short01", "short02", "short03")
    stage = Usd.Stage.Open(str(tmp_path / "Built" / "Built.usda"))
    assert any(layer.identifier.endswith("hair.usdc") for layer in stage.GetLayerStack())
    assert stage.GetDefaultPrim().GetVariantSets().GetVariantSet("hair").GetVariantSelection() == hair["style"]
    # the stitched head's build selects the photo clip too, as UsdSkel reads the composed stage
    assert stage.GetDefaultPrim().GetVariantSets().GetVariantSet("clip").GetVariantSelection() == "photo"
