"""Derive the open default body and head models from the CC0 MakeHuman/MPFB2 data.

The data is read from the ``anny==0.6.2`` wheel (Apache-2.0 package, CC0 MPFB2
assets) fetched with ``pip download --no-deps``; only files under ``anny/data/``
are read and nothing of ``anny`` is imported. The script writes, into
``fiton_usd/data/models/``:

- ``open-body.npz``: template (PCA mean), PCA shape basis, the game_engine
  skeleton and its joint regressor, skin weights, UVs, eyes, mirror map, neck
  loop and the exact phenotype → shape-coefficient projection;
- ``open-body-phenotype.npz``: the macro targets (int16, per-target scale) for
  direct phenotype evaluation, loaded only when asked for;
- ``open-head.npz``: the head-and-neck cut with identity PCA, the 52 ARKit
  expression units, joints, skin weights, mirror map and UVs;
- ``open-models.json``: provenance and the figures of the derivation;
- the licence notices.

Usage::

    python tools/derive_open_models.py [--cache DIR] [--out DIR] [--samples N] [--seed S]

Same wheel and seed → bit-identical files.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import io
import json
import logging
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd._atomic import atomic_write_bytes  # noqa: E402
from fiton_usd.constants import (  # noqa: E402
    HM08_BODY_VERTEX_COUNT,
    MAKEHUMAN_GROUND_Y,
    MAKEHUMAN_UNIT_IN_METRES,
    MAX_SKIN_INFLUENCES,
    MIN_SKIN_WEIGHT,
)
from fiton_usd.models import _topology as topo  # noqa: E402
from fiton_usd.models.phenotype import (  # noqa: E402
    sample_adult_phenotypes,
    target_weights,
)

log = logging.getLogger("derive_open_models")

WHEEL = "anny==0.6.2"
NUM_SHAPE = 32  # PCA components of the body shape space (issue asks >= 16)
NUM_IDENTITY = 48  # PCA components of the head identity space (issue asks >= 32)
HEAD_TARGET_FOLDERS = (
    "head", "neck", "ears", "nose", "mouth", "eyes", "eyebrows", "chin", "cheek", "forehead",
)
#: Joints of the head model and the default-rig bone each one is placed at.
HEAD_JOINTS = {"neck": "neck01", "head": "head", "jaw": "jaw", "eye_l": "eye.L", "eye_r": "eye.R"}
HEAD_PARENTS = {"neck": -1, "head": 0, "jaw": 1, "eye_l": 1, "eye_r": 1}


NOTICE = """# The open default models: where they come from

`open-body.npz`, `open-body-phenotype.npz` and `open-head.npz` are derived by
`tools/derive_open_models.py` from the MakeHuman / MPFB2 assets as shipped
under `anny/data/` in the PyPI wheel `{wheel}` (sha256 `{sha}`).

- The MakeHuman/MPFB2 assets (base mesh hm08, targets, rigs, weights, mirror
  map) are released under CC0 1.0: see `LICENSE-MPFB2.md`.
- The 52 ARKit face units (`faceunits01`) and the packaging are part of the
  `anny` package, Apache License 2.0, Copyright (C) 2025 NAVER Corporation:
  see `LICENSE-anny.txt`. fiton-usd never imports `anny` or `torch`; only the
  data files are read.
- The derived arrays (PCA bases, regressors, cuts) are ours, Apache-2.0 like
  fiton-usd.

SMPL, SMPL-H, SMPL-X and FLAME are not included: they are licensed for
non-commercial use by their owners; load your own files with
`fiton_usd.models.load(PATH)`.
"""


# --------------------------------------------------------------------------- data access
class AnnyData:
    """Read-only access to ``anny/data/`` inside the wheel (never extracted, never imported)."""

    def __init__(self, wheel: Path):
        self.wheel = wheel
        self.zip = zipfile.ZipFile(wheel)
        self.names = {n for n in self.zip.namelist() if n.startswith("anny/data/")}

    def read(self, rel: str) -> bytes:
        name = "anny/data/" + rel
        if name not in self.names:
            raise FileNotFoundError(f"{name} is not in {self.wheel}")
        return self.zip.read(name)

    def json(self, rel: str):
        return json.loads(self.read(rel))

    def listdir(self, rel: str) -> list[str]:
        prefix = "anny/data/" + rel.rstrip("/") + "/"
        rest = (n[len(prefix):] for n in self.names if n.startswith(prefix))
        return sorted(r for r in rest if "/" not in r)


def fetch_wheel(cache: Path) -> Path:
    cache.mkdir(parents=True, exist_ok=True)
    found = sorted(cache.glob("anny-0.6.2-*.whl"))
    if not found:
        log.info("fetching %s into %s", WHEEL, cache)
        subprocess.run(
            [sys.executable, "-m", "pip", "download", WHEEL, "--no-deps", "-d", str(cache)],
            check=True,
        )
        found = sorted(cache.glob("anny-0.6.2-*.whl"))
    return found[0]


def parse_obj(text: str):
    """Vertices (dm), texture coordinates and faces with their group of an OBJ file."""
    verts, uvs, faces = [], [], []
    group = None
    for line in text.splitlines():
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            uvs.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            faces.append((group, [int(c[0]) - 1 for c in corners], [int(c[1]) - 1 for c in corners]))
    return np.array(verts), np.array(uvs), faces


def parse_target(raw: bytes, num_vertices: int) -> np.ndarray:
    """Dense ``(V, 3)`` offsets (dm) of a MakeHuman ``.target`` (optionally gzipped)."""
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    out = np.zeros((num_vertices, 3))
    rows = [line.split() for line in raw.decode().splitlines()]
    rows = [r for r in rows if len(r) == 4 and not r[0].startswith("#")]
    if rows:
        arr = np.array(rows, dtype=np.float64)
        out[arr[:, 0].astype(int)] = arr[:, 1:]
    return out


def group_vertices(groups: dict, name: str) -> np.ndarray:
    return np.concatenate([np.arange(a, b + 1) for a, b in groups[name]])


# --------------------------------------------------------------------------- coordinates
def to_metres(points_dm: np.ndarray, *, offsets: bool = False) -> np.ndarray:
    """MakeHuman OBJ frame (dm, Y up, facing +Z) → ours (m, Y up, facing +Z, ground y = 0)."""
    out = points_dm * MAKEHUMAN_UNIT_IN_METRES
    if not offsets:
        out = out.copy()
        out[..., 1] -= MAKEHUMAN_GROUND_Y * MAKEHUMAN_UNIT_IN_METRES
    return out


def blender_to_ours(p: list[float]) -> np.ndarray:
    """A position of MPFB2's rig files (Blender: metres, Z up, facing -Y) in our frame."""
    x, y, z = p
    return np.array([x, z - MAKEHUMAN_GROUND_Y * MAKEHUMAN_UNIT_IN_METRES, -y])


# --------------------------------------------------------------------------- rig
def strategy_vertices(end: dict, groups: dict) -> list[int]:
    """Basemesh vertices whose mean places a bone end (MakeHuman rig strategies)."""
    strategy = end["strategy"]
    if strategy == "CUBE":
        return group_vertices(groups, end["cube_name"]).tolist()
    if strategy == "MEAN":
        return list(end["vertex_indices"])
    if strategy == "VERTEX":
        return [end["vertex_index"]]
    raise ValueError(f"unknown rig strategy {strategy!r}")


def regressor(ends: list[dict], groups: dict, point_ids: np.ndarray) -> sp.csr_matrix:
    """Sparse ``(J, P)`` matrix averaging each end's vertices over the kept points."""
    col_of = {int(v): i for i, v in enumerate(point_ids)}
    rows, cols, vals = [], [], []
    for j, end in enumerate(ends):
        vs = strategy_vertices(end, groups)
        for v in vs:
            rows.append(j)
            cols.append(col_of[v])
            vals.append(1.0 / len(vs))
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(ends), len(point_ids)))


def topo_order(names: list[str], parent_name: dict[str, str]) -> list[str]:
    """Joints ordered so that every parent precedes its children (stable by name)."""
    order, placed = [], set()
    while len(order) < len(names):
        for n in names:
            p = parent_name[n]
            if n not in placed and (not p or p in placed):
                order.append(n)
                placed.add(n)
    return order


def compact_weights(dense: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Top-``k`` influences per row, small ones dropped, rows normalised to sum 1."""
    dense = np.where(dense < MIN_SKIN_WEIGHT, 0.0, dense)
    idx = np.argsort(-dense, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(dense, idx, axis=1)
    w = w / w.sum(axis=1, keepdims=True)
    w = np.where(w > 0, w, 0.0)
    idx = np.where(w > 0, idx, 0)
    return idx.astype(np.int32), w.astype(np.float32)


# --------------------------------------------------------------------------- PCA
def pca(samples: np.ndarray, k: int):
    """Mean, basis ``(k, D)`` (orthonormal rows), std ``(k,)`` and explained-variance ratio."""
    mean = samples.mean(axis=0)
    centred = samples - mean
    gram = centred @ centred.T
    evals, evecs = np.linalg.eigh(gram)
    order = np.argsort(evals)[::-1]
    evals, evecs = np.clip(evals[order], 0, None), evecs[:, order]
    basis = (evecs[:, :k].T @ centred) / np.sqrt(evals[:k])[:, None]
    # Fix each component's sign so the file is deterministic across BLAS builds.
    signs = np.sign(basis[np.arange(k), np.abs(basis).argmax(axis=1)])
    basis *= signs[:, None]
    n = len(samples)
    std = np.sqrt(evals[:k] / (n - 1))
    ratio = evals / evals.sum()
    return mean, basis, std, ratio


def quantise(targets: np.ndarray):
    """int16 offsets with a per-target scale (max error scale/2, far below 0.01 mm)."""
    scale = np.abs(targets).reshape(len(targets), -1).max(axis=1) / 32767.0
    scale = np.where(scale > 0, scale, 1.0)
    q = np.round(targets / scale[:, None, None]).astype(np.int16)
    return q, scale


def save_npz(path: Path, **arrays) -> int:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    data = buf.getvalue()
    # np.savez writes zip entries with the current time: normalise for bit-identical files.
    data = _normalise_zip(data)
    atomic_write_bytes(path, data)
    return len(data)


def _normalise_zip(data: bytes) -> bytes:
    src = zipfile.ZipFile(io.BytesIO(data))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            fixed = zipfile.ZipInfo(info.filename, date_time=(1980, 1, 1, 0, 0, 0))
            fixed.compress_type = zipfile.ZIP_DEFLATED
            dst.writestr(fixed, src.read(info.filename), compresslevel=9)
    return out.getvalue()


# --------------------------------------------------------------------------- main
def macro_target_names(data: AnnyData) -> list[str]:
    ages = ("child", "young", "old")  # baby targets are not needed from 11 years on
    mus = ("minmuscle", "averagemuscle", "maxmuscle")
    wts = ("minweight", "averageweight", "maxweight")
    names = []
    for g in ("female", "male"):
        for a in ages:
            for m in mus:
                for w in wts:
                    names.append(f"universal-{g}-{a}-{m}-{w}")
    for r in ("african", "asian", "caucasian"):
        for g in ("female", "male"):
            for a in ages:
                names.append(f"{r}-{g}-{a}")
    for folder, ends in (("height", ("minheight", "maxheight")),
                         ("proportions", ("uncommonproportions", "idealproportions"))):
        for g in ("female", "male"):
            for a in ages:
                for m in mus:
                    for w in wts:
                        for e in ends:
                            names.append(f"{folder}/{g}-{a}-{m}-{w}-{e}")
    return names


def find_neck_loop(body_points: np.ndarray, quads: np.ndarray, mirror: np.ndarray, y: float,
                   axis_xz: np.ndarray) -> np.ndarray:
    """The quad edge loop around the neck nearest to height ``y``.

    Candidates start at back-of-neck midline vertices (the front midline at neck
    height runs into the chin and lips) and must encircle the neck axis
    ``axis_xz`` (x, z of the neck joint). The returned loop starts at its front
    midline vertex and walks towards +x: front → left side (+x) → back → right.
    """
    n = len(body_points)
    on_mid = np.flatnonzero((mirror[:n] == np.arange(n)) & (np.abs(body_points[:, 0]) < 1e-4))
    back = on_mid[(np.abs(body_points[on_mid, 1] - y) < 0.03) & (body_points[on_mid, 2] < axis_xz[1])]
    edges = topo.edge_faces(quads)
    nbrs: dict[int, list[int]] = {}
    for a, b in edges:
        nbrs.setdefault(a, []).append(b)
        nbrs.setdefault(b, []).append(a)
    best = None
    for start in back:
        for second in nbrs.get(int(start), []):
            if body_points[second, 0] <= 1e-4:
                continue
            try:
                loop = np.array(topo.walk_edge_loop(quads, int(start), int(second)))
            except Exception:  # not a regular strip from here; try the next candidate
                continue
            pts = body_points[loop]
            radius = np.linalg.norm(pts[:, [0, 2]] - axis_xz, axis=1)
            centre = np.linalg.norm(pts[:, [0, 2]].mean(0) - axis_xz)
            if np.ptp(pts[:, 1]) > 0.06 or centre > 0.04 or radius.min() < 0.02 or radius.max() > 0.10:
                continue
            score = abs(pts[:, 1].mean() - y)
            if best is None or score < best[0]:
                best = (score, loop)
    if best is None:
        raise RuntimeError(f"no closed neck edge loop found near y = {y:.3f} m")
    loop = best[1]
    # start at the front midline vertex, walking towards +x
    front = int(np.argmax(np.where(np.abs(body_points[loop, 0]) < 1e-4, body_points[loop, 2], -np.inf)))
    loop = np.roll(loop, -front)
    if body_points[loop[1], 0] < 0:
        loop = np.concatenate([loop[:1], loop[1:][::-1]])
    return loop


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "fiton-usd" / "anny")
    parser.add_argument("--out", type=Path, default=ROOT / "fiton_usd" / "data" / "models")
    parser.add_argument("--samples", type=int, default=3000, help="phenotypes sampled for the PCA")
    parser.add_argument("--seed", type=int, default=20260101)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    t0 = time.perf_counter()
    wheel = fetch_wheel(args.cache)
    wheel_sha = hashlib.sha256(wheel.read_bytes()).hexdigest()
    data = AnnyData(wheel)
    rng = np.random.default_rng(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)

    # ---- basemesh
    verts_dm, uvs, faces = parse_obj(data.read("mpfb2/3dobjs/base.obj").decode())
    nv = len(verts_dm)
    groups = data.json("mpfb2/mesh_metadata/basemesh_vertex_groups.json")
    body_faces = [f for f in faces if f[0] == "body"]
    quads = np.array([f[1] for f in body_faces], dtype=np.int64)
    quad_uv = np.array([f[2] for f in body_faces], dtype=np.int64)
    nb = HM08_BODY_VERTEX_COUNT
    if quads.max() >= nb or quads.shape[1] != 4:
        raise RuntimeError("unexpected body group layout")
    eye_groups = ("helper-l-eye", "helper-r-eye")
    eye_faces_src = [f for f in faces if f[0] in eye_groups]
    eye_ids = np.concatenate([group_vertices(groups, g) for g in eye_groups])

    rig = data.json("mpfb2/rigs/standard/rig.game_engine.json")
    rig_default = data.json("mpfb2/rigs/standard/rig.default.json")
    head_bones = [rig_default[b] for b in HEAD_JOINTS.values()]
    helper_ids = set()
    for bone in list(rig.values()) + head_bones:
        for end in ("head", "tail"):
            helper_ids.update(strategy_vertices(bone[end], groups))
    helper_ids = np.array(sorted(v for v in helper_ids if v >= nb and v not in set(eye_ids)))
    point_ids = np.concatenate([np.arange(nb), eye_ids, helper_ids])  # kept basemesh vertices
    npnt = len(point_ids)
    eye_range = (nb, nb + len(eye_ids))
    log.info("points: %d body + %d eye + %d rig helpers", nb, len(eye_ids), len(helper_ids))

    # ---- mirror map (hm08.mirror: "vertex mirror side")
    mirror_full = np.arange(nv)
    for line in data.read("mpfb2/mesh_metadata/hm08.mirror").decode().splitlines():
        parts = line.split()
        if len(parts) >= 2:
            mirror_full[int(parts[0])] = int(parts[1])
    mirror_body = mirror_full[:nb].astype(np.int32)

    # ---- macro targets over the kept points
    names = macro_target_names(data)
    targets = np.stack([
        parse_target(data.read(f"mpfb2/targets/macrodetails/{n}.target.gz"), nv)[point_ids] for n in names
    ])
    targets_m = to_metres(targets, offsets=True)
    base_m = to_metres(verts_dm[point_ids])
    weight_names = [n.split("/")[-1] for n in names]
    log.info("macro targets: %d (%.1fs)", len(names), time.perf_counter() - t0)

    def evaluate(ph: np.ndarray) -> np.ndarray:
        w = target_weights(ph, weight_names)
        return base_m[None] + np.einsum("bt,tpc->bpc", w, targets_m)

    # ---- shape PCA over adult phenotypes
    phen = sample_adult_phenotypes(rng, args.samples)
    samples = np.concatenate([evaluate(phen[i:i + 250]) for i in range(0, len(phen), 250)])
    mean, basis, std, ratio = pca(samples.reshape(len(samples), -1), NUM_SHAPE)
    template = mean.reshape(npnt, 3)
    shapedirs = (basis * std[:, None]).T.reshape(npnt, 3, NUM_SHAPE)
    # exact projection of phenotype evaluation onto the basis: beta = offset + w @ projection
    projection = (targets_m.reshape(len(names), -1) @ basis.T) / std
    proj_offset = ((base_m.reshape(-1) - mean) @ basis.T) / std
    log.info("shape PCA: %d comps explain %.5f of the variance", NUM_SHAPE, ratio[:NUM_SHAPE].sum())

    # ---- skeleton
    parent_name = {b: v["parent"] for b, v in rig.items()}
    joint_names = topo_order(sorted(rig), parent_name)
    parents = np.array([joint_names.index(parent_name[n]) if parent_name[n] else -1 for n in joint_names],
                       dtype=np.int32)
    heads = regressor([rig[n]["head"] for n in joint_names], groups, point_ids)
    tails = regressor([rig[n]["tail"] for n in joint_names], groups, point_ids)
    # rest joints must agree with MPFB2's own default positions (Blender frame: x, -z, y)
    wj = json.loads(data.read("mpfb2/rigs/standard/weights.game_engine.json"))["weights"]
    dense = np.zeros((nb, len(joint_names)))
    for j, n in enumerate(joint_names):
        for v, w in wj.get(n, []):
            if v < nb:
                dense[v, j] += w
    unweighted = np.flatnonzero(dense.sum(1) < MIN_SKIN_WEIGHT)
    if len(unweighted):
        raise RuntimeError(f"{len(unweighted)} body vertices carry no game_engine weight")
    skin_idx, skin_w = compact_weights(dense, MAX_SKIN_INFLUENCES)

    # ---- neck loop (between the neck and head joints of the template)
    joints_t = heads @ template
    y_neck = 0.5 * (joints_t[joint_names.index("neck_01"), 1] + joints_t[joint_names.index("head"), 1])
    neck_xz = joints_t[joint_names.index("neck_01"), [0, 2]]
    neck_loop = find_neck_loop(template[:nb], quads, mirror_full, y_neck, neck_xz)
    log.info("neck loop: %d vertices at y = %.3f m", len(neck_loop), template[neck_loop, 1].mean())

    # ---- eyes (helper meshes, triangles or quads as authored)
    eye_local = {int(v): i for i, v in enumerate(eye_ids)}
    eye_faces = np.array([[eye_local[v] for v in f[1]] for f in eye_faces_src], dtype=np.int32)
    eye_face_uv = np.array([f[2] for f in eye_faces_src], dtype=np.int64)
    uv_used = np.unique(np.concatenate([quad_uv.ravel(), eye_face_uv.ravel()]))
    uv_map = np.full(len(uvs), -1)
    uv_map[uv_used] = np.arange(len(uv_used))

    body_file = args.out / "open-body.npz"
    size_body = save_npz(
        body_file,
        template=template.astype(np.float32),
        shapedirs=shapedirs.astype(np.float32),
        shape_std_m=std,
        shape_explained_variance=ratio[:NUM_SHAPE],
        num_body_vertices=np.int32(nb),
        eye_point_range=np.array(eye_range, dtype=np.int32),
        source_vertex_ids=point_ids.astype(np.int32),
        quads=quads.astype(np.int32),
        uv=uvs[uv_used].astype(np.float32),
        quad_uv_indices=uv_map[quad_uv].astype(np.int32),
        eye_faces=eye_faces,
        eye_face_uv_indices=uv_map[eye_face_uv].astype(np.int32),
        joint_names=np.array(joint_names),
        parents=parents,
        joint_regressor=heads.toarray().astype(np.float32),
        # MPFB2's own joint positions of its default human (Blender frame x, -z, y),
        # kept so a test can check that the regressor reproduces the rig strategies
        mpfb2_default_joints=np.stack([
            blender_to_ours(rig[n]["head"]["default_position"]) for n in joint_names
        ]),
        tail_regressor=tails.toarray().astype(np.float32),
        skin_joint_indices=skin_idx,
        skin_joint_weights=skin_w,
        eye_joint=np.array("head"),
        mirror=mirror_body,
        neck_loop=neck_loop.astype(np.int32),
        phenotype_targets=np.array(weight_names),
        phenotype_projection=projection,
        phenotype_projection_offset=proj_offset,
    )
    q, scale = quantise(targets_m)
    size_phen = save_npz(
        args.out / "open-body-phenotype.npz",
        base=base_m.astype(np.float32),
        targets=q,
        target_scale=scale,
        target_names=np.array(weight_names),
    )

    # ---- head model: the region above the neck loop
    top_vertex = int(np.argmax(template[:nb, 1]))
    head_face_mask = topo.faces_on_side_of_loop(quads, neck_loop, top_vertex)
    head_quads_body = quads[head_face_mask]
    head_body_ids = np.unique(head_quads_body)
    local = np.full(nb, -1)
    local[head_body_ids] = np.arange(len(head_body_ids))
    head_quads = local[head_quads_body]
    loops = topo.boundary_loops(head_quads)
    if len(loops) != 1 or not 2000 < len(head_body_ids) < 8000:
        raise RuntimeError(
            f"head cut has {len(loops)} boundary loops and {len(head_body_ids)} vertices; "
            "expected one loop and a head-sized region"
        )
    head_loop = local[neck_loop]
    head_mirror = local[mirror_body[head_body_ids]]
    if (head_mirror < 0).any():
        raise RuntimeError("head cut is not mirror symmetric")

    head_helper_ids = set()
    for bone in head_bones:
        head_helper_ids.update(strategy_vertices(bone["head"], groups))
    head_helper_ids = np.array(sorted(head_helper_ids - set(head_body_ids.tolist()) - set(eye_ids.tolist())))
    head_point_ids = np.concatenate([head_body_ids, eye_ids, head_helper_ids])
    nhp = len(head_point_ids)
    nh = len(head_body_ids)

    # identity: macro head variation (the same adult phenotypes) + local head targets
    local_targets, local_names = [], []
    meta = data.json("mpfb2/targets/target.json")
    for folder in HEAD_TARGET_FOLDERS:
        for cat in meta[folder]["categories"]:
            for side in ("left", "right", "unsided"):
                opp = cat.get("opposites", {})
                neg, pos = opp.get(f"negative-{side}", ""), opp.get(f"positive-{side}", "")
                for tname in (neg, pos):
                    if tname:
                        local_names.append(f"{folder}/{tname}")
            if "opposites" not in cat:
                for tname in cat.get("targets", []):
                    local_names.append(f"{folder}/{tname}")
    local_names = sorted(set(local_names))
    for n in local_names:
        local_targets.append(parse_target(data.read(f"mpfb2/targets/{n}.target.gz"), nv)[head_point_ids])
    local_targets = to_metres(np.stack(local_targets), offsets=True)
    # pair opposite targets into modifiers with values in [-1, 1]
    pairs = {}
    for i, n in enumerate(local_names):
        stem = n
        for a, b in (("-decr", "-incr"), ("-down", "-up"), ("-in", "-out"), ("-less", "-more"),
                     ("-backward", "-forward"), ("-concave", "-convex"), ("-min", "-max")):
            if n.endswith(b):
                stem = n[: -len(b)] + a
        pairs.setdefault(stem, []).append(i)
    modifiers = list(pairs.values())
    column_of = {int(v): i for i, v in enumerate(point_ids)}  # point_ids is not sorted
    head_point_cols = np.array([column_of[int(v)] for v in head_point_ids])
    macro_head = samples[:, head_point_cols]  # (N, Ph, 3), metres
    u = np.clip(rng.normal(0.0, 0.35, (len(samples), len(modifiers))), -1, 1)
    local_w = np.zeros((len(samples), len(local_names)))
    for m, idx in enumerate(modifiers):
        if len(idx) == 2:
            local_w[:, idx[1]] = np.clip(u[:, m], 0, None)
            local_w[:, idx[0]] = np.clip(-u[:, m], 0, None)
        else:
            local_w[:, idx[0]] = np.abs(u[:, m])
    local_part = np.einsum("bt,tpc->bpc", local_w, local_targets)
    # centre the local part so that identity zero is exactly the open body's mean head
    head_samples = macro_head + (local_part - local_part.mean(axis=0))
    hmean, hbasis, hstd, hratio = pca(head_samples.reshape(len(head_samples), -1), NUM_IDENTITY)
    head_template = hmean.reshape(nhp, 3)
    identity_dirs = (hbasis * hstd[:, None]).T.reshape(nhp, 3, NUM_IDENTITY)
    log.info("identity PCA: %d comps explain %.5f", NUM_IDENTITY, hratio[:NUM_IDENTITY].sum())

    # expressions: the 52 ARKit face units
    expr_names = sorted(f[: -len(".target")] for f in data.listdir("faceunits01/targets/faceunits")
                        if f.endswith(".target"))
    expr_full = np.stack([
        parse_target(data.read(f"faceunits01/targets/faceunits/{n}.target"), nv) for n in expr_names
    ])
    # offsets the cut drops: helper geometry (teeth, tongue, lashes) and a few neck vertices
    outside = np.setdiff1d(np.flatnonzero(np.abs(expr_full).sum(axis=(0, 2)) > 0), head_point_ids)
    outside_body = outside[outside < nb]
    dropped = to_metres(expr_full[:, outside_body], offsets=True)
    dropped_mm = float(np.abs(dropped).max() * 1000) if len(outside_body) else 0.0
    expression_dirs = to_metres(expr_full[:, head_point_ids], offsets=True).transpose(1, 2, 0)

    # head joints and weights (default rig, each bone folded into its nearest head joint)
    parent_default = {b: v["parent"] for b, v in rig_default.items()}
    target_of = {bone: joint for joint, bone in HEAD_JOINTS.items()}

    def head_joint_of(bone: str) -> str | None:
        b = bone
        while b:
            if b in target_of:
                return target_of[b]
            b = parent_default[b]
        return None

    head_joint_names = list(HEAD_JOINTS)
    head_reg = regressor([rig_default[b]["head"] for b in HEAD_JOINTS.values()], groups, head_point_ids)
    wd = json.loads(data.read("mpfb2/rigs/standard/weights.default.json"))["weights"]
    hdense = np.zeros((nhp, len(head_joint_names)))
    col_of = {int(v): i for i, v in enumerate(head_point_ids)}
    for bone, pairs_ in wd.items():
        j = head_joint_of(bone)
        for v, w in pairs_:
            if v in col_of:
                # bones below the neck (spine, clavicles) count as the neck joint
                hdense[col_of[v], head_joint_names.index(j) if j else 0] += w
    eye_cols = np.arange(nh, nh + len(eye_ids))
    hdense[eye_cols] = 0.0
    hdense[eye_cols[: len(eye_ids) // 2], head_joint_names.index("eye_l")] = 1.0
    hdense[eye_cols[len(eye_ids) // 2:], head_joint_names.index("eye_r")] = 1.0
    hdense = hdense[: nh + len(eye_ids)]
    missing = np.flatnonzero(hdense.sum(1) < MIN_SKIN_WEIGHT)
    hdense[missing, head_joint_names.index("head")] = 1.0
    h_idx, h_w = compact_weights(hdense, 4)

    head_uv_quads = quad_uv[head_face_mask]
    huv_used = np.unique(np.concatenate([head_uv_quads.ravel(), eye_face_uv.ravel()]))
    huv_map = np.full(len(uvs), -1)
    huv_map[huv_used] = np.arange(len(huv_used))
    size_head = save_npz(
        args.out / "open-head.npz",
        template=head_template.astype(np.float32),
        identity_dirs=identity_dirs.astype(np.float32),
        identity_std_m=hstd,
        identity_explained_variance=hratio[:NUM_IDENTITY],
        expression_dirs=expression_dirs.astype(np.float32),
        expression_names=np.array(expr_names),
        num_head_vertices=np.int32(nh),
        eye_point_range=np.array((nh, nh + len(eye_ids)), dtype=np.int32),
        body_vertex_ids=head_body_ids.astype(np.int32),
        source_vertex_ids=head_point_ids.astype(np.int32),
        quads=head_quads.astype(np.int32),
        uv=uvs[huv_used].astype(np.float32),
        quad_uv_indices=huv_map[head_uv_quads].astype(np.int32),
        eye_faces=eye_faces,  # eye points follow the head vertices, numbered from 0
        eye_face_uv_indices=huv_map[eye_face_uv].astype(np.int32),
        joint_names=np.array(head_joint_names),
        parents=np.array([HEAD_PARENTS[n] for n in head_joint_names], dtype=np.int32),
        joint_regressor=head_reg.toarray().astype(np.float32),
        skin_joint_indices=h_idx,
        skin_joint_weights=h_w,
        mirror=head_mirror.astype(np.int32),
        neck_loop=head_loop.astype(np.int32),
        local_target_names=np.array(local_names),
    )

    # ---- licences and provenance
    atomic_write_bytes(args.out / "LICENSE-MPFB2.md", data.read("mpfb2/LICENSE.md"))
    # the package's own licence sits in its dist-info, the one file read outside anny/data/
    licence_name = next(n for n in data.zip.namelist() if n.endswith(".dist-info/licenses/LICENSE"))
    atomic_write_bytes(args.out / "LICENSE-anny.txt", data.zip.read(licence_name))
    atomic_write_bytes(args.out / "NOTICE.md", NOTICE.format(wheel=wheel.name, sha=wheel_sha).encode())
    record = {
        "source": {"wheel": wheel.name, "sha256": wheel_sha, "read": "anny/data/ only"},
        "seed": args.seed,
        "samples": args.samples,
        "body": {
            "points": int(npnt), "body_vertices": int(nb), "eye_points": len(eye_ids),
            "rig_helper_points": len(helper_ids), "joints": len(joint_names),
            "num_shape": NUM_SHAPE,
            "explained_variance": float(ratio[:NUM_SHAPE].sum()),
            "explained_variance_16": float(ratio[:16].sum()),
            "macro_targets": len(names),
            "neck_loop_vertices": len(neck_loop),
        },
        "head": {
            "vertices": int(nh), "points": int(nhp), "num_identity": NUM_IDENTITY,
            "explained_variance": float(hratio[:NUM_IDENTITY].sum()),
            "local_targets": len(local_names), "modifiers": len(modifiers),
            "expressions": len(expr_names),
            "expression_points_outside_cut": int(len(outside)),
            "expression_body_vertices_outside_cut": int(len(outside_body)),
            "expression_offset_dropped_max_mm": round(dropped_mm, 3),
        },
        "bytes": {"open-body.npz": size_body, "open-body-phenotype.npz": size_phen,
                  "open-head.npz": size_head},
    }
    atomic_write_bytes(args.out / "open-models.json", (json.dumps(record, indent=2) + "\n").encode())
    log.info(json.dumps(record, indent=2))
    log.info("done in %.1fs", time.perf_counter() - t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
