"""``fiton compare`` dressed: the photo-matched look beside the other mesh, silhouette IoU and region colours."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fiton_usd.assemble import body_avatar
from fiton_usd.cli.main import main
from fiton_usd.garments import ClothMesh, Fabric, FittedGarment, Garment, GarmentInfo
from fiton_usd.imageio import write_image
from fiton_usd.render.compare import REGIONS, photo_regions, region_delta_e
from fiton_usd.usd import write_avatar
from fiton_usd.usd.garment import write_garment
from fiton_usd.usd.look import read_body, write_look

#: The dress's tint (linear RGB): a red the photo and our render must agree on.
RED = (0.55, 0.05, 0.05)


def _dress() -> Garment:
    """A wide open tube from the knees to the chest: a full garment that widens the silhouette."""
    around, along, radius = 24, 6, 0.26
    angles = np.linspace(0, 2 * np.pi, around, endpoint=False)
    ys = np.linspace(0.55, 1.42, along)
    points = np.stack([np.tile(radius * np.cos(angles), along), np.repeat(ys, around),
                       np.tile(0.02 + radius * np.sin(angles), along)], axis=1)
    # wound so that the normals face out
    tris = [[r * around + c, (r + 1) * around + (c + 1) % around, r * around + (c + 1) % around]
            for r in range(along - 1) for c in range(around)]
    tris += [[r * around + c, (r + 1) * around + c, (r + 1) * around + (c + 1) % around]
             for r in range(along - 1) for c in range(around)]
    tris = np.array(tris)
    rest = points[tris][..., :2]
    mesh = ClothMesh(points=points, triangles=tris, rest_xy=rest, face_panel=np.zeros(len(tris), int),
                     panel_names=("panel0",))
    info = GarmentInfo(id="dress", name="dress", category="short_sleeve_dress", slot="full", layer=0,
                       colour=(0.3, 0.3, 0.5))
    return Garment(info=info, fabric=Fabric(), mesh=mesh)


@pytest.fixture(scope="module")
def dressed_build(open_body, tmp_path_factory):
    """An avatar folder as ``fiton build --dress`` leaves it (avatar, look, fit.json) and a 'photo' of the look."""
    from fiton_usd.render import RenderOptions, render_stage

    base = tmp_path_factory.mktemp("dressed")
    folder = base / "Ada"
    avatar = write_avatar(body_avatar(open_body, name="Ada", texture_size=16), folder)
    garment = _dress()
    write_garment(garment, base / "catalog" / "dress")
    body = read_body(avatar)
    _, nearest = cKDTree(body.points).query(garment.mesh.points)
    fitted = FittedGarment(garment=garment, points=garment.mesh.points.astype(np.float32),
                           joint_indices=body.joint_indices[nearest], joint_weights=body.joint_weights[nearest],
                           joint_names=body.joint_names, method="surface", figures={})
    look = write_look(avatar, [fitted], folder / "Ada.look.usda", name="AdaLook", catalog=base / "catalog",
                      colours={"dress": RED})
    # the photo: the look itself, straight on, on a plain backdrop; its alpha the person mask
    options = RenderOptions(width=168, height=224, spp=4, azimuth_deg=0.0, elevation_deg=0.0, transparent=True)
    shot = render_stage(look, base / "photo", options, name="photo")
    alpha = shot.alpha[0]
    from fiton_usd.imageio import read_image

    rgba = np.asarray(read_image(shot.frames[0]), dtype=np.float32)
    photo = rgba[..., :3] * rgba[..., 3:4] + 0.5 * (1 - rgba[..., 3:4])
    write_image(base / "photo.png", photo)
    write_image(base / "mask.png", np.repeat((alpha > 0.5)[..., None], 3, axis=-1).astype(np.float32))
    camera = {key: np.asarray(value).tolist() for key, value in shot.camera.opencv().items()}
    camera |= {"width": 168, "height": 224}
    (folder / "fit.json").write_text(json.dumps({"camera": camera, "outfit": {"look": look.name}}))
    (base / "plain.json").write_text(json.dumps({"camera": camera}))
    other = base / "other.ply"
    assert main(["mesh", "--out", str(other)]) == 0
    return {"base": base, "avatar": avatar, "look": look, "other": other}


def _compare(build, tmp_path, stage, *extra) -> dict:
    out = tmp_path / "cmp"
    argv = ["compare", "--avatar", str(stage), "--other", str(build["other"]), "--photo",
            str(build["base"] / "photo.png"), "--mask", str(build["base"] / "mask.png"), "--turntable", "1",
            "--size", "48x64", "--spp", "2", "--out", str(out), *extra]
    assert main(argv) == 0
    return json.loads((out / "figures.json").read_text())


def test_compare_dresses_the_avatar_in_the_look_its_fit_report_names(dressed_build, tmp_path, capsys):
    figures = _compare(dressed_build, tmp_path, dressed_build["avatar"])
    assert figures["compared"] == "look" and figures["notes"] == []
    assert figures["fiton"]["silhouette_iou"] > 0.9, figures
    text = capsys.readouterr().out
    assert "Ada.look.usda (look)" in text and "silhouette IoU" in text
    assert (tmp_path / "cmp" / "compare_photo.png").is_file()


def test_a_look_given_is_compared_as_given_and_the_undressed_avatar_fits_the_photo_worse(dressed_build, tmp_path):
    as_look = _compare(dressed_build, tmp_path / "a", dressed_build["look"])
    undressed = _compare(dressed_build, tmp_path / "b", dressed_build["avatar"], "--undressed")
    assert as_look["compared"] == "look" and undressed["compared"] == "avatar"
    assert as_look["fiton"]["silhouette_iou"] == pytest.approx(
        _compare(dressed_build, tmp_path / "c", dressed_build["avatar"])["fiton"]["silhouette_iou"], abs=0.02)
    assert undressed["fiton"]["silhouette_iou"] < as_look["fiton"]["silhouette_iou"] - 0.1
    assert any("--undressed" in note for note in undressed["notes"])


def test_an_avatar_without_a_photo_matched_look_is_compared_undressed_with_a_note(dressed_build, tmp_path, capsys):
    figures = _compare(dressed_build, tmp_path, dressed_build["avatar"], "--fit",
                       str(dressed_build["base"] / "plain.json"))
    assert figures["compared"] == "avatar"
    assert "names no photo-matched look" in capsys.readouterr().out


def _person() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A person mask (a standing box with a head), BODY_25 keypoints and a face-landmark ring."""
    mask = np.zeros((200, 100), bool)
    mask[40:190, 30:70] = True
    mask[10:40, 40:60] = True
    kp = np.zeros((25, 3))
    for i, (x, y) in {2: (32, 45), 5: (68, 45), 9: (40, 100), 12: (60, 100), 10: (40, 145), 13: (60, 145),
                      11: (40, 185), 14: (60, 185)}.items():
        kp[i] = (x, y, 0.9)
    t = np.linspace(0, 2 * np.pi, 30)
    face = np.stack([50 + 8 * np.cos(t), 26 + 10 * np.sin(t)], axis=1)
    return mask, kp, face


def test_photo_regions_are_disjoint_and_lie_where_their_keypoints_are():
    mask, kp, face = _person()
    hair = np.zeros_like(mask)
    hair[10:18, 40:60] = True
    regions = photo_regions(mask, kp, face, hair)
    assert list(regions) == list(REGIONS) and all(r.sum() > 50 for r in regions.values())
    stacked = np.stack(list(regions.values())).astype(int)
    assert stacked.sum(0).max() == 1 and not (stacked.sum(0) & ~mask).any()
    rows = {name: np.nonzero(r.any(axis=1))[0] for name, r in regions.items()}
    assert rows["hair"].max() < rows["face"].max() < rows["top"].min() + 5
    assert 44 <= rows["top"].min() and rows["top"].max() <= 101 and 99 <= rows["bottom"].min()
    assert photo_regions(mask, None, None)["top"].sum() == 0  # nothing detected: empty regions


def test_region_delta_e_is_zero_for_the_photo_itself_and_grows_with_a_tint():
    mask, kp, face = _person()
    regions = photo_regions(mask, kp, face)
    rng = np.random.default_rng(3)
    photo = np.clip(0.5 + 0.05 * rng.standard_normal((*mask.shape, 3)), 0, 1)
    same = region_delta_e(photo, photo, mask, regions)
    assert same["hair"] is None and all(same[k] == 0.0 for k in ("face", "top", "bottom"))
    tinted = photo.copy()
    tinted[regions["top"]] *= (1.0, 0.6, 0.6)
    moved = region_delta_e(photo, tinted, mask, regions)
    assert moved["top"] > 10 and moved["bottom"] == 0.0
    assert region_delta_e(photo, photo, np.zeros_like(mask), regions)["top"] is None  # nothing covered


def test_the_dressed_evaluation_reads_true_colours_and_reports_the_median_against_the_target():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    import eval_dressed

    truth = {"fabrics": {"/D000Look/Character/Garments/full/dress/Looks/Fabric/PreviewSurface": [0.4, 0.1, 0.1],
                         "/D000Look/Character/Garments/outer/jacket/Looks/Fabric/PreviewSurface": [0.4, 0.4, 0.4]}}
    assert eval_dressed._colours(truth) == {"dress": (0.4, 0.1, 0.1), "jacket": (0.4, 0.4, 0.4)}
    rows = [{"case": f"D{k}", "iou_dressed": v, "iou_undressed": v - 0.1, "de_top": None} for k, v in
            enumerate((0.95, 0.85, 0.92))]
    lines, iou, met = eval_dressed.report(rows, seed=11, outfit="truth", seconds=1.0)
    assert iou == pytest.approx(0.92) and met
    assert any("dressed silhouette IoU, median | 0.920 | ≥ 0.9 | yes" in line for line in lines)
    assert not eval_dressed.report(rows[1:2], seed=11, outfit="truth", seconds=1.0)[2]
