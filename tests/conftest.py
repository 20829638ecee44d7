"""Shared fixtures: the embedded models and small synthetic files in the official layouts."""

from __future__ import annotations

import copyreg
import pickle
import sys
import types

import numpy as np
import pytest
import scipy.sparse as sp

from fiton_usd import models

SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
FLAME_PARENTS = [-1, 0, 1, 1, 1]


def smplx_parents() -> list[int]:
    parents = SMPL_PARENTS[:22] + [15, 15, 15]
    for wrist in (20, 21):
        for _finger in range(5):
            start = len(parents)
            parents += [wrist, start, start + 1]
    return parents


@pytest.fixture(scope="session")
def open_body():
    return models.load("open-body")


@pytest.fixture(scope="session")
def open_head():
    return models.load("open-head")


class _FakeChumpyModule(types.ModuleType):
    pass


def _install_fake_chumpy():
    """A stand-in ``chumpy.ch.Ch`` so fixtures can write pickles that reference it."""
    chumpy = _FakeChumpyModule("chumpy")
    ch = _FakeChumpyModule("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = x

        def __reduce__(self):
            # Python 2 SMPL pickles build Ch through copy_reg._reconstructor.
            return (copyreg._reconstructor, (Ch, object, None), {"x": self.x})

    Ch.__module__ = "chumpy.ch"
    Ch.__qualname__ = "Ch"
    ch.Ch = Ch
    chumpy.ch = ch
    return chumpy, ch


def write_official_pickle(path, payload: dict, chumpy_keys=("shapedirs", "v_template")):
    """Pickle ``payload`` as an official file does: some arrays as chumpy ``Ch`` objects."""
    chumpy, ch = _install_fake_chumpy()
    saved = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = chumpy, ch
    try:
        obj = {k: (ch.Ch(v) if k in chumpy_keys else v) for k, v in payload.items()}
        path.write_bytes(pickle.dumps(obj, protocol=2))
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    return path


def synthetic_layout(parents: list[int], num_vertices: int, num_shape: int, seed: int,
                     posedirs: bool = True) -> dict:
    """A random but well-formed model in the official key layout."""
    rng = np.random.default_rng(seed)
    nj = len(parents)
    template = rng.uniform(-0.5, 0.5, (num_vertices, 3))
    regressor = rng.uniform(0, 1, (nj, num_vertices)) * (rng.uniform(0, 1, (nj, num_vertices)) < 0.2)
    regressor[:, 0] += 1e-3
    regressor /= regressor.sum(axis=1, keepdims=True)
    weights = rng.uniform(0, 1, (num_vertices, nj)) ** 4
    weights /= weights.sum(axis=1, keepdims=True)
    kintree = np.array([[4294967295] + parents[1:], list(range(nj))], dtype=np.int64)
    faces = np.array([rng.choice(num_vertices, 3, replace=False) for _ in range(2 * num_vertices)])
    out = {
        "v_template": template,
        "shapedirs": rng.normal(0, 0.01, (num_vertices, 3, num_shape)),
        "J_regressor": sp.csc_matrix(regressor),
        "weights": weights,
        "kintree_table": kintree,
        "f": faces.astype(np.uint32),
    }
    if posedirs:
        out["posedirs"] = rng.normal(0, 0.01, (num_vertices, 3, 9 * (nj - 1)))
    return out


@pytest.fixture
def smpl_file(tmp_path):
    payload = synthetic_layout(SMPL_PARENTS, 60, 10, seed=1)
    return write_official_pickle(tmp_path / "SMPL_NEUTRAL.pkl", payload), payload


@pytest.fixture
def flame_file(tmp_path):
    payload = synthetic_layout(FLAME_PARENTS, 50, 400, seed=2)
    return write_official_pickle(tmp_path / "generic_model.pkl", payload), payload


@pytest.fixture
def smplx_file(tmp_path):
    payload = synthetic_layout(smplx_parents(), 80, 20, seed=3)
    payload["J_regressor"] = payload["J_regressor"].toarray()
    path = tmp_path / "SMPLX_NEUTRAL.npz"
    np.savez(path, **payload)
    return path, payload


# ---------------------------------------------------------------- official layouts made from the open models
_SMPL_FROM_OPEN = (
    "pelvis", "thigh_l", "thigh_r", "spine_01", "calf_l", "calf_r", "spine_02", "foot_l", "foot_r",
    "spine_03", "ball_l", "ball_r", "neck_01", "clavicle_l", "clavicle_r", "head", "upperarm_l",
    "upperarm_r", "lowerarm_l", "lowerarm_r", "hand_l", "hand_r", "middle_01_l", "middle_01_r",
)
_FLAME_FROM_OPEN = ("neck", "head", "jaw", "eye_l", "eye_r")  # global, neck, jaw, left_eye, right_eye


def _surface_regressor(points, joints, k=30):
    """A joint regressor over mesh vertices only: each joint the mean of its k nearest vertices."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(points).query(joints, k=k)
    reg = np.zeros((len(joints), len(points)))
    for j, rows in enumerate(idx):
        reg[j, rows] = 1.0 / k
    return reg


def _fold_weights(weights, names, parents, kept):
    """Each joint's weights go to its nearest ancestor-or-self among ``kept``."""
    out = np.zeros((weights.shape[0], len(kept)))
    for j in range(len(names)):
        a = j
        while names[a] not in kept and parents[a] >= 0:
            a = parents[a]
        out[:, kept.index(names[a]) if names[a] in kept else 0] += weights[:, j]
    return out


@pytest.fixture(scope="session")
def smpl_layout_body(open_body, tmp_path_factory):
    """The open body written as an SMPL-layout .npz (24 joints, no UVs, no neck loop)."""
    names = list(open_body.joint_names)
    verts = open_body.template.astype(np.float64)
    joints = open_body.joint_template[[names.index(n) for n in _SMPL_FROM_OPEN]]
    payload = {
        "v_template": verts,
        "shapedirs": open_body.data.shapedirs[: open_body.num_vertices, :, :10].astype(np.float64),
        "posedirs": np.zeros((len(verts), 3, 207)),
        "J_regressor": _surface_regressor(verts, joints),
        "weights": _fold_weights(open_body.skin_weights, names, open_body.parents, list(_SMPL_FROM_OPEN)),
        "kintree_table": np.array([[4294967295] + SMPL_PARENTS[1:], list(range(24))], dtype=np.int64),
        "f": open_body.faces.astype(np.uint32),
    }
    path = tmp_path_factory.mktemp("official") / "SMPL_FROM_OPEN.npz"
    np.savez(path, **payload)
    return path


@pytest.fixture(scope="session")
def flame_layout_head(open_head, tmp_path_factory):
    """The open head written as a FLAME-layout pickle (5 joints, 300 + 100 components, no UVs)."""
    nh = open_head.num_vertices
    verts = open_head.template[:nh].astype(np.float64)
    shapedirs = np.zeros((nh, 3, 400))
    shapedirs[:, :, : open_head.num_identity] = open_head.data.shapedirs[:nh]
    shapedirs[:, :, 300: 300 + open_head.num_expression] = open_head.data.expression_dirs[:nh]
    payload = {
        "v_template": verts,
        "shapedirs": shapedirs,
        "posedirs": np.zeros((nh, 3, 36)),
        "J_regressor": _surface_regressor(verts, open_head.joint_template, k=20),
        "weights": open_head.skin_weights.astype(np.float64),
        "kintree_table": np.array([[4294967295] + FLAME_PARENTS[1:], list(range(5))], dtype=np.int64),
        "f": open_head.faces.astype(np.uint32),
    }
    path = tmp_path_factory.mktemp("official") / "FLAME_FROM_OPEN.pkl"
    return write_official_pickle(path, payload)
