"""Mitsuba renders of avatar stages: silhouettes, files written, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.assemble import body_avatar
from fiton_usd.cli.main import main
from fiton_usd.imageio import read_image, write_image
from fiton_usd.render import RenderOptions, render_stage
from fiton_usd.render.raster import silhouette
from fiton_usd.render.scene import read_stage
from fiton_usd.usd import write_avatar
from fiton_usd.usd.stage import prepare_stage


@pytest.fixture(scope="module")
def stage_path(open_body, tmp_path_factory):
    avatar = body_avatar(open_body, name="Rin", phenotype={"gender": 0.7}, texture_size=64)
    return write_avatar(avatar, tmp_path_factory.mktemp("avatars") / "Rin")


def test_render_alpha_matches_the_projected_silhouette(stage_path, tmp_path):
    options = RenderOptions(width=256, height=320, spp=8, clip="tpose", transparent=True)
    result = render_stage(stage_path, tmp_path, options)
    rendered = result.alpha[0] > 0.5
    meshes = read_stage(prepare_stage(stage_path, clip="tpose"), result.time)
    expected = np.zeros_like(rendered)
    for m in meshes:
        expected |= silhouette(m.points, m.triangles, result.camera)
    iou = (rendered & expected).sum() / (rendered | expected).sum()
    if iou < 0.98:
        actual = tmp_path / "actual_alpha.png"
        write_image(actual, np.stack([rendered, expected, np.zeros_like(rendered)], -1).astype(np.float32))
        pytest.fail(f"silhouette IoU {iou:.4f} < 0.98; rendered (red) vs projected (green): {actual}")
    png = read_image(result.frames[0])
    assert png.shape == (320, 256, 4)  # transparent renders keep their alpha


def test_turntable_writes_frames_and_a_contact_sheet(stage_path, tmp_path, capsys):
    code = main(["render", str(stage_path), "--turntable", "4", "--size", "48x64", "--spp", "2",
                 "--exr", "--out", str(tmp_path)])
    assert code == 0
    frames = sorted(tmp_path.glob("Rin_000?.png"))
    assert len(frames) == 4 and len(list(tmp_path.glob("Rin_000?.exr"))) == 4
    sheet = read_image(tmp_path / "Rin_sheet.png")
    assert sheet.shape[:2] == (128, 96)
    first, second = (read_image(f) for f in frames[:2])
    assert np.abs(first - second).mean() > 0.01  # the camera moved
    assert first.std() > 0.05  # a figure on a floor, not a blank frame
    assert np.abs(sheet[:64, :48] - first).max() <= 1 / 255 + 1e-6  # the sheet tiles the frames
    assert "4 frame(s)" in capsys.readouterr().out


def test_denoised_low_sample_frame_is_closer_to_the_reference(stage_path, tmp_path):
    reference = render_stage(stage_path, tmp_path / "ref", RenderOptions(width=64, height=80, spp=256))
    noisy = render_stage(stage_path, tmp_path / "noisy", RenderOptions(width=64, height=80, spp=4))
    clean = render_stage(stage_path, tmp_path / "clean", RenderOptions(width=64, height=80, spp=4, denoise=True))
    ref = read_image(reference.frames[0])
    err_noisy = np.abs(read_image(noisy.frames[0]) - ref).mean()
    err_clean = np.abs(read_image(clean.frames[0]) - ref).mean()
    assert err_clean < err_noisy


@pytest.mark.parametrize("argv, message", [
    (["--clip", "dance"], "no clip 'dance'; valid: apose, arms_raise, rest, tpose"),
    (["--variant", "upper=tshirt"], "has no variant set 'upper'; variant sets: clip"),
])
def test_render_bad_choices_exit_2_listing_valid_names(stage_path, argv, message, tmp_path, capsys):
    assert main(["render", str(stage_path), "--out", str(tmp_path / "r"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_render_refuses_a_stage_without_skelroot_or_with_a_missing_texture(tmp_path, capsys):
    from pathlib import Path

    bad = Path(__file__).parent / "data" / "bad"
    assert main(["render", str(bad / "no_skel_root.usda"), "--out", str(tmp_path / "a")]) == 2
    assert "no SkelRoot" in capsys.readouterr().err
    assert main(["render", str(bad / "missing_texture.usda"), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "missing.png" in err and "</Mini/Character/Body/Looks/Skin/Texture>" in err


def test_the_scalar_fallback_renders_the_body(tmp_path):
    # without libLLVM the renderer falls back to scalar_rgb; its mesh buffers have other types
    import subprocess
    import sys

    script = (
        "import sys\n"
        "from pathlib import Path\n"
        "from fiton_usd.render._mitsuba import load_mitsuba\n"
        "load_mitsuba('scalar_rgb')\n"
        "from fiton_usd import models\n"
        "from fiton_usd.assemble import body_avatar\n"
        "from fiton_usd.usd.avatar import write_avatar\n"
        "from fiton_usd.render import RenderOptions, render_stage\n"
        "d = Path(sys.argv[1])\n"
        "root = write_avatar(body_avatar(models.load('open-body'), name='S', texture_size=64), d / 'S')\n"
        "print(render_stage(root, d / 'f', RenderOptions(width=32, height=40, spp=2), name='S').frames[0])\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, check=True)
    image = read_image(done.stdout.strip().splitlines()[-1])
    # the body stands in the middle of the frame, on a plain backdrop
    assert np.abs(image[20, 16, :3] - image[2, 2, :3]).max() > 0.05
