"""The photo's outfit reading (fiton_usd.fit.outfit): painted people in known garments, the dressed sample."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fiton_usd.assemble.colour import delta_e2000, srgb_to_lab
from fiton_usd.errors import NoPersonError, ShapeError
from fiton_usd.fit.outfit import read_outfit
from fiton_usd.usd.garment import GarmentInfo

ROOT = Path(__file__).resolve().parents[1]
#: The catalogue's garments as read_outfit sees them (id, slot, category).
CATALOGUE = [GarmentInfo(id=i, name=i, category=c, slot=s, layer=layer, size="M", colour=(0.5, 0.5, 0.5))
             for i, c, s, layer in (("tshirt", "short_sleeve_top", "top", 0),
                                    ("longsleeve", "long_sleeve_top", "top", 0), ("trousers", "trousers", "bottom", 0),
                                    ("shorts", "shorts", "bottom", 0),
                                    ("skirt", "skirt", "bottom", 0), ("dress", "short_sleeve_dress", "full", 0),
                                    ("jacket", "long_sleeve_outwear", "outer", 1),
                                    ("shoes01", "shoes", "feet", 0))]
#: Painted colours, sRGB: none of the cloth in the skin locus; the backdrop a middle grey (grey-world gain ≈ 1).
SKIN = (0.80, 0.60, 0.50)
BLUE, GREEN, YELLOW, BACKDROP = (0.15, 0.25, 0.65), (0.15, 0.45, 0.20), (0.85, 0.80, 0.15), (0.54, 0.54, 0.54)
#: BODY_25 keypoints of the painted person (x, y pixels of a 300 × 400 photo), an A-stance.
_POINTS = {"nose": (150, 40), "neck": (150, 80), "right_shoulder": (120, 82), "right_elbow": (102, 140),
           "right_wrist": (90, 195), "left_shoulder": (180, 82), "left_elbow": (198, 140), "left_wrist": (210, 195),
           "mid_hip": (150, 200), "right_hip": (135, 200), "right_knee": (125, 285), "right_ankle": (118, 365),
           "left_hip": (165, 200), "left_knee": (175, 285), "left_ankle": (182, 365),
           "right_big_toe": (112, 385), "left_big_toe": (188, 385)}


def _keypoints() -> np.ndarray:
    from fiton_usd.capture.keypoints import BODY_25

    kp = np.zeros((25, 3))
    for name, xy in _POINTS.items():
        kp[BODY_25.index(name)] = (*xy, 1.0)
    return kp


def _capsule(image, mask, a, b, radius, colour) -> None:
    """Paint the capsule ``a → b`` of ``radius`` pixels into ``image`` and ``mask``."""
    h, w = mask.shape
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    t = np.clip(((xs - a[0]) * d[0] + (ys - a[1]) * d[1]) / (d @ d), 0, 1)
    inside = np.hypot(xs - a[0] - t * d[0], ys - a[1] - t * d[1]) <= radius
    image[inside] = colour
    mask[inside] = True


def _at(a: str, b: str, t: float) -> np.ndarray:
    return np.asarray(_POINTS[a], float) + t * (np.asarray(_POINTS[b], float) - np.asarray(_POINTS[a], float))


def paint(*, sleeves: str = "short", legs: str = "trousers", top=BLUE, bottom=GREEN, jacket=None):
    """A painted person: ``(photo (400, 300, 3) sRGB, keypoints (25, 3), mask (400, 300) bool)``.

    Args:
        sleeves: ``short`` (cloth to just above the elbows) or ``long`` (to the wrists).
        legs: ``trousers``, ``shorts`` (cloth to mid-thigh) or ``skirt`` (one cloth trapezoid to the knees).
        top, bottom: the top's and the bottom's sRGB.
        jacket: the sRGB of a jacket over the top (long sleeves over the hands, the hem a third down the thighs).
    """
    image = np.empty((400, 300, 3), np.float32)
    image[:] = BACKDROP
    mask = np.zeros((400, 300), bool)
    _capsule(image, mask, (150, 30), (150, 50), 18, SKIN)  # the head
    _capsule(image, mask, (150, 55), (150, 80), 8, SKIN)  # the neck
    for side in ("right", "left"):  # skin everywhere first; the garments over it
        _capsule(image, mask, _POINTS[f"{side}_shoulder"], _POINTS[f"{side}_wrist"], 9, SKIN)
        _capsule(image, mask, _POINTS[f"{side}_wrist"], _at(f"{side}_elbow", f"{side}_wrist", 1.4), 8, SKIN)
        _capsule(image, mask, _POINTS[f"{side}_hip"], _POINTS[f"{side}_ankle"], 12, SKIN)
        _capsule(image, mask, _POINTS[f"{side}_ankle"], _POINTS[f"{side}_big_toe"], 7, SKIN)
    for side in ("right", "left"):
        hip, knee, ankle = (f"{side}_{j}" for j in ("hip", "knee", "ankle"))
        if legs == "trousers":
            _capsule(image, mask, _POINTS[hip], _POINTS[knee], 13, bottom)
            _capsule(image, mask, _POINTS[knee], _at(knee, ankle, 1.1), 12, bottom)
        elif legs == "shorts":
            _capsule(image, mask, _POINTS[hip], _at(hip, knee, 0.55), 14, bottom)
    if legs == "skirt":
        ys, xs = np.mgrid[0:400, 0:300] + 0.5
        top_y, hem_y = 195.0, 300.0
        half = 28 + (ys - top_y) / (hem_y - top_y) * 30  # an A-line: wider at the hem
        region = (ys >= top_y) & (ys <= hem_y) & (np.abs(xs - 150) <= half)
        image[region], mask[region] = bottom, True
    # the torso
    ys, xs = np.mgrid[0:400, 0:300] + 0.5
    torso = (ys >= 78) & (ys <= 205) & (np.abs(xs - 150) <= 34)
    image[torso], mask[torso] = top, True
    reach = 0.8 if sleeves == "short" else 1.85  # the capsule's round end reaches the wrist
    for side in ("right", "left"):
        shoulder, elbow, wrist = (f"{side}_{j}" for j in ("shoulder", "elbow", "wrist"))
        end = _at(shoulder, elbow, reach) if reach <= 1 else _at(elbow, wrist, reach - 1)
        _capsule(image, mask, _POINTS[shoulder], _POINTS[elbow] if reach > 1 else end, 11, top)
        if reach > 1:
            _capsule(image, mask, _POINTS[elbow], end, 10, top)
    if jacket is not None:
        hem = _at("right_hip", "right_knee", 0.4)[1]
        body = (ys >= 78) & (ys <= hem) & (np.abs(xs - 150) <= 38)
        image[body], mask[body] = jacket, True
        for side in ("right", "left"):
            _capsule(image, mask, _POINTS[f"{side}_shoulder"], _POINTS[f"{side}_elbow"], 12, jacket)
            _capsule(image, mask, _POINTS[f"{side}_elbow"], _at(f"{side}_elbow", f"{side}_wrist", 1.2), 11, jacket)
    return image, _keypoints(), mask


def read(image, kp, mask, **kw):
    return read_outfit(image, CATALOGUE, keypoints=kp, person_mask=mask, **kw)


def colour_error(reading, slot: str, srgb) -> float:
    return float(delta_e2000(np.asarray(reading.colour_lab[slot]), srgb_to_lab(np.asarray(srgb))))


# ------------------------------------------------------------------------------------------ painted people
def test_a_tshirt_and_trousers_are_read_with_their_colours():
    reading = read(*paint(sleeves="short", legs="trousers"))
    assert reading.choice == {"top": "tshirt", "bottom": "trousers", "full": None, "outer": None, "feet": None}
    assert colour_error(reading, "top", BLUE) < 2.0
    assert colour_error(reading, "bottom", GREEN) < 2.0
    assert set(reading.tint_linear) == {"tshirt", "trousers"}
    assert 1.4 > reading.evidence["arm_cover"]["median"] > 0.5  # cloth on the upper arms, skin on the forearms


def test_sleeves_to_the_wrists_are_a_long_sleeve():
    reading = read(*paint(sleeves="long", legs="trousers"))
    assert reading.choice["top"] == "longsleeve"
    assert reading.choice["outer"] is None
    assert reading.evidence["arm_cover"]["median"] >= 1.8


def test_bare_shins_and_an_open_gap_are_shorts():
    reading = read(*paint(legs="shorts"))
    assert reading.choice["bottom"] == "shorts"
    assert reading.evidence["leg_cover"]["median"] < 1.0
    assert reading.evidence["leg_gap_cloth"] < 0.5


def test_a_filled_gap_between_the_legs_in_another_colour_than_the_top_is_a_skirt():
    reading = read(*paint(legs="skirt", bottom=GREEN))
    assert reading.choice["bottom"] == "skirt"
    assert reading.choice["full"] is None
    assert reading.evidence["leg_gap_cloth"] >= 0.75
    assert colour_error(reading, "bottom", GREEN) < 2.0


def test_one_colour_from_the_chest_to_the_hem_is_a_dress():
    reading = read(*paint(legs="skirt", top=YELLOW, bottom=YELLOW))
    assert reading.choice == {"top": None, "bottom": None, "full": "dress", "outer": None, "feet": None}
    assert colour_error(reading, "full", YELLOW) < 2.0


def test_a_low_hem_with_sleeves_over_the_hands_is_a_jacket_over_a_tshirt():
    reading = read(*paint(sleeves="short", legs="trousers", jacket=YELLOW))
    assert reading.choice["outer"] == "jacket"
    assert reading.choice["top"] == "tshirt"  # unseen under it: the rule says so
    assert "hidden" in reading.evidence["rules"]["top"]
    assert reading.evidence["torso_hem"] >= 1.27
    assert colour_error(reading, "outer", YELLOW) < 2.0


def test_a_catalogue_without_the_category_leaves_the_slot_empty_and_says_so():
    image, kp, mask = paint(legs="shorts")
    reading = read_outfit(image, [g for g in CATALOGUE if g.id != "shorts"], keypoints=kp, person_mask=mask)
    assert reading.choice["bottom"] is None
    assert any("shorts" in w for w in reading.warnings)


def test_the_reading_is_plain_json():
    reading = read(*paint())
    text = json.dumps(reading.as_dict())
    back = json.loads(text)
    assert back["choice"]["top"] == "tshirt"
    assert len(back["colour_srgb"]["top"]) == 3
    assert back["evidence"]["rules"]["bottom"].startswith("leg cover")


# ------------------------------------------------------------------------------------------ bad input
def test_an_empty_mask_is_no_person():
    image, kp, mask = paint()
    with pytest.raises(NoPersonError, match="mask is empty"):
        read(image, kp, np.zeros_like(mask))


def test_unseen_shoulders_are_no_person():
    image, kp, mask = paint()
    kp[[2, 5], 2] = 0.0
    with pytest.raises(NoPersonError, match="right_shoulder, left_shoulder"):
        read(image, kp, mask)


def test_a_mask_of_another_photo_size_is_refused_with_both_sizes():
    image, kp, mask = paint()
    with pytest.raises(ShapeError, match=r"\(200, 150\).*\(400, 300\)"):
        read(image, kp, mask[::2, ::2])


def test_keypoints_of_another_layout_are_refused():
    image, kp, mask = paint()
    with pytest.raises(ShapeError, match="BODY_25"):
        read(image, kp[:17], mask)


# ------------------------------------------------------------------------------------------ the dressed sample
def test_the_dressed_sample_reads_a_dress_under_a_jacket_in_its_colours():
    pytest.importorskip("mediapipe")
    from fiton_usd.capture import observe
    from fiton_usd.usd.garment import list_garments

    truth = json.loads((ROOT / "catalog/samples/dressed_01.truth.json").read_text())
    obs = observe(ROOT / "catalog/samples/dressed_01.jpg")
    reading = read_outfit(obs.photo.pixels, list_garments(), keypoints=obs.keypoints, person_mask=obs.mask,
                          face_landmarks=obs.face)
    assert sorted(g for g in reading.choice.values() if g) == sorted(truth["outfit"])  # dress + jacket
    fabric = {p.split("/")[-4]: srgb for p, srgb in truth["fabrics"].items()}
    assert colour_error(reading, "full", fabric["dress"]) < 12.0  # the burgundy dress below the jacket
    assert reading.evidence["skin_reference"] == "face"


# ------------------------------------------------------------------------------------------ --like's mismatch
def test_like_warns_with_the_measured_skin_mismatch(tmp_path):
    from fiton_usd.assemble.skin import SkinEstimate
    from fiton_usd.pipeline import LIKE_SKIN_MISMATCH_DE, _like_mismatch

    avatar = tmp_path / "Ann" / "Ann.usda"
    avatar.parent.mkdir()
    report = {"photo": "ann.jpg", "skin": {"albedo_srgb": [0.85, 0.68, 0.58]}}
    (avatar.parent / "fit.json").write_text(json.dumps(report))
    same = SkinEstimate((0.84, 0.67, 0.58), (1.0, 1.0, 1.0))
    other = SkinEstimate((0.40, 0.27, 0.21), (1.0, 1.0, 1.0))
    figures, warnings = _like_mismatch(avatar, same)
    assert warnings == [] and figures["skin_delta_e2000"] < 2
    figures, warnings = _like_mismatch(avatar, other)
    assert figures["skin_delta_e2000"] > LIKE_SKIN_MISMATCH_DE
    assert len(warnings) == 1 and f"ΔE2000 {figures['skin_delta_e2000']:.1f}" in warnings[0]


def test_like_without_a_fit_report_is_not_compared(tmp_path):
    from fiton_usd.assemble.skin import SkinEstimate
    from fiton_usd.pipeline import _like_mismatch

    figures, warnings = _like_mismatch(tmp_path / "Bob.usda", SkinEstimate((0.5, 0.4, 0.3), (1.0, 1.0, 1.0)))
    assert figures == {"compared": False} and warnings == []


# ------------------------------------------------------------------------------------------ the flows (slow)
@pytest.mark.slow
def test_build_with_dress_writes_the_photo_matched_look_beside_the_avatar(tmp_path):
    pytest.importorskip("mediapipe")
    from pxr import Usd

    from fiton_usd.pipeline import BuildRequest, build, dress_build, write_build

    result = build(BuildRequest(photo=ROOT / "catalog/samples/dressed_01.jpg", name="Ann", dress=True))
    root = write_build(result, tmp_path / "Ann")
    fit = json.loads((tmp_path / "Ann" / "fit.json").read_text())
    assert fit["outfit"]["look"] == "Ann.look.usda"
    assert fit["outfit"]["choice"]["full"] == "dress" and fit["outfit"]["choice"]["outer"] == "jacket"
    dressed = dress_build(result, root)
    assert dressed.look == tmp_path / "Ann" / "Ann.look.usda"
    assert dressed.default["full"] == "dress" and dressed.default["outer"] == "jacket"
    assert dressed.default["top"] == "none" and dressed.default["bottom"] == "none"
    stage = Usd.Stage.Open(str(dressed.look))
    record = dict(stage.GetRootLayer().customLayerData)["fiton"]
    assert record["outfit"]["choice"]["full"] == "dress"
    assert {"tshirt", "longsleeve", "trousers", "shorts", "skirt"} <= {f.garment.info.id for f in dressed.fitted}


def test_the_reading_selects_only_what_the_look_has():
    from fiton_usd.pipeline import _outfit_selection

    outfit = {"choice": {"top": None, "bottom": None, "full": "dress", "outer": "jacket", "feet": None},
              "tint_linear": {"dress": [0.2, 0.03, 0.05], "jacket": [0.4, 0.4, 0.4]}}
    default, colours = _outfit_selection(outfit, CATALOGUE)
    assert default == {"top": "none", "bottom": "none", "full": "dress", "outer": "jacket"}  # feet: the look's own
    assert colours == {"dress": (0.2, 0.03, 0.05), "jacket": (0.4, 0.4, 0.4)}
    tops_and_bottoms = [g for g in CATALOGUE if g.slot in ("top", "bottom")]
    default, colours = _outfit_selection(outfit, tops_and_bottoms)
    assert default == {} and colours == {}  # the dress is not in this look: its own default, not a bare body


def test_a_bare_body_wears_nothing():
    image, kp, mask = paint(legs="none", top=SKIN, sleeves="short")
    reading = read(image, kp, mask)
    assert reading.choice == {"top": None, "bottom": None, "full": None, "outer": None, "feet": None}
    assert reading.evidence["torso_cloth"] < 0.5
    assert reading.tint_linear == {}
