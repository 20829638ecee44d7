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
