"""Fuzzed readers: no user file makes a reader raise anything but FitonError, hang, or write a file.

One property test per reader of user files: photos, mask images, keypoint JSON, pattern JSON,
garment meshes (OBJ, glTF/GLB, USD), model files (npz, pkl) and stage paths. Each example
writes one file into a fresh folder and calls the reader on it; the reader must return or
raise a :class:`~fiton_usd.errors.FitonError`, finish within :data:`DEADLINE_MS`, write no
file anywhere (Python-level writes are watched with an audit hook, the folder is compared
before and after, and the call runs with that folder as the working directory).

The files are realistic mutations of a valid seed written here (a real PNG/JPEG/TIFF/EXR, a
real keypoint file, the catalogue's t-shirt pattern, the committed tube-shirt meshes, model
files in the official SMPL / FLAME layouts): random bytes, truncations, byte flips, headers
declaring huge images, token replacements (NaN, inf, huge numbers, bad indices) and
structured JSON mutations (wrong types, missing keys, deep nesting).

Profiles (registered here, applied per test, so other test modules are not affected):
``FITON_FUZZ=fast`` (default, :data:`FAST_EXAMPLES` per reader, for ``make test``) and
``FITON_FUZZ=eval`` (:data:`EVAL_EXAMPLES` per reader, for ``make eval``);
``FITON_FUZZ_EXAMPLES=N`` overrides the count. ``--hypothesis-show-statistics`` prints the
examples run per reader.
"""

from __future__ import annotations

import copy
import faulthandler
import functools
import hashlib
import io
import json
import math
import os
import pickle
import shutil
import signal
import struct
import sys
import tempfile
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import FLAME_PARENTS, SMPL_PARENTS, synthetic_layout, write_official_pickle
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import fiton_usd.usd  # noqa: F401  (registers the garment importer's USD reader)
from fiton_usd.errors import FitonError

ROOT = Path(__file__).resolve().parent.parent
GARMENT_DATA = ROOT / "tests" / "data" / "garments"

FAST_EXAMPLES = 40
EVAL_EXAMPLES = 2000
#: A reader call slower than this fails the example (a few seconds: "hang past a few seconds").
DEADLINE_MS = 5000
#: A Python-level hang is interrupted after this many seconds; C code that never returns
#: to Python is stopped (with every thread's traceback) after three times as long.
HARD_LIMIT_S = 20

_common = dict(deadline=DEADLINE_MS, print_blob=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                      HealthCheck.data_too_large, HealthCheck.filter_too_much])
settings.register_profile("fiton-fuzz-fast", max_examples=FAST_EXAMPLES, **_common)
settings.register_profile("fiton-fuzz-eval", max_examples=EVAL_EXAMPLES, **_common)
PROFILE = os.environ.get("FITON_FUZZ", "fast")
_profile = settings.get_profile(f"fiton-fuzz-{PROFILE}")
if os.environ.get("FITON_FUZZ_EXAMPLES"):
    _profile = settings(_profile, max_examples=int(os.environ["FITON_FUZZ_EXAMPLES"]))
FUZZ = _profile


# ---------------------------------------------------------------- the guard around each call


class _Hang(BaseException):  # noqa: N818 - not an Exception, so no reader's except clause hides it
    """A reader ran past HARD_LIMIT_S."""


class _WriteWatch:
    """Audit hook: records file writes, creations, renames and removals while armed."""

    _PATH_EVENTS = {"os.remove": 1, "os.rmdir": 1, "os.mkdir": 1, "os.rename": 2, "os.link": 2,
                    "os.symlink": 2, "os.truncate": 1, "os.chmod": 1, "os.chown": 1, "os.utime": 1,
                    "shutil.copyfile": 2, "shutil.copytree": 2, "shutil.move": 2, "shutil.rmtree": 1}
    _WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND

    def __init__(self) -> None:
        self.armed = False
        self.seen: list[tuple[str, str]] = []

    def __call__(self, event: str, args: tuple) -> None:
        if not self.armed:
            return
        if event == "open":
            path, _mode, flags = args
            if isinstance(flags, int) and flags & self._WRITE_FLAGS and isinstance(path, str | bytes | os.PathLike):
                self.seen.append((event, os.fsdecode(path)))
        elif event in self._PATH_EVENTS:
            for path in args[: self._PATH_EVENTS[event]]:
                if isinstance(path, str | bytes | os.PathLike):
                    self.seen.append((event, os.fsdecode(path)))


_WATCH = _WriteWatch()
sys.addaudithook(_WATCH)


@functools.cache
def _hang_log(scratch: Path):
    return open(scratch / "hang.log", "w")  # noqa: SIM115 - open for the life of the process, for faulthandler


def _on_alarm(signum, frame):
    raise _Hang(f"reader still running after {HARD_LIMIT_S} s")


def _snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def check_reader(scratch: Path, name: str, content: bytes, read) -> None:
    """Write ``content`` as ``name`` in a fresh folder, call ``read(path)``, check the contract."""
    folder = Path(tempfile.mkdtemp(dir=scratch))
    try:
        path = folder / name
        path.write_bytes(content)
        before = _snapshot(folder)
        cwd = os.getcwd()
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        # C code that never returns: the process is ended with every thread's traceback in
        # SCRATCH/hang.log, beside a copy of the file (pytest's capture would swallow stderr)
        (scratch / "hang.input").write_bytes(content)
        faulthandler.dump_traceback_later(3 * HARD_LIMIT_S, exit=True, file=_hang_log(scratch))
        signal.setitimer(signal.ITIMER_REAL, HARD_LIMIT_S)
        os.chdir(folder)
        _WATCH.seen.clear()
        _WATCH.armed = True
        try:
            read(path)
            outcome = "returned"
        except FitonError as exc:
            assert str(exc), "a FitonError without a message"
            outcome = f"raised {type(exc).__name__}"
        except _Hang as exc:  # an assertion, so hypothesis shrinks and prints the file
            raise AssertionError(str(exc)) from None
        finally:
            _WATCH.armed = False
            os.chdir(cwd)
            signal.setitimer(signal.ITIMER_REAL, 0)
            faulthandler.cancel_dump_traceback_later()
            signal.signal(signal.SIGALRM, previous)
        assert not _WATCH.seen, f"the reader wrote files: {_WATCH.seen}"
        assert _snapshot(folder) == before, "the reader changed its folder"
        event(outcome)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# ---------------------------------------------------------------- generic mutations

SPECIAL_NUMBERS = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 1e-320, 0, -1, 2**31, 2**63,
                   10**400, -(10**30), 0.5]
SPECIAL_TOKENS = ["nan", "NaN", "inf", "-inf", "Infinity", "1e308", "-1e999", "0", "-1", "-2147483649",
                  "4294967296", "99999999999999999999", "1e-320", "0x10", "", " ", "/", "//", "1/2/3", "#",
                  "\x00", "é", "[", "]", "{", "}", "(", ")", '"', ",", "-", "."]


def _flips(seed: bytes):
    n = len(seed)
    return st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 255)), min_size=1, max_size=12).map(
        lambda edits: bytes(_apply_flips(seed, edits)))


def _apply_flips(seed: bytes, edits) -> bytearray:
    out = bytearray(seed)
    for i, b in edits:
        out[i] = b
    return out


def _splices(seed: bytes):
    """Delete, duplicate or insert a chunk somewhere in the seed."""
    n = len(seed)

    def apply(args):
        at, length, how, junk = args
        if how == "delete":
            return seed[:at] + seed[at + length:]
        if how == "duplicate":
            return seed[:at] + seed[at:at + length] * 2 + seed[at + length:]
        return seed[:at] + junk + seed[at:]

    return st.tuples(st.integers(0, n), st.integers(1, max(1, n // 4)),
                     st.sampled_from(["delete", "duplicate", "insert"]), st.binary(min_size=1, max_size=64)).map(apply)


def byte_mutations(seed: bytes):
    """Random bytes, truncations, byte flips and splices of ``seed``, and the seed itself."""
    return st.one_of(
        st.just(seed),
        st.binary(max_size=512),
        st.binary(max_size=64).map(lambda tail: seed[:16] + tail),  # a valid magic, junk after
        st.integers(0, len(seed) - 1).map(lambda n: seed[:n]),
        _flips(seed),
        _splices(seed),
    )


def token_mutations(text: str):
    """Replace, delete or duplicate whitespace-separated tokens and lines of a text format."""
    lines = text.splitlines(keepends=True)

    def apply(edits):
        out = list(lines) or [""]
        for line_no, token_no, how, token in edits:
            k = line_no % len(out)
            words = out[k].split(" ")
            j = token_no % len(words)
            if how == "token":
                ending = "\n" if out[k].endswith("\n") else ""
                words[j] = token
                out[k] = " ".join(words).rstrip("\n") + ending
            elif how == "delete_line":
                del out[k]
                if not out:
                    out = [""]
            elif how == "duplicate_line":
                out.insert(k, out[k])
            else:  # a line of junk
                out.insert(k, token + "\n")
        return "".join(out).encode("utf-8", "surrogatepass")

    edit = st.tuples(st.integers(0, 10**6), st.integers(0, 50),
                     st.sampled_from(["token", "token", "token", "delete_line", "duplicate_line", "insert"]),
                     st.sampled_from(SPECIAL_TOKENS) | st.text(max_size=6))
    return st.lists(edit, min_size=1, max_size=8).map(apply)


json_scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8),
                         st.sampled_from(SPECIAL_NUMBERS))
json_values = st.recursive(json_scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=4), max_leaves=12)


@st.composite
def mutated_json(draw, seed):
    """``seed`` (parsed JSON) with 1-4 subtrees replaced, removed, duplicated or retyped."""
    doc = copy.deepcopy(seed)
    for _ in range(draw(st.integers(1, 4))):
        doc = _mutate_node(draw, doc)
    return doc


def _mutate_node(draw, node):
    if isinstance(node, dict | list) and node and draw(st.integers(0, 3)) > 0:  # go deeper
        key = draw(st.sampled_from(list(node) if isinstance(node, dict) else list(range(len(node)))))
        node[key] = _mutate_node(draw, node[key])
        return node
    how = draw(st.sampled_from(["replace", "special", "drop", "grow", "wrap", "huge_list", "swap_type"]))
    if how == "special":
        return draw(st.sampled_from(SPECIAL_NUMBERS))
    if how == "drop" and isinstance(node, dict | list) and node:
        key = draw(st.sampled_from(list(node) if isinstance(node, dict) else list(range(len(node)))))
        del node[key]
        return node
    if how == "grow" and isinstance(node, list) and node and len(json.dumps(node)) < 100_000:
        return node + node[: draw(st.integers(1, len(node)))]
    if how == "grow" and isinstance(node, dict):
        node[draw(st.text(max_size=6))] = draw(json_values)
        return node
    if how == "wrap" and len(json.dumps(node)) < 100_000:
        return [node] if draw(st.booleans()) else {"value": node}
    if how == "huge_list":  # of scalars, so repeated mutations cannot multiply sizes
        return [draw(json_scalars)] * draw(st.integers(100, 3000))
    if how == "swap_type":
        return json.dumps(node) if draw(st.booleans()) else None
    return draw(json_values)


def json_documents(seed):
    """Parsed-JSON mutations of ``seed`` serialised (NaN and Infinity allowed, as Python writes them)."""
    return mutated_json(seed).map(lambda d: json.dumps(d).encode())


def deep_nesting():
    return st.integers(1, 200_000).map(lambda n: b"[" * n + b"1" + b"]" * (n // 2))


# ---------------------------------------------------------------- images: seeds and header mutations


def _write_seed_image(path: Path, height: int, width: int, channels: int, fmt: str, attrs=None) -> bytes:
    import OpenImageIO as oiio

    y, x = np.mgrid[0:height, 0:width]
    pixels = np.stack([(x / width), (y / height), ((x + y) % 7) / 7.0, np.ones_like(x, dtype=float)][:channels],
                      axis=-1).astype(np.float32)
    spec = oiio.ImageSpec(width, height, channels, {"uint8": oiio.UINT8, "half": oiio.HALF}[fmt])
    for k, v in (attrs or {}).items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), spec), oiio.geterror()
    out.write_image(pixels)
    out.close()
    return path.read_bytes()


@functools.cache
def image_seeds() -> dict[str, bytes]:
    folder = Path(tempfile.mkdtemp(prefix="fiton-fuzz-seeds-"))
    exif = {"Orientation": 6, "Exif:FocalLengthIn35mmFilm": 50, "Exif:SubjectDistance": 3.5}
    seeds = {
        "photo.png": _write_seed_image(folder / "a.png", 72, 64, 3, "uint8"),
        "photo.jpg": _write_seed_image(folder / "a.jpg", 64, 80, 3, "uint8", exif),
        "photo.tif": _write_seed_image(folder / "a.tif", 64, 64, 4, "uint8"),
        "photo.exr": _write_seed_image(folder / "a.exr", 64, 64, 3, "half"),
        "mask.png": _write_seed_image(folder / "m.png", 64, 72, 1, "uint8"),
    }
    shutil.rmtree(folder)
    return seeds


def _png_header(seed: bytes, width: int, height: int, depth: int, colour: int, fix_crc: bool) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    crc = zlib.crc32(b"IHDR" + ihdr) if fix_crc else 0
    return seed[:16] + ihdr + struct.pack(">I", crc) + seed[33:]


def _jpeg_header(seed: bytes, width: int, height: int, components: int) -> bytes:
    out = bytearray(seed)
    for marker in (b"\xff\xc0", b"\xff\xc2", b"\xff\xc1"):
        at = seed.find(marker)
        if at >= 0:
            out[at + 5:at + 9] = struct.pack(">HH", height, width)
            out[at + 9] = components
            break
    return bytes(out)


def _tiff_header(seed: bytes, values: dict[int, int]) -> bytes:
    """Set TIFF tags (ImageWidth 256, ImageLength 257, SamplesPerPixel 277, ...) to LONG values."""
    out = bytearray(seed)
    end = "<" if seed[:2] == b"II" else ">"
    (ifd,) = struct.unpack(end + "I", seed[4:8])
    (count,) = struct.unpack(end + "H", seed[ifd:ifd + 2])
    for k in range(count):
        at = ifd + 2 + 12 * k
        tag = struct.unpack(end + "H", seed[at:at + 2])[0]
        if tag in values:
            out[at + 2:at + 12] = struct.pack(end + "HII", 4, 1, values[tag] & 0xFFFFFFFF)
    return bytes(out)


def _exr_header(seed: bytes, box: tuple[int, int, int, int]) -> bytes:
    out = bytearray(seed)
    for name in (b"dataWindow\x00box2i\x00", b"displayWindow\x00box2i\x00"):
        at = seed.find(name)
        if at >= 0:
            at += len(name) + 4
            out[at:at + 16] = struct.pack("<iiii", *box)
    return bytes(out)


_side = st.one_of(st.integers(0, 100), st.integers(0, 2**16 - 1), st.sampled_from([30_001, 65_535, 2**31 - 1]))


def image_files(seeds: dict[str, bytes], names: list[str]):
    """(file name, content): byte mutations and header edits (huge, zero or odd sizes) of the seeds."""
    out = []
    for name in names:
        seed = seeds[name]
        out.append(st.tuples(st.just(name), byte_mutations(seed)))
        if name.endswith(".png"):
            out.append(st.tuples(st.just(name), st.builds(_png_header, st.just(seed), st.integers(0, 2**32 - 1) | _side,
                                                          _side, st.sampled_from([1, 2, 4, 8, 16, 3]),
                                                          st.sampled_from([0, 2, 3, 4, 6, 5]), st.booleans())))
        elif name.endswith(".jpg"):
            jpeg_side = st.integers(0, 2**16 - 1) | st.sampled_from([0, 30_001, 2**16 - 1])
            out.append(st.tuples(st.just(name), st.builds(_jpeg_header, st.just(seed), jpeg_side, jpeg_side,
                                                          st.sampled_from([0, 1, 3, 4, 255]))))
        elif name.endswith(".tif"):
            tags = st.dictionaries(st.sampled_from([256, 257, 258, 277, 278, 279, 273, 284, 322, 323]),
                                   st.integers(0, 2**32 - 1) | _side, min_size=1, max_size=4)
            out.append(st.tuples(st.just(name), st.builds(_tiff_header, st.just(seed), tags)))
        elif name.endswith(".exr"):
            box = st.tuples(st.integers(-2**31, 2**31 - 1) | _side, st.integers(-2**31, 2**31 - 1) | _side,
                            st.integers(-2**31, 2**31 - 1) | _side, st.integers(-2**31, 2**31 - 1) | _side)
            out.append(st.tuples(st.just(name), st.builds(_exr_header, st.just(seed), box)))
    return st.one_of(out)


# ---------------------------------------------------------------- photos and masks


@FUZZ
@given(data=st.data())
def test_photos_of_any_content_read_or_raise_fiton_errors(scratch, data):
    from fiton_usd.capture.photo import read_photo

    name, content = data.draw(image_files(image_seeds(), ["photo.png", "photo.jpg", "photo.tif", "photo.exr"]))
    check_reader(scratch, name, content, read_photo)


@FUZZ
@given(data=st.data())
def test_mask_images_of_any_content_read_or_raise_fiton_errors(scratch, data):
    from fiton_usd.capture.masks import read_mask

    name, content = data.draw(image_files(image_seeds(), ["mask.png", "photo.tif"]))
    check_reader(scratch, name, content, lambda path: read_mask(path, (64, 72)))


# ---------------------------------------------------------------- keypoint JSON


def _keypoint_seed_openpose() -> dict:
    rng = np.random.default_rng(5)

    def person(n):
        flat = np.c_[rng.uniform(0, 640, (n, 2)), rng.uniform(0, 1, n)].ravel()
        return {"person_id": [-1], "pose_keypoints_2d": [round(float(v), 3) for v in flat]}

    return {"version": 1.3, "people": [person(25), person(18)]}


def _keypoint_seed_coco() -> dict:
    rng = np.random.default_rng(6)
    kp = np.c_[rng.uniform(0, 640, (17, 2)).round(1), rng.integers(0, 3, 17)].ravel().tolist()
    return {"images": [{"id": 1}], "annotations": [{"image_id": 1, "keypoints": kp, "num_keypoints": 17}]}


def keypoint_files():
    openpose, coco = _keypoint_seed_openpose(), _keypoint_seed_coco()
    number = st.floats() | st.integers() | st.sampled_from(SPECIAL_NUMBERS) | json_scalars
    person = st.fixed_dictionaries({}, optional={
        "pose_keypoints_2d": st.sampled_from([75, 54, 51, 0, 1, 76]).flatmap(
            lambda n: st.lists(number, min_size=n, max_size=n)) | json_values,
        "person_id": json_values})
    annotation = st.fixed_dictionaries({"keypoints": st.sampled_from([51, 50, 0]).flatmap(
        lambda n: st.lists(number, min_size=n, max_size=n)) | json_values}, optional={"image_id": json_values})
    grammar = st.one_of(
        st.fixed_dictionaries({"people": st.lists(person | json_values, max_size=3) | json_values}),
        st.fixed_dictionaries({"annotations": st.lists(annotation | json_values, max_size=3) | json_values}),
        st.lists(annotation | json_values, max_size=3),
        json_values,
    ).map(lambda d: json.dumps(d).encode())
    text = json.dumps(openpose, indent=1)
    return st.one_of(
        json_documents(openpose), json_documents(coco), grammar,
        byte_mutations(text.encode()), token_mutations(text), deep_nesting(),
        st.binary(max_size=16).map(lambda b: b"\xff\xfe" + b),  # not UTF-8
    )


@FUZZ
@given(content=keypoint_files())
def test_keypoint_files_of_any_content_read_or_raise_fiton_errors(scratch, content):
    from fiton_usd.capture.keypoints import read_keypoints

    def read(path):
        people = read_keypoints(path)
        assert isinstance(people, list)
        for kp in people:
            assert kp.shape == (25, 3) and np.isfinite(kp).all(), kp

    check_reader(scratch, "keypoints.json", content, read)


# ---------------------------------------------------------------- pattern JSON

PATTERN = ROOT / "catalog" / "tshirt" / "tshirt.pattern.json"


def pattern_files():
    text = PATTERN.read_text()
    seed = json.loads(text)
    return st.one_of(json_documents(seed), json_documents(seed), byte_mutations(text.encode()),
                     token_mutations(text), deep_nesting(), st.just(b"\xff\xfe{}"))


@FUZZ
@given(content=pattern_files())
def test_pattern_files_of_any_content_load_or_raise_fiton_errors(scratch, content):
    from fiton_usd.garments.pattern import load_pattern

    check_reader(scratch, "shirt.pattern.json", content, load_pattern)


# ---------------------------------------------------------------- garment meshes


@functools.cache
def garment_body():
    from fiton_usd.garments.body import template_body

    return template_body()


def _import(body):
    from fiton_usd.garments.importer import import_garment

    def read(path):
        garment, report = import_garment(path, garment_id="fuzzed", category="vest", slot="top", body=body)
        assert np.isfinite(garment.mesh.points).all()
        json.dumps(report)

    return read


def _glb_with_json(seed: bytes, doc: dict) -> bytes:
    """A GLB with its JSON chunk replaced by ``doc`` (lengths kept consistent) and the seed's BIN chunk."""
    (json_len,) = struct.unpack("<I", seed[12:16])
    rest = seed[20 + json_len:]
    chunk = json.dumps(doc).encode()
    chunk += b" " * (-len(chunk) % 4)
    body = struct.pack("<I", len(chunk)) + b"JSON" + chunk + rest
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def _glb_json(seed: bytes) -> dict:
    (json_len,) = struct.unpack("<I", seed[12:16])
    return json.loads(seed[20:20 + json_len])


@functools.cache
def usdc_seed() -> bytes:
    from pxr import Sdf

    folder = Path(tempfile.mkdtemp(prefix="fiton-fuzz-seeds-"))
    layer = Sdf.Layer.FindOrOpen(str(GARMENT_DATA / "tube_shirt_zup_cm.usda"))
    layer.Export(str(folder / "tube.usdc"))
    content = (folder / "tube.usdc").read_bytes()
    shutil.rmtree(folder)
    return content


@FUZZ
@given(content=st.one_of(byte_mutations((GARMENT_DATA / "tube_shirt_cm.obj").read_bytes()),
                         token_mutations((GARMENT_DATA / "tube_shirt_cm.obj").read_text()),
                         token_mutations((GARMENT_DATA / "tube_shirt_cm.obj").read_text())))
def test_obj_garments_of_any_content_import_or_raise_fiton_errors(scratch, content):
    check_reader(scratch, "garment.obj", content, _import(garment_body()))


@FUZZ
@given(data=st.data())
def test_gltf_garments_of_any_content_import_or_raise_fiton_errors(scratch, data):
    seed = (GARMENT_DATA / "tube_shirt.glb").read_bytes()
    doc = _glb_json(seed)
    name, content = data.draw(st.one_of(
        st.tuples(st.just("garment.glb"), byte_mutations(seed)),
        st.tuples(st.just("garment.glb"), mutated_json(doc).map(lambda d: _glb_with_json(seed, d))),
        st.tuples(st.just("garment.gltf"), json_documents(doc)),  # its buffer is not next to it
    ))
    check_reader(scratch, name, content, _import(garment_body()))


def crate_mutations():
    """Damaged crate (``.usdc``) files: a broken table of contents, and byte flips anywhere (a
    flipped count of a compressed array once made OpenUSD spend tens of seconds and gigabytes
    before failing; the readers now read crate stages in a limited child process first)."""
    seed = usdc_seed()
    (toc,) = struct.unpack_from("<q", seed, 16)
    damaged_toc = st.one_of(
        st.integers(0, len(seed) - 1).map(lambda n: seed[:n]),
        st.integers(-2**63, 2**63 - 1).map(lambda v: seed[:16] + struct.pack("<q", v) + seed[24:]),
        st.tuples(st.integers(toc, len(seed) - 1), st.integers(0, 255)).map(lambda e: bytes(_apply_flips(seed, [e]))),
        _splices(seed),
    )
    return st.one_of(damaged_toc, byte_mutations(seed))


@FUZZ
@given(data=st.data())
def test_usd_garments_of_any_content_import_or_raise_fiton_errors(scratch, data):
    text = (GARMENT_DATA / "tube_shirt_zup_cm.usda").read_text()
    name, content = data.draw(st.one_of(
        st.tuples(st.just("garment.usda"), token_mutations(text)),
        st.tuples(st.just("garment.usda"), token_mutations(text)),
        st.tuples(st.just("garment.usda"), byte_mutations(text.encode())),
        st.tuples(st.sampled_from(["garment.usdc", "garment.usd", "garment.usdz"]), crate_mutations()),
    ))
    check_reader(scratch, name, content, _import(garment_body()))


# ---------------------------------------------------------------- model files


def _model_payloads() -> dict[str, dict]:
    smpl = synthetic_layout(SMPL_PARENTS, 8, 10, seed=11, posedirs=False)
    flame = synthetic_layout(FLAME_PARENTS, 8, 20, seed=12)
    return {"smpl": smpl, "flame": flame}


class _Allocates:
    """Pickles as ``numpy.ndarray(shape)``: a huge array asked for with no data behind it."""

    def __init__(self, shape):
        self.shape = shape

    def __reduce__(self):
        return (np.ndarray, (self.shape,))


def _as_array(value) -> np.ndarray:
    if sp.issparse(value):
        try:  # a damaged one (see "sparse" below) must not reach toarray: scipy would crash
            value.check_format(full_check=True)
        except ValueError:
            return np.zeros(3)
        return value.toarray() if abs(value.shape[0] * value.shape[1]) < 10**6 else np.zeros(3)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # complex → real
            return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return np.zeros(3)


def _mutate_payload(draw, payload: dict) -> dict:
    out = dict(payload)
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(sorted(out) + ["posedirs", "extra"]))
        how = draw(st.sampled_from(["drop", "nan", "shape", "dtype", "scalar", "string", "huge", "sparse", "values"]))
        arr = _as_array(out.get(key))
        if how == "drop":
            out.pop(key, None)
        elif how == "nan" and arr.size:
            arr = arr.copy()
            arr.flat[draw(st.integers(0, arr.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e308]))
            out[key] = arr
        elif how == "shape":
            shape = tuple(draw(st.lists(st.integers(0, 30), max_size=4)))
            out[key] = np.zeros(shape)
        elif how == "dtype":
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out[key] = arr.astype(draw(st.sampled_from([np.int8, np.uint64, np.float16, np.bool_,
                                                            np.complex64])))
        elif how == "scalar":
            out[key] = draw(st.sampled_from([0, -1, 1.5, None, True]))
        elif how == "string":
            out[key] = np.array(["a", "b"]) if draw(st.booleans()) else "v_template"
        elif how == "huge":
            out[key] = ("huge", draw(st.sampled_from([(10**6, 10**6), (2**31, 3), (50_000, 50_000), (10**12,)])))
        elif how == "sparse":  # a damaged sparse matrix: its shape says more than its arrays hold
            damaged = sp.csc_matrix(np.eye(3))
            damaged._shape = draw(st.sampled_from([(10**6, 10**6), (2**31 - 1, 3), (3, 40_000), (-1, 3)]))
            out[key] = damaged
        elif how == "values" and arr.size:
            arr = arr.copy()
            arr.flat[draw(st.integers(0, arr.size - 1))] = draw(st.sampled_from([-5, 10**9, -1, 2**32, 0.5, 23]))
            out[key] = arr
    return out


def _npz_bytes(payload: dict, compressed: bool) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED) as zf:
        for key, value in payload.items():
            if isinstance(value, tuple) and value and value[0] == "huge":
                # an .npy header that declares a huge array over a few bytes of data
                header = io.BytesIO()
                np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                              "shape": value[1]})
                zf.writestr(f"{key}.npy", header.getvalue() + b"\x00" * 64)
                continue
            arr = _as_array(value) if sp.issparse(value) else np.asanyarray(value)
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=True)
            zf.writestr(f"{key}.npy", member.getvalue())
    return buf.getvalue()


def _pickle_bytes(payload: dict, protocol: int) -> bytes:
    obj = {k: (_Allocates(v[1]) if isinstance(v, tuple) and v and v[0] == "huge" else v) for k, v in payload.items()}
    return pickle.dumps(obj, protocol=protocol)


@st.composite
def model_files(draw, seeds: dict[str, bytes], payloads: dict[str, dict], suffix: str):
    kind = draw(st.sampled_from(["bytes", "payload", "payload", "other"]))
    if kind == "bytes":
        return draw(byte_mutations(seeds[draw(st.sampled_from(sorted(seeds)))]))
    if kind == "other":  # a wrong-format file under a model's name
        return draw(st.sampled_from([seeds["npz"] if suffix == ".pkl" else seeds["pkl"], b"", b"\x80\x04K\x01.",
                                     pickle.dumps([1, 2, 3]), b"PK\x05\x06" + b"\x00" * 18, b"\x93NUMPY\x01\x00",
                                     json.dumps({"v_template": [[0, 0, 0]]}).encode(), pickle.dumps(np.zeros(3)),
                                     pickle.dumps({"v_template": [[[[[[[[[[1]]]]]]]]]]}), b"(" * 10000 + b"."]))
    payload = _mutate_payload(draw, payloads[draw(st.sampled_from(sorted(payloads)))])
    if suffix == ".npz":
        return _npz_bytes(payload, draw(st.booleans()))
    return _pickle_bytes(payload, draw(st.sampled_from([0, 2, 4, 5])))


@functools.cache
def model_seeds():
    folder = Path(tempfile.mkdtemp(prefix="fiton-fuzz-seeds-"))
    payloads = _model_payloads()
    pkl = write_official_pickle(folder / "SMPL.pkl", payloads["smpl"]).read_bytes()
    flame_pkl = write_official_pickle(folder / "FLAME.pkl", payloads["flame"]).read_bytes()
    npz = {k: (v.toarray() if sp.issparse(v) else v) for k, v in payloads["smpl"].items()}
    np.savez_compressed(folder / "SMPL.npz", **npz)
    from fiton_usd import models

    for name in ("SMPL.pkl", "FLAME.pkl", "SMPL.npz"):
        models.load(folder / name)  # the seeds are valid models
    npz_bytes = (folder / "SMPL.npz").read_bytes()
    shutil.rmtree(folder)
    return {"pkl": pkl, "flame": flame_pkl, "npz": npz_bytes}, payloads


@pytest.mark.parametrize("suffix, name", [(".pkl", "SMPL_NEUTRAL.pkl"), (".npz", "SMPLX_NEUTRAL.npz")],
                         ids=["pickle", "npz"])
@FUZZ
@given(data=st.data())
def test_model_files_of_any_content_load_or_raise_fiton_errors(scratch, data, suffix, name):
    from fiton_usd import models

    seeds, payloads = model_seeds()
    content = data.draw(model_files(seeds, payloads, suffix))
    check_reader(scratch, name, content, models.load)


# ---------------------------------------------------------------- stage paths


@functools.cache
def stage_seeds() -> dict[str, bytes]:
    from pxr import UsdUtils

    folder = Path(tempfile.mkdtemp(prefix="fiton-fuzz-seeds-"))
    usda = (GARMENT_DATA / "tube_shirt_zup_cm.usda").read_bytes()
    (folder / "tube.usdc").write_bytes(usdc_seed())
    assert UsdUtils.CreateNewUsdzPackage(str(folder / "tube.usdc"), str(folder / "tube.usdz"))
    seeds = {"stage.usda": usda, "stage.usdc": usdc_seed(), "stage.usdz": (folder / "tube.usdz").read_bytes()}
    shutil.rmtree(folder)
    return seeds


@FUZZ
@given(data=st.data())
def test_stage_files_of_any_content_open_or_raise_fiton_errors(scratch, data):
    from fiton_usd.usd.validate import open_stage

    seeds = stage_seeds()
    name = data.draw(st.sampled_from(sorted(seeds) + ["stage.usd"]))
    seed = seeds.get(name, seeds["stage.usdc"])
    choices = [crate_mutations() if name in ("stage.usdc", "stage.usd") else byte_mutations(seed)]
    if name == "stage.usda":
        choices.append(token_mutations(seed.decode()))
        choices.append(st.just(b"#usda 1.0\n(\n    subLayers = [@/etc/passwd@, @missing.usda@]\n)\n"))
    content = data.draw(st.one_of(choices))
    check_reader(scratch, name, content, open_stage)


def test_the_guard_sees_a_reader_that_writes(scratch):
    """The write watch is not vacuous: a 'reader' that writes a file is caught."""
    def writes(path):
        (path.parent.parent / "stray.txt").write_text("x")

    with pytest.raises(AssertionError, match="wrote files"):
        check_reader(scratch, "x.bin", b"", writes)
    (scratch / "stray.txt").unlink()


def test_the_guard_lets_only_fiton_errors_through(scratch):
    with pytest.raises(ValueError):
        check_reader(scratch, "x.bin", b"", lambda path: int("x"))
    assert math.isfinite(DEADLINE_MS)
