"""Look benchmark: switching a garment variant in the session layer and recomposing.

Builds an open-body avatar and four synthetic garments (tubes around the torso,
legs and a dress, weights copied from the nearest skin vertices, standing in for
``garments.fit``), writes a look, then times, per switch: a new selection of the
``top`` / ``full`` variant in the session layer, the recomposition, and a traversal
reading every garment mesh's points (what a viewer does next). Prints the median
and worst in ms (target: median <= 50 ms), and the time to write the look.

Then the catalogue's garment assets as ``fiton dress`` reads them: per garment its
files' sizes and the median time to open and read it (``read_garment``: compose the
stage, read points, triangles, UVs and the learned correction), and the median time
to open the look and read every garment mesh's points.

Then a real wardrobe (``fiton dress`` as a user runs it, a fresh process each time, on a
head-stitched avatar of a non-default body): the demo's 3-garment look (tshirt, trousers,
jacket) against the 7-garment wardrobe of the whole catalogue (target: ≤ 2× its time), run
alternately and their medians compared, and variant switches of every slot of the wardrobe
look (target: ≤ 50 ms median).

Usage: python tools/bench_look.py [--switches N] [--repeat N] [--catalog DIR] [--keep DIR] [--dress-runs N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd import models  # noqa: E402
from fiton_usd.assemble import body_avatar  # noqa: E402
from fiton_usd.garments import ClothMesh, Fabric, FittedGarment, Garment, GarmentInfo  # noqa: E402
from fiton_usd.usd import write_avatar  # noqa: E402
from fiton_usd.usd.garment import catalog_dir, list_garments, read_garment, write_garment  # noqa: E402
from fiton_usd.usd.look import read_body, write_look  # noqa: E402

#: id → (slot, category, layer, y range, radius, around, along): tubes about the body's Y axis.
GARMENTS = {
    "tshirt": ("top", "short_sleeve_top", 0, (1.0, 1.45), 0.19, 64, 40),
    "vest": ("top", "vest", 0, (1.05, 1.45), 0.19, 64, 40),
    "trousers": ("bottom", "trousers", 0, (0.1, 0.95), 0.2, 64, 60),
    "dress": ("full", "short_sleeve_dress", 0, (0.55, 1.45), 0.25, 64, 60),
    "jacket": ("outer", "long_sleeve_outwear", 1, (0.95, 1.45), 0.22, 64, 40),
}


def tube_garment(gid, slot, category, layer, y, radius, around, along) -> Garment:
    angles = np.linspace(0, 2 * np.pi, around, endpoint=False)
    a, h = np.meshgrid(angles, np.linspace(*y, along))
    points = np.stack([radius * np.sin(a), h, 0.02 + radius * np.cos(a)], axis=-1).reshape(-1, 3)
    r, c = np.meshgrid(np.arange(along - 1), np.arange(around), indexing="ij")
    i, j = (r * around + c).ravel(), (r * around + (c + 1) % around).ravel()
    tris = np.concatenate([np.stack([i, j, j + around], 1), np.stack([i, j + around, i + around], 1)])
    rest = points[tris][..., [0, 1]]  # any flat coordinates do for timing
    mesh = ClothMesh(points=points, triangles=tris, rest_xy=rest, face_panel=np.zeros(len(tris), dtype=np.int64),
                     panel_names=("body",))
    return Garment(GarmentInfo(gid, gid, category, slot, layer), Fabric(), mesh)


def build(folder: Path) -> tuple[Path, float]:
    avatar = write_avatar(body_avatar(models.load("open-body"), name="Ada", texture_size=64), folder / "Ada")
    body = read_body(avatar)
    tree = cKDTree(body.points)
    fitted = []
    for gid, spec in GARMENTS.items():
        garment = tube_garment(gid, *spec)
        write_garment(garment, folder / "catalog" / gid)
        _, nearest = tree.query(garment.mesh.points)
        fitted.append(FittedGarment(garment, garment.mesh.points.astype(np.float32), body.joint_indices[nearest],
                                    body.joint_weights[nearest], body.joint_names, "surface"))
    t0 = time.perf_counter()
    look = write_look(avatar, fitted, folder / "looks" / "Look.usda", catalog=folder / "catalog")
    return look, time.perf_counter() - t0


def bench_switch(look: Path, switches: int) -> np.ndarray:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(look))
    root = stage.GetDefaultPrim()
    choices = [("top", "tshirt"), ("top", "vest"), ("full", "dress"), ("full", "none"), ("top", "none")]
    times = []
    for k in range(switches):
        slot, value = choices[k % len(choices)]
        t0 = time.perf_counter()
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            root.GetVariantSet(slot).SetVariantSelection(value)
        total = 0
        for prim in stage.Traverse():
            if prim.IsA(UsdGeom.Mesh) and prim.GetName() == "Cloth":
                total += len(UsdGeom.Mesh(prim).GetPointsAttr().Get())
        times.append(time.perf_counter() - t0)
    return 1000 * np.array(times)


def median_ms(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` in ms over ``repeat`` calls (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def open_and_read(path: Path) -> int:
    """Open the stage at ``path`` afresh and read every mesh's points; return the point count."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    total = sum(len(UsdGeom.Mesh(p).GetPointsAttr().Get() or []) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    del stage  # its layers go with it: the next open reads the files again
    return total


def bench_catalog(catalog: Path, repeat: int) -> None:
    """Print each catalogue garment's file sizes and median read time."""
    infos = list_garments(catalog)
    if not infos:
        print(f"no garments in {catalog}")
        return
    reads = []
    for info in infos:
        folder = catalog / info.id
        files = sorted(p for p in folder.glob(f"{info.id}.*") if p.suffix in (".usda", ".usdc"))
        sizes = ", ".join(f"{p.name} {p.stat().st_size / 2**10:.0f} kB" for p in files)
        ms = median_ms(lambda f=folder / f"{info.id}.usda": read_garment(f), repeat)
        reads.append(ms)
        print(f"garment {info.id:11s} read_garment median {ms:6.1f} ms   {sizes}")
    total = sum(p.stat().st_size for p in catalog.glob("*/*.usd[ac]"))
    print(f"catalogue: {len(infos)} garments, {total / 2**20:.1f} MB of layers, read_garment median of medians "
          f"{np.median(reads):.1f} ms")


#: The demo's look, and the catalogue's seven garments.
DEMO_LOOK = ("tshirt", "trousers", "jacket")
WARDROBE = ("tshirt", "longsleeve", "trousers", "shorts", "skirt", "dress", "jacket")
#: The wardrobe's body: taller and broader than the template, inside the garments' trained range.
WARDROBE_SHAPE = (0.3, 0.8, -0.4)


def bench_wardrobe(folder: Path, runs: int, switches: int) -> None:
    """Time `fiton dress` of the demo look against the wardrobe (alternately), then switches on the wardrobe."""
    import subprocess

    from pxr import Usd, UsdGeom

    from fiton_usd.pipeline import AvatarRequest, make_avatar
    from fiton_usd.usd.look import look_variants
    from fiton_usd.usd.stage import open_stage

    avatar = write_avatar(make_avatar(AvatarRequest(name="Wren", shape=np.array(WARDROBE_SHAPE), head="open-head",
                                                    texture_size=256)), folder / "Wren", force=True)
    fiton = str(Path(sys.executable).with_name("fiton"))
    seconds: dict[str, list[float]] = {"look": [], "wardrobe": []}
    for _ in range(runs):
        for label, garments in (("look", DEMO_LOOK), ("wardrobe", WARDROBE)):
            t0 = time.perf_counter()
            subprocess.run([fiton, "dress", str(avatar), "--garments", ",".join(garments), "--out",
                            str(folder / "looks" / f"{label}.usda"), "--force"], check=True, capture_output=True)
            seconds[label].append(time.perf_counter() - t0)
    look, wardrobe = (float(np.median(seconds[k])) for k in ("look", "wardrobe"))
    print(f"fiton dress, {runs} runs each, alternately: the demo's {len(DEMO_LOOK)}-garment look median {look:.1f} s, "
          f"the {len(WARDROBE)}-garment wardrobe {wardrobe:.1f} s: {wardrobe / look:.2f}× (target <= 2×)")
    path = folder / "looks" / "wardrobe.usda"
    stage = open_stage(path)
    sets = stage.GetDefaultPrim().GetVariantSets()
    choices = [(slot, v) for slot, names in look_variants(stage).items() for v in names]
    rng = np.random.default_rng(0)
    ms = []
    for k in rng.integers(len(choices), size=switches):
        slot, value = choices[k]
        t0 = time.perf_counter()
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            sets.GetVariantSet(slot).SetVariantSelection(value)
        for prim in stage.Traverse():
            if prim.IsA(UsdGeom.Mesh):
                UsdGeom.Mesh(prim).GetPointsAttr().Get()
        ms.append(1000 * (time.perf_counter() - t0))
    print(f"wardrobe variant switch (any slot) + recompose + read points: median {np.median(ms):.1f} ms, worst "
          f"{max(ms):.1f} ms over {switches} switches (target <= 50 ms median)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--switches", type=int, default=50, help="variant switches timed")
    parser.add_argument("--keep", help="write the avatar, catalogue and look here (default: a temporary folder)")
    parser.add_argument("--repeat", type=int, default=7, help="timed opens per asset (the median is printed)")
    parser.add_argument("--dress-runs", type=int, default=3, help="timed `fiton dress` runs of each look (0: skip)")
    parser.add_argument("--catalog", type=Path, default=None,
                        help="catalogue whose assets' reads are timed (default: the repository's catalog/)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.keep or tmp)
        look, write_seconds = build(folder)
        ms = bench_switch(look, args.switches)
        points = sum(s[5] * s[6] for s in GARMENTS.values())
        print(f"look with {len(GARMENTS)} garments ({points} cloth points) written in {1000 * write_seconds:.0f} ms")
        print(f"variant switch + recompose + read points: median {np.median(ms):.1f} ms, worst {ms.max():.1f} ms "
              f"over {args.switches} switches (target <= 50 ms median)")
        ms = median_ms(lambda: open_and_read(look), args.repeat)
        print(f"look open + read every mesh's points: median {ms:.1f} ms")
        bench_catalog(args.catalog or catalog_dir(), args.repeat)
        if args.dress_runs > 0:
            bench_wardrobe(folder / "wardrobe", args.dress_runs, args.switches)
        if args.keep:
            print(f"kept {look}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
