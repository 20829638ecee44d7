"""A usdz reads like its .usda: render, compare, dress and inspect take packages (textures through Ar)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fiton_usd.assemble import body_avatar
from fiton_usd.cli.main import main
from fiton_usd.imageio import read_image, write_image
from fiton_usd.render import RenderOptions, render_stage
from fiton_usd.usd import write_avatar
from fiton_usd.usd.package import package_usdz

#: Tiny frames: the comparison is of pixels, not of looks.
TINY = {"width": 48, "height": 64, "spp": 2}


@pytest.fixture(scope="module")
def avatar(open_body, tmp_path_factory):
    """An avatar stage (``Uma/Uma.usda``, 64 px textures) and its usdz beside the folder."""
    folder = tmp_path_factory.mktemp("usdz")
    root = write_avatar(body_avatar(open_body, name="Uma", phenotype={"gender": 0.4}, texture_size=64),
                        folder / "Uma")
    usdz = folder / "Uma.usdz"
    package_usdz(root, usdz)
    return root, usdz


@pytest.fixture(scope="module")
def look(avatar, tmp_path_factory):
    """A look of the usdz (written by ``fiton dress``) and that look packaged."""
    _, usdz = avatar
    folder = tmp_path_factory.mktemp("looks")
    look = folder / "looks" / "A.usda"
    assert main(["dress", str(usdz), "--garments", "tshirt", "--out", str(look)]) == 0
    packaged = folder / "A.usdz"
    package_usdz(look, packaged)  # its findings (the pattern's .json) are another issue's
    return look, packaged


def _same_pixels(a, b, tmp_path):
    """The same image: usually bit for bit; under heavy load Mitsuba's LLVM variant has been seen
    to redraw the figure's noise (1 run in 5, also with no usdz involved), so the colour means must
    agree within 2e-3 and the pixels within 0.04 on average (2 spp noise); a missing texture moves
    the mean by 0.05."""
    pa, pb = read_image(a), read_image(b)
    if pa.shape != pb.shape or not (np.abs(pa.mean((0, 1)) - pb.mean((0, 1))).max() < 2e-3
                                    and np.abs(pa - pb).mean() < 0.04):
        diff = tmp_path / "difference.png"
        write_image(diff, np.abs(pa - pb)[..., :3] if pa.shape == pb.shape else pa[..., :3])
        pytest.fail(f"renders differ: {a} vs {b} (difference {diff})")


def test_a_usdz_renders_the_same_image_as_its_usda(avatar, tmp_path):
    root, usdz = avatar
    options = RenderOptions(**TINY, clip="apose")
    from_usda = render_stage(root, tmp_path / "usda", options)
    from_usdz = render_stage(usdz, tmp_path / "usdz", options)
    assert from_usdz.frames[0].name == "Uma.png"
    _same_pixels(from_usda.frames[0], from_usdz.frames[0], tmp_path)
    assert read_image(from_usdz.frames[0])[..., :3].std() > 0.02  # a textured figure, not a blank frame


def test_fiton_render_takes_a_usdz(avatar, tmp_path, capsys):
    _, usdz = avatar
    assert main(["render", str(usdz), "--size", "32x40", "--spp", "1", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "Uma.png").is_file()


def test_a_look_references_the_usdz_it_dresses(avatar, look):
    from pxr import Sdf

    _, usdz = avatar
    look_path, _ = look
    layer = Sdf.Layer.FindOrOpen(str(look_path))
    root = layer.GetPrimAtPath(layer.defaultPrim)
    # the avatar, and the fitted layer's pose-corrective weights for its clips
    references = [r for r in root.referenceList.GetAddedOrExplicitItems() if not r.assetPath.endswith(".fitted.usdc")]
    (reference,) = references
    assert (look_path.parent / reference.assetPath).resolve() == usdz.resolve()


def test_a_packaged_look_renders_as_the_look(look, tmp_path):
    look_path, packaged = look
    options = RenderOptions(**TINY, variants={"top": "tshirt"})
    from_usda = render_stage(look_path, tmp_path / "usda", options)
    from_usdz = render_stage(packaged, tmp_path / "usdz", options)  # textures two packages deep
    _same_pixels(from_usda.frames[0], from_usdz.frames[0], tmp_path)


def test_inspect_reads_a_usdz_with_its_textures_resolved(avatar, capsys):
    _, usdz = avatar
    assert main(["inspect", str(usdz), "--json", "--history", "--variant", "clip=tpose"]) == 0
    info = json.loads(capsys.readouterr().out)
    textures = [t for m in info["materials"] for t in m["textures"]]
    assert textures and all(t["resolved"] for t in textures)
    assert [h["step"] for h in info["history"]][-2:] == ["materials", "body"]


def test_muting_a_layer_inside_a_usdz_exits_2_naming_the_unpacked_stage(avatar, tmp_path, capsys):
    _, usdz = avatar
    assert main(["render", str(usdz), "--mute", "materials", "--size", "32x40", "--spp", "1",
                 "--out", str(tmp_path)]) == 2
    assert "unpacked stage" in capsys.readouterr().err


def test_compare_takes_a_usdz_avatar_and_gives_the_same_figures_and_images(avatar, tmp_path):
    root, usdz = avatar
    # a fit report as `fiton build` writes it: the photo's OpenCV camera, 2.5 m in front of the pelvis
    width, height = 48, 64
    camera = {"K": [[80.0, 0.0, width / 2], [0.0, 80.0, height / 2], [0.0, 0.0, 1.0]],
              "R": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], "t": [0.0, 0.9, 2.5],
              "width": width, "height": height}
    fit = root.parent / "fit.json"
    fit.write_text(json.dumps({"camera": camera}))
    mask = tmp_path / "mask.png"
    write_image(mask, np.ones((height, width, 3), np.float32))
    other = tmp_path / "other.ply"
    assert main(["mesh", "--out", str(other)]) == 0
    common = ["--other", str(other), "--photo", str(mask), "--mask", str(mask), "--turntable", "1",
              "--size", "32x40", "--spp", "1"]
    assert main(["compare", "--avatar", str(root), *common, "--out", str(tmp_path / "a")]) == 0
    assert main(["compare", "--avatar", str(usdz), "--fit", str(fit), *common, "--out", str(tmp_path / "b")]) == 0
    figures = [json.loads((tmp_path / k / "figures.json").read_text()) for k in "ab"]
    assert figures[0] == figures[1]
    assert figures[0]["other"]["components"] == 1 and figures[0]["other"]["holes"] == 0
    # the avatar's half of the pair, within the tolerance of _same_pixels (denoised, so smaller noise)
    ours = [read_image(tmp_path / k / "compare_0000.png")[:, :32] for k in "ab"]
    assert np.abs(ours[0].mean((0, 1)) - ours[1].mean((0, 1))).max() < 2e-3
    assert np.abs(ours[0] - ours[1]).mean() < 0.04, f"compare images differ: {tmp_path / 'a'} vs {tmp_path / 'b'}"
