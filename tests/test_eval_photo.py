"""The dressed evaluation's parts: the case generator's truth, the photographer's camera, exposure, the figures."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

import eval_photo  # noqa: E402
import hair_figures  # noqa: E402
import synth_people  # noqa: E402

from fiton_usd import models  # noqa: E402
from fiton_usd.assemble.colour import srgb_to_lab  # noqa: E402
from fiton_usd.errors import InputError  # noqa: E402
from fiton_usd.render.camera import camera_stance, place_camera  # noqa: E402
from fiton_usd.render.render import exposure_scale, highlight_rolloff  # noqa: E402

#: Chardon et al.'s ITA° classes, lightest first (the bins the Fitzpatrick table is chosen in).
ITA_CLASSES = ((55, 90), (41, 55), (28, 41), (10, 28), (-30, 10), (-90, -30))


@pytest.fixture(scope="module")
def body():
    return models.load("open-body")


def test_fitzpatrick_albedos_fall_in_the_six_ita_classes_in_order():
    for (lo, hi), srgb in zip(ITA_CLASSES, synth_people.FITZPATRICK_SRGB.values(), strict=True):
        lab = srgb_to_lab(np.asarray(srgb, dtype=np.float64))
        ita = np.degrees(np.arctan2(lab[0] - 50.0, lab[2]))
        assert lo < ita < hi, (srgb, ita)


@pytest.mark.parametrize(("female", "bmi"), [(True, 22.0), (False, 31.0)])
def test_drawn_phenotype_has_the_sex_and_the_bmi_asked(body, female, bmi):
    phenotype, shape, figures = synth_people.draw_phenotype(body, np.random.default_rng(3), female=female, bmi=bmi,
                                                            years=45.0)
    assert (phenotype["gender"] <= 0.15) if female else (phenotype["gender"] >= 0.85)
    assert figures["bmi"] == pytest.approx(bmi, abs=0.5)
    # the truth is measured on the body the shape makes: mass = density × volume, BMI = mass / height²
    again = synth_people.body_figures(body, shape)
    assert again["weight_kg"] / again["height_m"] ** 2 == pytest.approx(figures["bmi"])
    assert 1.40 < figures["height_m"] < 2.05


def test_placed_camera_has_its_height_and_pitch_and_frames_every_point():
    rng = np.random.default_rng(0)
    points = rng.uniform((-0.3, 0.0, -0.15), (0.3, 1.75, 0.15), (500, 3))
    cam = place_camera(points, floor_y=0.0, width=400, height=600, fov_deg=40.0, camera_height_m=1.1,
                       pitch_deg=-6.0, azimuth_deg=10.0)
    stance = camera_stance(cam)
    assert stance["height_m"] == pytest.approx(1.1)
    assert stance["pitch_deg"] == pytest.approx(-6.0)
    assert stance["roll_deg"] == pytest.approx(0.0, abs=1e-9)
    uv = cam.project(points)
    assert np.all((uv >= 0) & (uv <= (400, 600)))
    # the nearest such camera: the figure nearly touches the frame's edge (margin 1.08, 1 cm steps)
    spare = np.minimum(uv, (400, 600) - uv).min()
    assert spare < 0.5 * 600 * (1 - 1 / 1.08) + 3


def test_a_camera_pitched_away_from_the_figure_is_refused_with_the_pitch_to_use():
    points = np.random.default_rng(1).uniform((-0.3, 0.0, -0.1), (0.3, 1.7, 0.1), (200, 3))
    with pytest.raises(InputError, match="pitch nearer"):
        place_camera(points, floor_y=0.0, width=300, height=400, fov_deg=20.0, camera_height_m=1.0, pitch_deg=40.0)


def test_auto_exposure_brings_a_grey_frame_to_middle_grey_and_the_bias_counts_in_stops():
    frame = np.full((40, 30, 3), 0.05, dtype=np.float32)
    assert 0.05 * exposure_scale(frame) == pytest.approx(0.18, rel=1e-2)  # the log's 1e-4 offset
    assert exposure_scale(frame, 0.5) / exposure_scale(frame) == pytest.approx(2 ** 0.5)
    assert exposure_scale(frame, -1.0, meter=False) == pytest.approx(0.5)


def test_highlight_rolloff_keeps_midtones_and_never_reaches_white_or_reverses():
    x = np.linspace(0, 3, 400, dtype=np.float32)
    y = highlight_rolloff(x)
    assert np.array_equal(y[x <= 0.6], x[x <= 0.6])
    assert np.all(np.diff(y) > 0) and y.max() < 1.0


def test_colour_temperature_is_warm_below_daylight_and_cool_above():
    warm, cool = synth_people.kelvin_rgb(3000), synth_people.kelvin_rgb(9000)
    assert warm[0] > warm[2] and cool[2] > cool[0]
    assert warm @ (0.2126, 0.7152, 0.0722) == pytest.approx(1.0)


def test_figures_are_met_missed_or_not_available():
    rows = [{"lean_err_deg": 2.0, "sex_correct": 1.0, "skin_de2000": float("nan")},
            {"lean_err_deg": 9.0, "sex_correct": 1.0, "skin_de2000": float("nan")},
            {"lean_err_deg": 1.0, "sex_correct": 0.0, "skin_de2000": float("nan")}]
    summary, missed = eval_photo.summarise(rows, {k: eval_photo.TARGETS[k] for k in (
        "lean_err_deg", "lean_err_worst_deg", "sex_correct", "skin_de2000")})
    met = {key: m for key, _, _, _, m in summary}
    assert met == {"lean_err_deg": "yes", "lean_err_worst_deg": "no", "sex_correct": "no", "skin_de2000": "n/a"}
    assert missed == ["lean_err_worst_deg", "sex_correct"]


def test_pve_t_of_the_truth_is_zero_and_sc_forgives_only_the_scale(body):
    shape = np.zeros(body.num_shape)
    shape[0] = 1.0
    assert eval_photo.pve_t(body, shape, shape) == (0.0, 0.0)
    pve, sc = eval_photo.pve_t(body, shape * 0.0, shape)
    assert sc < pve


def test_hair_draws_cover_every_style_both_sexes_and_some_bald():
    from fiton_usd.hair.catalog import list_styles

    draws = [synth_people.draw_hair(i, 11, female=i % 2 == 0, years=30 + i) for i in range(40)]
    assert {d["style"] for d in draws} - {None} == set(list_styles(kind="hair"))
    assert any(d["style"] is None for d in draws) and len({d["colour_name"] for d in draws}) >= 6
    for d in draws:  # the display colour is the truth melanin's albedo
        assert 0 <= min(d["display_srgb"]) <= max(d["display_srgb"]) <= 1


def test_hair_figures_compare_classes_and_melanin_colours():

    truth = {"hair": {"style": "bob01", "eumelanin": 1.3, "pheomelanin": 0.3}}
    same = {"hair": {"style": "bob02", "colour": {"eumelanin": 1.3, "pheomelanin": 0.3}}}
    assert hair_figures.style_figures(same, truth)["hair_class_correct"] == 1.0  # bob01 and bob02: chin, full
    assert hair_figures.colour_delta_e(same, truth) == pytest.approx(0.0, abs=1e-6)
    blond = {"hair": {"style": "short03", "colour": {"eumelanin": 0.2, "pheomelanin": 0.2}}}
    assert hair_figures.style_figures(blond, truth)["hair_class_correct"] == 0.0
    assert hair_figures.colour_delta_e(blond, truth) > 20
    tail_hidden = {"hair": {"style": "short03"}}  # a ponytail seen from the front: flat hair above the chin
    figures = hair_figures.style_figures(tail_hidden, {"hair": {"style": "ponytail01"}})
    assert figures["hair_class_correct"] == 0.0 and figures["hair_class_frontal"] == 1.0
    assert hair_figures.style_figures(blond, {"hair": {"style": "long01"}})["hair_class_frontal"] == 0.0
    bald = {"hair": {"style": None}}
    assert hair_figures.style_figures(bald, {"hair": {"style": None}})["hair_class_correct"] == 1.0
    # polygons to triangles: a quad and a pentagon fan out from their first corner
    tris = hair_figures.fan_triangles(np.array([4, 5]), np.arange(9))
    assert sorted(map(tuple, tris)) == [(0, 1, 2), (0, 2, 3), (4, 5, 6), (4, 6, 7), (4, 7, 8)]
