"""Loading model files: the embedded open models and official SMPL-family / FLAME files.

Official files come as Python pickles (``.pkl``, chumpy inside: read through
:mod:`._pickle`'s restricted unpickler) or ``.npz`` (read with
``allow_pickle=False``). The family is detected from the keys and the joint
count: 24 joints SMPL, 52 SMPL-H, 55 SMPL-X, 5 FLAME.
"""

from __future__ import annotations

import logging
import zipfile
import zlib
from importlib import resources
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import ModelError, ModelFormatError
from ._joint_names import FLAME_JOINTS, SMPL_JOINTS, SMPLH_JOINTS, SMPLX_JOINTS
from ._model import BodyModel, HeadModel, ModelData
from ._pickle import EXPECTED_MODEL_FILES, MAX_ARRAY_BYTES, safe_load_pickle

#: No real number of a body or head model (metres, blend-shape offsets, regressor and skinning
#: weights) comes near this; larger ones overflow float32 to infinity.
MAX_MODEL_VALUE = 1e6

log = logging.getLogger(__name__)

__all__ = ["load_open_body", "load_open_head", "load_official", "model_file", "OFFICIAL_KEYS"]

OPEN_LICENCE = "CC0-1.0 (MakeHuman/MPFB2 assets, via the anny 0.6.2 wheel, Apache-2.0)"
OFFICIAL_KEYS = ("v_template", "shapedirs", "J_regressor", "weights", "kintree_table", "f")
_FAMILY_BY_JOINTS = {24: "smpl", 52: "smplh", 55: "smplx", 5: "flame"}
_JOINT_NAMES = {"smpl": SMPL_JOINTS, "smplh": SMPLH_JOINTS, "smplx": SMPLX_JOINTS, "flame": FLAME_JOINTS}
#: Largest total of uncompressed arrays read from an official ``.npz``, bytes: SMPL-X's
#: (every array float64) is about 0.4 GB; more is a damaged file or a decompression bomb.
MAX_NPZ_BYTES = 2**32
#: Leading bytes of a zip archive (an ``.npz``) and of a pickle of protocol 2 or newer.
_ZIP_MAGIC, _PICKLE_MAGIC = b"PK\x03\x04", b"\x80"
#: Expression components stacked after the shape ones in official shapedirs.
_EXPRESSION_SPLIT = {("smplx", 400): 300, ("smplx", 20): 10, ("flame", 400): 300, ("flame", 200): 100}


def model_file(name: str) -> Path:
    """Path of an embedded model file (``fiton_usd/data/models/NAME``)."""
    return Path(str(resources.files("fiton_usd") / "data" / "models" / name))


def _open_npz(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError as exc:
        raise ModelError(
            f"embedded model file {path} is missing; reinstall fiton-usd or run "
            "`python tools/derive_open_models.py`"
        ) from exc


def _csr(dense: np.ndarray) -> sp.csr_matrix:
    return sp.csr_matrix(dense.astype(np.float64))


def _skin_matrix(indices: np.ndarray, weights: np.ndarray, num_joints: int) -> sp.csr_matrix:
    rows = np.repeat(np.arange(len(indices)), indices.shape[1])
    m = sp.csr_matrix((weights.ravel().astype(np.float64), (rows, indices.ravel())),
                      shape=(len(indices), num_joints))
    m.eliminate_zeros()
    return m


def _open_model_data(z: dict, name: str, *, num_vertices: int, shapedirs: np.ndarray,
                     skin: sp.csr_matrix, **fields) -> ModelData:
    """The fields the open body and head files share (same derivation, same keys)."""
    a, b = (int(x) for x in z["eye_point_range"])
    return ModelData(
        name=name,
        family=name,
        licence=OPEN_LICENCE,
        source=f"embedded: fiton_usd/data/models/{name}.npz",
        template=z["template"],
        num_vertices=num_vertices,
        faces=z["quads"],
        shapedirs=shapedirs,
        joint_names=tuple(str(n) for n in z["joint_names"]),
        parents=z["parents"].astype(np.int32),
        joint_regressor=_csr(z["joint_regressor"]),
        skin_weights=skin,
        uv=z["uv"],
        face_uv_indices=z["quad_uv_indices"],
        eye_range=(a, b),
        eye_faces=z["eye_faces"],
        eye_face_uv_indices=z["eye_face_uv_indices"],
        mirror=z["mirror"],
        neck_loop=z["neck_loop"],
        **fields,
    )


def load_open_body() -> BodyModel:
    """The embedded open body (13,380 vertices, 53 joints, 32 shape components)."""
    z = _open_npz(model_file("open-body.npz"))
    a, b = (int(x) for x in z["eye_point_range"])
    joint_names = [str(n) for n in z["joint_names"]]
    skin = _skin_matrix(z["skin_joint_indices"], z["skin_joint_weights"], len(joint_names))
    # eyes follow the head joint rigidly
    head = joint_names.index(str(z["eye_joint"]))
    eye_rows = sp.csr_matrix((np.ones(b - a), (np.arange(b - a), np.full(b - a, head))),
                             shape=(b - a, len(joint_names)))
    data = _open_model_data(
        z, "open-body",
        num_vertices=int(z["num_body_vertices"]),
        shapedirs=z["shapedirs"],
        skin=sp.vstack([skin, eye_rows]).tocsr(),
        extras={
            "phenotype_targets": [str(t) for t in z["phenotype_targets"]],
            "phenotype_projection": z["phenotype_projection"],
            "phenotype_projection_offset": z["phenotype_projection_offset"],
            "shape_std_m": z["shape_std_m"],
            "shape_explained_variance": z["shape_explained_variance"],
            "tail_regressor": _csr(z["tail_regressor"]),
            "source_vertex_ids": z["source_vertex_ids"],
            "mpfb2_default_joints": z["mpfb2_default_joints"],
        },
    )
    return BodyModel(data, phenotype_loader=lambda: _open_npz(model_file("open-body-phenotype.npz")))


def load_open_head() -> HeadModel:
    """The embedded open head (head and neck of the open body, 48 identity, 52 ARKit units)."""
    z = _open_npz(model_file("open-head.npz"))
    data = _open_model_data(
        z, "open-head",
        num_vertices=int(z["num_head_vertices"]),
        shapedirs=z["identity_dirs"],
        skin=_skin_matrix(z["skin_joint_indices"], z["skin_joint_weights"], len(z["joint_names"])),
        expression_dirs=z["expression_dirs"],
        expression_names=tuple(str(n) for n in z["expression_names"]),
        extras={
            "body_vertex_ids": z["body_vertex_ids"],
            "identity_std_m": z["identity_std_m"],
            "identity_explained_variance": z["identity_explained_variance"],
            "source_vertex_ids": z["source_vertex_ids"],
        },
    )
    return HeadModel(data)


# ---------------------------------------------------------------------- official files
def _read_npz(path: Path) -> dict:
    """The arrays of an ``.npz``, each ``.npy`` header checked against what its member holds before reading."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = [m for m in archive.infolist() if not m.is_dir()]
            total = sum(m.file_size for m in members)
            if total > MAX_NPZ_BYTES:
                raise ModelFormatError(f"{path}: the archive unpacks to {total / 2**30:.3g} GB, more than any model "
                                       f"({MAX_NPZ_BYTES // 2**30} GB); the file is damaged or not a model: "
                                       f"use {EXPECTED_MODEL_FILES}")
            for m in members:
                _check_npy_header(archive, m, path)
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, ValueError, OSError, EOFError, KeyError,
            NotImplementedError, MemoryError) as exc:
        raise ModelFormatError(f"{path}: not a readable .npz archive ({type(exc).__name__}: {exc}); "
                               f"expected {EXPECTED_MODEL_FILES}: download it again") from exc


def _check_npy_header(archive: zipfile.ZipFile, member: zipfile.ZipInfo, path: Path) -> None:
    """Refuse a member whose ``.npy`` header declares more data than the member holds (no allocation)."""
    if not member.filename.endswith(".npy"):
        return
    with archive.open(member) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:  # version 3 (UTF-8 field names): numpy checks it as it reads
            return
        declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if declared > min(member.file_size, MAX_ARRAY_BYTES):
            raise ModelFormatError(f"{path}: {member.filename} declares a {dtype} array of shape {shape} "
                                   f"({declared} bytes) but holds {member.file_size} bytes; the file is truncated "
                                   f"or damaged: download it again")


def _read_official(path: Path) -> dict:
    suffix = path.suffix.lower()
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise ModelError(f"cannot read model file {str(path)!r}: {exc.strerror or exc}") from exc
    if suffix == ".pkl":
        if head == _ZIP_MAGIC:
            raise ModelFormatError(f"{path}: is a zip archive (an .npz model?), not a pickle; rename it to .npz")
        obj = safe_load_pickle(path)
        if not isinstance(obj, dict):
            raise ModelFormatError(f"{path}: the pickle holds a {type(obj).__name__}, not a model dict; "
                                   f"expected {EXPECTED_MODEL_FILES}")
        return obj
    if suffix == ".npz":
        if head != _ZIP_MAGIC:
            hint = "rename it to .pkl" if head.startswith(_PICKLE_MAGIC) else \
                f"expected {EXPECTED_MODEL_FILES}: check the path, or download the file again"
            raise ModelFormatError(f"{path}: not an .npz archive (a zip of .npy arrays); {hint}")
        return _read_npz(path)
    raise ModelError(f"{path}: unknown model file type {suffix!r}; expected {EXPECTED_MODEL_FILES}")


def _array(d: dict, key: str, path: Path, ndim: int) -> np.ndarray:
    value = d[key]
    if sp.issparse(value):
        rows, cols = value.shape
        if rows * cols * 8 > MAX_ARRAY_BYTES:
            raise ModelFormatError(f"{path}: key {key!r} is a {rows}x{cols} sparse matrix, too large for any model; "
                                   "the file is damaged: download it again")
        value = value.toarray()
    try:
        if np.iscomplexobj(value):
            raise TypeError("complex numbers")
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ModelFormatError(f"{path}: key {key!r} is not numeric ({type(value).__name__})") from exc
    if arr.ndim != ndim:
        raise ModelFormatError(f"{path}: key {key!r} must have {ndim} axes, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ModelFormatError(f"{path}: key {key!r} holds NaN or infinite values; the file is damaged: "
                               "download it again")
    floats = getattr(value, "dtype", np.dtype(float)).kind not in "iub"  # parents use uint32's max as "none"
    if floats and arr.size and np.abs(arr).max() > MAX_MODEL_VALUE:
        raise ModelFormatError(f"{path}: key {key!r} holds values up to {np.abs(arr).max():.3g}, beyond any "
                               f"model's (|value| <= {MAX_MODEL_VALUE:g}); the file is damaged: download it again")
    return arr


def load_official(path: str | Path) -> BodyModel | HeadModel:
    """Load an official SMPL / SMPL-H / SMPL-X (``.pkl``/``.npz``) or FLAME (``.pkl``) file.

    Raises:
        ModelError: the file does not exist or has an unknown type.
        ModelFormatError: keys are missing (the message names them) or arrays
            have the wrong shapes.
        UnsafePickleError: the pickle names a global outside the allow-list.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file {str(path)!r} does not exist")
    d = _read_official(path)
    missing = [k for k in OFFICIAL_KEYS if k not in d]
    if missing:
        raise ModelFormatError(
            f"{path}: not an SMPL-family or FLAME model: missing keys {missing} "
            f"(a model file has {list(OFFICIAL_KEYS)})"
        )
    template = _array(d, "v_template", path, 2)
    nv = template.shape[0]
    if template.shape[1] != 3:
        raise ModelFormatError(f"{path}: v_template must have shape (V, 3), got {template.shape}")
    regressor = _array(d, "J_regressor", path, 2)
    nj = regressor.shape[0]
    family = _FAMILY_BY_JOINTS.get(nj)
    if family is None:
        raise ModelFormatError(
            f"{path}: J_regressor has {nj} joints; known layouts: "
            + ", ".join(f"{n} ({f})" for n, f in _FAMILY_BY_JOINTS.items())
        )
    checks = {
        "J_regressor": (regressor, (nj, nv)),
        "weights": (_array(d, "weights", path, 2), (nv, nj)),
        "kintree_table": (_array(d, "kintree_table", path, 2), (2, nj)),
        "f": (_array(d, "f", path, 2), (None, 3)),
    }
    shapedirs = _array(d, "shapedirs", path, 3)
    checks["shapedirs"] = (shapedirs, (nv, 3, None))
    posedirs = None
    if "posedirs" in d:
        posedirs = _array(d, "posedirs", path, 3)
        checks["posedirs"] = (posedirs, (nv, 3, 9 * (nj - 1)))
    for key, (arr, want) in checks.items():
        if any(w is not None and w != g for w, g in zip(want, arr.shape, strict=True)):
            shown = tuple("N" if w is None else w for w in want)
            raise ModelFormatError(f"{path}: {key} must have shape {shown}, got {arr.shape}")
    weights = checks["weights"][0]
    parents = checks["kintree_table"][0][0].copy()
    parents[0] = -1
    parents = np.where(parents > nj, -1, parents)  # a root is written as -1 or 2**32 - 1
    if np.any(parents[1:] >= np.arange(1, nj)):
        raise ModelFormatError(f"{path}: kintree_table lists a parent after its child")
    if np.any(parents < -1) or np.any(parents != np.round(parents)):
        raise ModelFormatError(f"{path}: kintree_table holds parents that are not joint indices "
                               f"({parents.tolist()}); the file is damaged: download it again")
    parents = parents.astype(np.int32)
    split = _EXPRESSION_SPLIT.get((family, shapedirs.shape[2]))
    expression_dirs = None
    if split is not None:
        shapedirs, expression_dirs = shapedirs[:, :, :split], shapedirs[:, :, split:]
    rowsum = weights.sum(axis=1, keepdims=True)
    skin = sp.csr_matrix(weights / np.where(rowsum > 0, rowsum, 1.0))
    faces = checks["f"][0]
    if faces.size and (faces.min() < 0 or faces.max() >= nv or np.any(faces != np.round(faces))):
        raise ModelFormatError(f"{path}: f indexes vertices outside 0..{nv - 1}")
    faces = faces.astype(np.int32)
    data = ModelData(
        name=path.stem,
        family=family,
        licence="as licensed by the model's owner (SMPL/FLAME: non-commercial)",
        source=str(path),
        template=template,
        num_vertices=nv,
        faces=faces,
        shapedirs=shapedirs,
        expression_dirs=expression_dirs,
        joint_names=_JOINT_NAMES[family],
        parents=parents,
        joint_regressor=sp.csr_matrix(regressor),
        skin_weights=skin,
        posedirs=None if posedirs is None else posedirs.reshape(nv * 3, -1).T.copy(),
    )
    log.info("loaded %s model from %s", family, path)
    return HeadModel(data) if family == "flame" else BodyModel(data)
