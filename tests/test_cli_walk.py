"""Every subcommand walked through the mistakes a user makes: clean errors, no lost files.

A sandbox holds a user's own files (notes, a project folder, a mesh of theirs)
and fiton's own outputs (an avatar, a detection, a catalogue garment). Each
command is run against wrong outputs (a file where a folder goes, a folder
where a file goes, a folder fiton did not write, the working folder, fiton's
output of another kind, a read-only file system, a full disk) and junk inputs.
Each run must end in exit 2 (1 for a full disk) with a message naming the path,
never "a bug", and every file of the sandbox must hash the same afterwards.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fiton_usd.cli.main import main
from fiton_usd.imageio import write_image

REPO = Path(__file__).resolve().parents[1]
PHOTO = REPO / "catalog" / "samples" / "synthetic_01.png"

#: The detection of the photo, standing in for the detector.
OBSERVED = ["--keypoints", "det/keypoints.json", "--mask", "det/mask.png"]

#: (name, what it writes, argv with OUT for the output path). "folder": replaced whole; "file": one file;
#: "frames": files added to a folder.
WRITERS = [
    ("mesh", "file", ".obj", lambda s, out: ["mesh", "--out", out]),
    ("avatar", "folder", "", lambda s, out: ["avatar", "--name", "W", "--texture-size", "16", "--out", out]),
    ("build", "folder", "", lambda s, out: ["build", str(s / "photo.png"), *OBSERVED, "--out", out]),
    ("detect", "folder", "", lambda s, out: ["detect", str(s / "photo.png"), *OBSERVED, "--out", out]),
    ("compare", "folder", "", lambda s, out: ["compare", "--avatar", str(s / "avatars/Pia/Pia.usda"), "--other",
                                              str(s / "mine.obj"), "--photo", str(s / "photo.png"), "--out", out]),
    ("render", "frames", "", lambda s, out: ["render", str(s / "avatars/Pia/Pia.usda"), "--size", "16",
                                             "--spp", "1", "--out", out]),
    ("package", "file", ".usdz", lambda s, out: ["package", str(s / "avatars/Pia/Pia.usda"), "--usdz", out]),
    ("dress", "file", ".usda", lambda s, out: ["dress", str(s / "avatars/Pia/Pia.usda"), "--garments", "tshirt",
                                               "--catalog", str(s / "catalog"), "--out", out]),
]


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory, open_body):
    """A user's folder: their own files beside fiton's outputs."""
    s = tmp_path_factory.mktemp("sandbox")
    (s / "notes.txt").write_text("my notes\n")
    (s / "project" / "src").mkdir(parents=True)
    (s / "project" / "src" / "main.py").write_text("print('hello')\n")
    (s / "project" / "README.txt").write_text("read me\n")
    (s / "mine.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")  # a mesh of the user's, not fiton's
    (s / "mine.usda").write_text("#usda 1.0\ndef Xform \"Mine\" {}\n")
    (s / "mine.usdz").write_bytes(b"PK\x03\x04 not really")
    (s / "junk.bin").write_bytes(bytes(range(256)) * 8)
    (s / "junk.pkl").write_bytes(b"\x80\x04junk that is not a model" * 10)
    (s / "junk.npz").write_bytes(b"PK\x03\x04" + bytes(200))
    (s / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    (s / "junk.json").write_text("{\"format\": 3, \"panels\": [}")
    (s / "junk.usda").write_text("#usda 1.0\ndef Xform \"A\" {{{\n")
    shutil.copyfile(PHOTO, s / "photo.png")
    cwd = os.getcwd()
    os.chdir(s)
    try:
        assert main(["avatar", "--name", "Pia", "--texture-size", "32", "--out", "avatars/Pia"]) == 0
        # a detection of the photo from hand-made keypoints and mask (no detector needed)
        keypoints = np.zeros((25, 3))
        keypoints[:, :2] = [[200 + 3 * i, 100 + 15 * i] for i in range(25)]
        keypoints[:, 2] = 0.9
        (s / "kp.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": keypoints.ravel().tolist()}]}))
        mask = np.zeros((512, 384, 1), np.float32)
        mask[60:480, 120:260] = 1.0
        write_image(s / "mask.png", mask)
        assert main(["detect", "photo.png", "--keypoints", "kp.json", "--mask", "mask.png", "--out", "det"]) == 0
        (s / "catalog").mkdir()
        shutil.copytree(REPO / "catalog" / "tshirt", s / "catalog" / "tshirt")
        assert main(["package", "avatars/Pia/Pia.usda", "--usdz", "Pia.usdz"]) == 0
    finally:
        os.chdir(cwd)
    return s


@pytest.fixture
def in_sandbox(sandbox, capsys):
    """Run in the sandbox; check afterwards that no file of it changed."""
    before = _hashes(sandbox)
    cwd = os.getcwd()
    os.chdir(sandbox)
    capsys.readouterr()
    try:
        yield sandbox
    finally:
        os.chdir(cwd)
    after = _hashes(sandbox)
    lost = {k for k in before if after.get(k) != before[k]}
    assert not lost, f"user files changed or lost: {sorted(lost)}"
    assert not set(after) - set(before), f"files left behind: {sorted(set(after) - set(before))}"


def _run_refused(argv, capsys, path: str, code: int = 2) -> str:
    assert main(argv) == code, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "a bug" not in err and "Traceback" not in err
    assert repr(path) in err or path in err, f"{path!r} not named in: {err}"
    return err


def _conflicts(kind: str, suffix: str) -> list[tuple[str, str]]:
    """(output path, what the error must say) for the wrong outputs of a writer of ``kind``."""
    if kind == "folder":
        return [("notes.txt", "--force"), ("project", "--force"), (".", ("current folder", "input")),
                ("mine.obj", "--force")]
    if kind == "file":
        mine = {".obj": "mine.obj", ".usda": "mine.usda", ".usdz": "mine.usdz"}[suffix]
        return [(mine, "--force"), ("project", "--force"), ("avatars/Pia", "--force")]
    return [("notes.txt", "--force")]


CASES = [(name, kind, suffix, argv, out, says) for name, kind, suffix, argv in WRITERS
         for out, says in _conflicts(kind, suffix)]


@pytest.mark.parametrize("name, kind, suffix, argv, out, says", CASES,
                         ids=[f"{c[0]}-{c[4]}" for c in CASES])
def test_a_wrong_output_is_refused_and_nothing_is_touched(in_sandbox, capsys, name, kind, suffix, argv, out, says):
    err = _run_refused(argv(in_sandbox, out), capsys, out)
    assert any(text in err for text in ((says,) if isinstance(says, str) else says)), err


@pytest.mark.parametrize("name, argv", [("detect", WRITERS[3][3]), ("compare", WRITERS[4][3])])
def test_fitons_output_of_another_kind_is_refused(in_sandbox, capsys, name, argv):
    err = _run_refused(argv(in_sandbox, "avatars/Pia"), capsys, "avatars/Pia")
    assert "avatar" in err and "--force" in err


def test_an_avatar_does_not_replace_a_detection(in_sandbox, capsys):
    err = _run_refused(WRITERS[1][3](in_sandbox, "det"), capsys, "det")
    assert "detection" in err


def test_render_does_not_replace_a_picture_fiton_did_not_write(in_sandbox, capsys, tmp_path):
    frames = in_sandbox / "project"
    shutil.copyfile(PHOTO, frames / "Pia.png")  # the user's own picture where the frame would go
    try:
        before = (frames / "Pia.png").read_bytes()
        _run_refused(WRITERS[5][3](in_sandbox, "project"), capsys, "project/Pia.png")
        assert (frames / "Pia.png").read_bytes() == before
    finally:
        (frames / "Pia.png").unlink()


def test_an_input_is_never_replaced_even_with_force(in_sandbox, capsys):
    err = _run_refused(["detect", "det/overlay.png", "--keypoints", "det/keypoints.json", "--mask", "det/mask.png",
                        "--out", "det", "--force"], capsys, "det")
    assert "input" in err
    _run_refused(["dress", "avatars/Pia/Pia.usda", "--garments", "tshirt", "--catalog", "catalog",
                  "--out", "avatars/Pia/Pia.usda", "--force"], capsys, "avatars/Pia/Pia.usda")


@pytest.mark.parametrize("action", ["import", "build"])
def test_the_catalogue_keeps_a_trained_garment_without_force(in_sandbox, capsys, action):
    if action == "import":
        argv = ["garment", "import", "mine.obj", "--id", "tshirt", "--category", "short_sleeve_top",
                "--slot", "top", "--catalog", "catalog"]
    else:
        argv = ["garment", "build", str(REPO / "catalog/tshirt/tshirt.pattern.json"), "--catalog", "catalog"]
    err = _run_refused(argv, capsys, "catalog/tshirt/tshirt.usda")
    assert "drape correction" in err and "regression" in err and "--force" in err


# ------------------------------------------------------------------------------------- file systems
def _mount(folder: Path, options: str) -> bool:
    folder.mkdir()
    if os.geteuid() != 0:
        return False
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True)
    return done.returncode == 0


@pytest.fixture
def read_only(in_sandbox):
    """A read-only place: a read-only tmpfs as root, a folder without write permission otherwise."""
    folder = in_sandbox / "readonly"
    mounted = _mount(folder, "ro,size=1m")
    if not mounted:
        folder.chmod(0o555)
    try:
        yield "readonly"
    finally:
        if mounted:
            subprocess.run(["umount", str(folder)], check=True)
        folder.chmod(0o755)
        folder.rmdir()


@pytest.fixture
def full_disk(in_sandbox):
    """A file system of 64 kB, filled up: no output fits."""
    folder = in_sandbox / "full"
    if not _mount(folder, "size=64k"):
        folder.rmdir()
        pytest.skip("a full file system needs root (mount -t tmpfs); CI runs as root")
    try:
        with open(folder / "filler", "wb", buffering=0) as f:
            for chunk in (4096, 1):  # to the last byte
                with contextlib.suppress(OSError):
                    while True:
                        f.write(bytes(chunk))
        yield "full"
        left = sorted(p.name for p in folder.iterdir() if p.name != "filler")
        assert not left, f"partial output left: {left}"
    finally:
        subprocess.run(["umount", str(folder)], check=True)
        folder.rmdir()


#: Writers quick enough to run to the write (build and compare fit and render first: their writes are
#: the same atomic folder as detect's and avatar's).
QUICK = [w for w in WRITERS if w[0] not in ("build", "compare")]


@pytest.mark.parametrize("name, kind, suffix, argv", QUICK, ids=[w[0] for w in QUICK])
def test_a_read_only_place_is_a_clean_error(read_only, capsys, name, kind, suffix, argv):
    out = f"{read_only}/out{suffix}"
    err = _run_refused(argv(Path.cwd(), out), capsys, read_only)
    assert "write" in err


@pytest.mark.parametrize("name, kind, suffix, argv", QUICK, ids=[w[0] for w in QUICK])
def test_a_full_disk_is_a_failed_run_that_leaves_nothing(full_disk, capsys, name, kind, suffix, argv):
    out = f"{full_disk}/out{suffix}"
    err = _run_refused(argv(Path.cwd(), out), capsys, full_disk, code=1)
    assert "space" in err


# ------------------------------------------------------------------------------------- junk inputs
#: (argv, what the message must name)
JUNK = [
    (["models", "junk.pkl"], "junk.pkl"), (["models", "junk.npz"], "junk.npz"), (["models", "junk.bin"], "junk.bin"),
    (["models", "project"], "project"), (["mesh", "--model", "junk.pkl", "--out", "x.obj"], "junk.pkl"),
    (["avatar", "--model", "junk.npz", "--name", "X", "--out", "x"], "junk.npz"),
    (["validate", "junk.usda"], "junk.usda"), (["validate", "project"], "project"),
    (["validate", "missing.usda"], "missing.usda"), (["inspect", "junk.usda"], "junk.usda"),
    (["inspect", "project"], "project"), (["render", "junk.usda", "--out", "r"], "junk.usda"),
    (["render", "mine.usdz", "--out", "r"], "mine.usdz"), (["package", "junk.usda", "--usdz", "x.usdz"], "junk.usda"),
    (["detect", "junk.png", "--out", "d"], "junk.png"), (["detect", "project", "--out", "d"], "project"),
    (["build", "junk.png", "--out", "b"], "junk.png"),
    (["compare", "--avatar", "junk.usda", "--other", "mine.obj", "--photo", "photo.png", "--out", "c"], "junk.usda"),
    (["compare", "--avatar", "avatars/Pia/Pia.usda", "--other", "junk.bin", "--photo", "photo.png", "--out", "c"],
     "fit.json"),
    (["dress", "junk.usda", "--garments", "tshirt", "--out", "l.usda"], "junk.usda"),
    (["dress", "avatars/Pia", "--garments", "tshirt", "--out", "l.usda"], "avatars/Pia"),
    (["dress", "mine.usda", "--garments", "tshirt", "--out", "l.usda"], "mine.usda"),
    (["dress", "avatars/Pia/Pia.usda", "--garments", "tshirt", "--out", "l.obj"], "l.obj"),
    (["garment", "import", "junk.bin", "--id", "g", "--category", "short_sleeve_top", "--slot", "top",
      "--catalog", "c"], "junk.bin"),
    (["garment", "import", "junk.json", "--id", "g", "--category", "short_sleeve_top", "--slot", "top",
      "--catalog", "c"], "junk.json"),
    (["garment", "build", "junk.json", "--catalog", "c"], "junk.json"),
    (["garment", "build", "project", "--catalog", "c"], "project"),
    (["garment", "list", "--catalog", "notes.txt"], "notes.txt"),
]


@pytest.mark.parametrize("argv, named", JUNK, ids=[" ".join(a[:3]) for a, _ in JUNK])
def test_a_junk_input_is_a_clean_error(in_sandbox, capsys, argv, named):
    assert main(argv) == 2, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "a bug" not in err and "Traceback" not in err
    assert named in err, f"{named!r} not named in: {err}"


def test_force_replaces_what_is_there(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "mine.obj").write_text("v 0 0 0\n")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        assert main(["mesh", "--out", "mine.obj", "--force"]) == 0
        assert Path("mine.obj").read_text().startswith("# fiton-usd")
        assert main(["mesh", "--out", "mine.obj"]) == 0  # now fiton's own: replaced without --force
        assert main(["avatar", "--name", "N", "--texture-size", "16", "--out", "notes.txt", "--force"]) == 0
        assert Path("notes.txt", "N.usda").is_file()
    finally:
        os.chdir(cwd)


# ------------------------------------------------------------------------ what a rerun may replace
def test_a_rerun_keeps_a_file_the_user_added_to_fitons_folder(tmp_path, capsys):
    out = tmp_path / "Ada"
    argv = ["avatar", "--name", "Ada", "--texture-size", "16", "--out", str(out)]
    assert main(argv) == 0
    (out / "mynotes.txt").write_text("mine")
    err = _run_refused(argv, capsys, str(out))
    assert "mynotes.txt" in err and "--force" in err
    (out / "mynotes.txt").unlink()
    (out / "Ada.usda").write_text((out / "Ada.usda").read_text() + "\n")  # a hand edit
    err = _run_refused(argv, capsys, str(out))
    assert "Ada.usda (changed)" in err
    assert main([*argv, "--force"]) == 0


def test_no_output_replaces_a_file_the_stage_reads(in_sandbox, capsys):
    # the frame would land on the avatar's own texture; the look on its body layer or a catalogue garment
    name = "skin"
    assert main(["avatar", "--name", name, "--texture-size", "16", "--out", "project2"]) == 0
    try:
        _run_refused(["render", f"project2/{name}.usda", "--size", "16", "--spp", "1", "--out", "project2/textures",
                      "--force"], capsys, "project2/textures/skin.png")
        for target in ("avatars/Pia/body.usdc", "catalog/tshirt/tshirt.usda", "catalog/tshirt/tshirt.data.usdc"):
            err = _run_refused(["dress", "avatars/Pia/Pia.usda", "--garments", "tshirt", "--catalog", "catalog",
                                "--out", target, "--force"], capsys, target)
            assert "input" in err or ".usda" in err
    finally:
        shutil.rmtree(in_sandbox / "project2")


def test_a_garment_does_not_replace_a_data_file_it_did_not_write(in_sandbox, capsys):
    (in_sandbox / "project" / "y.data.usdc").write_text("mine")
    try:
        _run_refused(["garment", "import", "mine.obj", "--id", "y", "--category", "short_sleeve_top", "--slot", "top",
                      "--out", "project"], capsys, "project/y.data.usdc")
    finally:
        (in_sandbox / "project" / "y.data.usdc").unlink()


def test_a_link_to_an_avatar_folder_stays_a_link(tmp_path):
    real = tmp_path / "av" / "Ada"
    argv = ["avatar", "--name", "Ada", "--texture-size", "16", "--out"]
    assert main([*argv, str(real)]) == 0
    link = tmp_path / "adalink"
    link.symlink_to(real)
    assert main([*argv, str(link) + "/"]) == 0
    assert link.is_symlink() and (real / "Ada.usda").is_file()


def test_an_interrupted_turntable_adds_no_frame(tmp_path, open_body):
    from fiton_usd.assemble import body_avatar
    from fiton_usd.render import RenderOptions, render_stage
    from fiton_usd.usd import write_avatar

    root = write_avatar(body_avatar(open_body, name="Tt", texture_size=16), tmp_path / "Tt")
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "mine.txt").write_text("mine")

    def interrupt(done, total, seconds):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_stage(root, tmp_path / "frames", RenderOptions(width=16, height=16, spp=1, turntable=4),
                     progress=interrupt)
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == ["mine.txt"]
    result = render_stage(root, tmp_path / "frames", RenderOptions(width=16, height=16, spp=1, turntable=4))
    assert len(result.frames) == 4 and all(f.is_file() for f in result.frames) and result.contact_sheet.is_file()
