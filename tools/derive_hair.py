"""Derive the hair catalogue (``catalog/hair/``) from MakeHuman's CC0 hair, eyebrow and eyelash proxies.

Each proxy's ``.mhclo`` places its vertices on the hm08 base mesh, hair on the
base mesh's *hair helper* (vertices 18,722-19,149), which the open body does not
keep. So every proxy vertex is placed by its ``.mhclo`` on the hm08 rest mesh
(``base.obj`` of the anny 0.6.2 wheel, helpers included, fetched as
``tools/derive_open_models.py`` does) and re-bound to the closest point of the
open body's surface at that rest shape: three body vertex ids, barycentric
coordinates and an offset in the triangle's frame (:mod:`fiton_usd.hair._surface`),
which any body shape carries. The proxies' own ``.obj`` files are *not* in that
rest pose (most sit 2-10 cm off it, some inside the skull): the ``.mhclo`` is.

Also derived per style: the scalp triangles under the shell (where strands are
rooted; the scalp is the head's skin above a hairline, ears and face excluded)
and the catalogue metadata, judged from the shell: its length class (how far
below the ears, chin and shoulders it reaches), volume class (how far it stands
off the skull), whether it is tied (a narrow hanging part), and the share of
the scalp it covers. Output: ``catalog/hair/<id>/<id>.binding.npz`` (a few
tens of kB each) and ``catalog/hair/styles.json``.

Usage: ``python tools/derive_hair.py [--assets DIR] [--out DIR] [--preview DIR]``
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import logging
import sys
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from fiton_usd import models  # noqa: E402
from fiton_usd.constants import MAKEHUMAN_GROUND_Y, MAKEHUMAN_UNIT_IN_METRES  # noqa: E402
from fiton_usd.hair import constants as C  # noqa: E402
from fiton_usd.hair._surface import bind_points, carry_points  # noqa: E402
from fiton_usd.models.mhclo import place_proxy, read_mhclo, read_obj_faces  # noqa: E402

log = logging.getLogger("derive_hair")

#: Catalogue id → (proxy folder, proxy name, kind).
ASSETS = {
    **{n: ("hair", n, "hair") for n in (
        "afro01", "bob01", "bob02", "braid01", "long01", "ponytail01",
        "short01", "short02", "short03", "short04")},
    "eyebrow001": ("eyebrows", "eyebrow001", "eyebrows"),
    "eyelashes01": ("eyelashes", "eyelashes01", "eyelashes"),
}

#: The scalp's hairline: height (metres, hm08 rest) by azimuth about the skull's vertical axis
#: (degrees from the face, +z, towards the back): forehead, temples, over the ears, behind them, nape.
HAIRLINE = ((0.0, 1.625), (40.0, 1.615), (70.0, 1.585), (95.0, 1.578), (120.0, 1.53), (150.0, 1.49),
            (180.0, 1.472))
#: The skull's vertical axis (x = 0, z = this) in the hm08 rest pose: the middle of the head's
#: front-back extent at y = 1.6 m (z from -0.036 to 0.150).
SKULL_AXIS_Z = 0.057
#: Each ear (|x| beyond this, within these heights and depths) is not scalp.
EAR_BOX = (0.066, (1.48, 1.592), (-0.015, 0.095))
#: A scalp triangle is under the shell when a shell vertex's anchor lies within this of its centre.
COVER_RADIUS_M = 0.015
#: Volume classes by the median standoff of the shell over the scalp: flat below the first,
#: full below the second, else big.
VOLUME_STANDOFF_M = (0.0075, 0.017)
#: A short style standing off the scalp less than this (median) is cropped.
CROPPED_STANDOFF_M = 0.006
#: A style is tied when its part below the chin is narrower than this (a ponytail or braid).
TIED_WIDTH_M = 0.12


def scalp_vertices(rest: np.ndarray, head_weight: np.ndarray) -> np.ndarray:
    """``(V,) bool``: body vertices of the scalp (head skin above the hairline, ears excluded)."""
    azimuth = np.degrees(np.arctan2(np.abs(rest[:, 0]), rest[:, 2] - SKULL_AXIS_Z))
    line = np.interp(azimuth, [a for a, _ in HAIRLINE], [y for _, y in HAIRLINE])
    ear_x, (ear_y0, ear_y1), (ear_z0, ear_z1) = EAR_BOX
    ear = ((np.abs(rest[:, 0]) > ear_x) & (rest[:, 1] > ear_y0) & (rest[:, 1] < ear_y1)
           & (rest[:, 2] > ear_z0) & (rest[:, 2] < ear_z1))
    return (rest[:, 1] > line) & ~ear & (head_weight > 0.05)


def classify(style_id: str, kind: str, rest: np.ndarray, offset_n: np.ndarray, anchors_on_scalp: np.ndarray,
             coverage: float) -> dict:
    """Length, volume and tied classes of a shell ``rest (N, 3)`` metres (hm08 rest pose)."""
    reach = float(np.percentile(rest[:, 1], 1.0))
    if kind != "hair":
        return {"length": "cropped", "volume": "flat", "tied": False, "reach_y_m": round(reach, 4),
                "standoff_m": round(float(np.percentile(offset_n, 90)), 4)}
    # over the crown, sides and front: a ponytail's or braid's knot at the back is no volume
    over = anchors_on_scalp & (rest[:, 2] > SKULL_AXIS_Z - 0.02)
    standoff = float(np.median(offset_n[over])) if over.any() else 0.0
    # every style reaches the nape hairline at the back: the sides and front tell short from long,
    # unless the back hangs below the shoulders (long hair, a ponytail or braid)
    side = rest[rest[:, 2] > SKULL_AXIS_Z - 0.04]
    reach = float(np.percentile(side[:, 1], 2.0))
    back_reach = float(np.percentile(rest[:, 1], 1.0))
    if back_reach < C.HM08_SHOULDER_Y:
        reach = min(reach, back_reach)
    if reach > C.HM08_EAR_BOTTOM_Y:
        length = "short"
    elif reach > C.HM08_EAR_BOTTOM_Y - 0.025:
        length = "ears"
    elif reach > C.HM08_CHIN_Y - 0.03:
        length = "chin"
    elif reach > C.HM08_SHOULDER_Y - 0.12:
        length = "shoulders"
    else:
        length = "long"
    if length == "short" and standoff < CROPPED_STANDOFF_M:
        length = "cropped"
    below = rest[rest[:, 1] < C.HM08_CHIN_Y - 0.03]
    width = float(np.ptp(below[:, 0])) if len(below) > 20 else 0.0
    tied = bool(len(below) > 20 and width < TIED_WIDTH_M)
    volume = "flat" if standoff < VOLUME_STANDOFF_M[0] else "full" if standoff < VOLUME_STANDOFF_M[1] else "big"
    return {"length": length, "volume": volume, "tied": tied, "reach_y_m": round(reach, 4),
            "standoff_m": round(standoff, 4), "hanging_width_m": round(width, 4)}


def topology_id(model) -> str:
    """The body topology a binding belongs to: sha1 of the model's polygon vertex ids (int32)."""
    return hashlib.sha1(np.ascontiguousarray(model.polygons, dtype=np.int32).tobytes()).hexdigest()


def save_npz(path: Path, **arrays) -> int:
    """Write a compressed ``.npz`` with fixed zip timestamps (same inputs, same bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.save(member, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, member.getvalue())
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(buf.getvalue())
    tmp.replace(path)
    return len(buf.getvalue())


def preview(path: Path, body_rest: np.ndarray, shells: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    head = body_rest[body_rest[:, 1] > 1.2]
    fig, axes = plt.subplots(4, 6, figsize=(30, 20))
    for i, (sid, (pts, off)) in enumerate(shells.items()):
        for j, (a, label) in enumerate(((2, "side (z, y)"), (0, "front (x, y)"))):
            ax = axes[(i // 6) * 2 + j, i % 6]
            ax.scatter(head[:, a], head[:, 1], s=0.3, c="0.7")
            ax.scatter(pts[:, a], pts[:, 1], s=0.6, c=np.clip(off, -0.02, 0.06), cmap="jet")
            ax.set_aspect("equal")
            ax.set_ylim(0.85, 1.8)
            ax.set_title(f"{sid} {label}")
    fig.tight_layout()
    fig.savefig(path, dpi=45)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--assets", type=Path, default=ROOT.parent / "shared" / "assets" / "makehuman",
                        help="the MakeHuman proxy folder (hair/, eyebrows/, eyelashes/)")
    parser.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "fiton-usd" / "anny",
                        help="where the anny 0.6.2 wheel is kept")
    parser.add_argument("--out", type=Path, default=ROOT / "catalog" / "hair")
    parser.add_argument("--preview", type=Path, default=None, help="write shells.png (shell over the head) here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from derive_open_models import AnnyData, fetch_wheel, parse_obj

    if not args.assets.is_dir():
        log.error("no proxy folder at %s (--assets)", args.assets)
        return 2
    data = AnnyData(fetch_wheel(args.cache))
    base_dm, _, _ = parse_obj(data.read("mpfb2/3dobjs/base.obj").decode())
    body = models.load("open-body")
    nb = body.num_vertices
    rest = base_dm[:nb] * MAKEHUMAN_UNIT_IN_METRES
    rest[:, 1] -= MAKEHUMAN_GROUND_Y * MAKEHUMAN_UNIT_IN_METRES
    # the open body's vertices are hm08's first ones, in order: its rest is base.obj's body group
    source = body.data.extras["source_vertex_ids"][:nb]
    if not np.array_equal(source, np.arange(nb)):
        log.error("open-body's vertices are not hm08's body vertices in order")
        return 1
    phenotype_base = np.load(models._io.model_file("open-body-phenotype.npz"))["base"][:nb]
    log.info("hm08 base.obj body vs open-body's phenotype base: %.2g m; vs its template (shape 0): %.3f m",
             np.abs(phenotype_base - rest).max(), np.abs(body.template - rest).max())
    triangles = body.faces
    joint = list(body.joint_names)
    head_weight = body.skin_weights[:, joint.index("head")]
    scalp = scalp_vertices(rest, head_weight)
    scalp_tris = triangles[scalp[triangles].all(axis=1)]
    scalp_centres = rest[scalp_tris].mean(axis=1)
    scalp_area = 0.5 * np.linalg.norm(np.cross(rest[scalp_tris[:, 1]] - rest[scalp_tris[:, 0]],
                                               rest[scalp_tris[:, 2]] - rest[scalp_tris[:, 0]]), axis=1)
    log.info("scalp: %d vertices, %d triangles, %.0f cm²", scalp.sum(), len(scalp_tris), scalp_area.sum() * 1e4)
    topology = topology_id(body)

    from scipy.spatial import cKDTree

    catalogue, shells = {}, {}
    for sid, (folder, name, kind) in ASSETS.items():
        src = args.assets / folder / name
        points = place_proxy(read_mhclo(src / f"{name}.mhclo"), base_dm)
        faces = np.array(read_obj_faces(src / f"{name}.obj"), dtype=np.int32)
        ids, bary, offset = bind_points(points, rest, triangles)
        carried = carry_points(rest, ids, bary.astype(np.float32), offset.astype(np.float32))
        error = float(np.abs(carried - points).max())
        anchors = np.einsum("nk,nkd->nd", bary, rest[ids])
        if kind == "hair":
            near, _ = cKDTree(anchors).query(scalp_centres, k=1)
            covered = near < COVER_RADIUS_M
            roots = scalp_tris[covered]
            coverage = float(scalp_area[covered].sum() / scalp_area.sum())
            on_scalp = scalp[ids].all(axis=1)
        else:
            # brows and lashes root on the triangles their shell vertices bind to
            roots = np.unique(np.sort(ids, axis=1), axis=0)
            coverage = 0.0
            on_scalp = np.zeros(len(ids), bool)
        meta = classify(sid, kind, points, offset[:, 2], on_scalp, coverage)
        size = save_npz(
            args.out / sid / f"{sid}.binding.npz",
            vertex_ids=ids.astype(np.int32),
            barycentric=bary.astype(np.float32),
            offset=offset.astype(np.float32),
            faces=faces,
            root_triangles=roots.astype(np.int32),
            body_model=np.array(body.name),
            body_vertices=np.array(nb, dtype=np.int32),
            body_topology=np.array(topology),
        )
        catalogue[sid] = {
            "kind": kind,
            "length": meta["length"],
            "volume": meta["volume"],
            "tied": meta["tied"],
            "coverage": round(coverage, 3),
            "source": f"MakeHuman community assets (CC0 1.0): {folder}/{name} ({name}.mhclo, {name}.obj)",
            "measured": {k: v for k, v in meta.items() if k not in ("length", "volume", "tied")},
            "shell_vertices": int(len(points)),
            "root_triangles": int(len(roots)),
        }
        shells[sid] = (points, offset[:, 2])
        log.info("%-11s %5d vertices %5d faces, %4d root triangles, coverage %.2f, %s/%s%s, reach %.3f m, "
                 "standoff %.1f mm, carry error %.1g m, %d kB", sid, len(points), len(faces), len(roots), coverage,
                 meta["length"], meta["volume"], " tied" if meta["tied"] else "", meta["reach_y_m"],
                 meta["standoff_m"] * 1e3, error, size // 1024)
    registry = {
        "about": "Hair, eyebrow and eyelash styles: bindings derived by tools/derive_hair.py from MakeHuman "
                 "community assets (CC0 1.0, see LICENSE-CC0.txt).",
        "body_model": body.name,
        "body_topology": topology,
        "styles": catalogue,
    }
    (args.out / "styles.json").write_text(json.dumps(registry, indent=2) + "\n")
    if args.preview is not None:
        args.preview.mkdir(parents=True, exist_ok=True)
        preview(args.preview / "shells.png", rest, shells)
    return 0


if __name__ == "__main__":
    sys.exit(main())
