"""The dressed comparison on the synthetic dressed set: silhouette IoU of the dressed avatar against the person mask.

Each case of tools/synth_people.py's dressed set (cached under ``renders/eval/cache``;
never rendered again here) is built as users build it
(``fiton_usd.pipeline.build``), dressed, and rendered in the photo's camera by
``fiton_usd.pipeline.photo_match`` (``fiton compare``'s own figures): the
silhouette IoU of the render's figure (no floor) against the photo's person
mask as the detector finds it, and ΔE2000 per region (hair, face, top, bottom)
between the render and the photo. The undressed avatar is measured the same
way, as the comparison the paper made before looks existed, and so is the case's
true look through its true camera: the ceiling of the figures (what the
detector's mask and our studio lights against the photo's leave of a perfect
reconstruction).

``--outfit photo`` (the default) is ``fiton build --dress``'s outfit: the build
reads it from the photo (``BuildRequest(dress=True)``) and the avatar is dressed
in the garments read, tinted with the photo's colours, as the photo-matched
look's default outfit selects them (``pipeline._outfit_selection``). Only those
garments are fitted, without pose correctives (the photo clip is what is
measured): ``pipeline.dress_build`` fits the whole catalogue, minutes a case.
``--outfit truth`` dresses the avatar in the case's true outfit, tinted with the
true fabric colours: the figure without the outfit reading's errors.

Writes ``dressed_compare.md`` and ``dressed_compare.json`` into ``--out``, prints
the table, exits 1 when the median dressed IoU misses the issue's 0.90.

Usage: python tools/eval_dressed.py [--cases N] [--seed S] [--outfit truth|photo] [--out DIR] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import synth_people  # noqa: E402

#: The issue's figure: the dressed silhouette IoU against the person mask, median over the set.
TARGET_IOU = 0.90
#: The renders in the photo's camera: their longer side (pixels) and samples per pixel (denoised).
SIDE_PX, SPP = 384, 8
REGIONS = ("hair", "face", "top", "bottom")


def _colours(truth: dict) -> dict[str, tuple[float, ...]]:
    """Garment id → the case's true fabric colour (linear RGB), from its material prim paths."""
    out = {}
    for path, colour in (truth.get("fabrics") or {}).items():
        parts = path.split("/")
        if "Garments" in parts and len(parts) > parts.index("Garments") + 2:
            out[parts[parts.index("Garments") + 2]] = tuple(float(c) for c in colour)
    return out


def truth_row(truth: dict, folder: Path) -> dict:
    """The true look's figures: rendered by ``photo_match`` through the true camera (the figures' ceiling)."""
    from fiton_usd.pipeline import photo_match

    camera = {k: truth["camera"][k] for k in ("K", "R", "t", "width", "height")}
    look = folder / "look" / f"{truth['name']}.usda"
    true = photo_match(look, camera, folder / truth["photo"], side=SIDE_PX, spp=SPP)
    return {"iou_truth": true["silhouette_iou"],
            **{f"de_{r}_truth": (true["delta_e2000"] or {}).get(r) for r in REGIONS}}


def score_case(index: int, seed: int, cache: Path, outfit: str) -> dict:
    """One case's row: dressed and undressed IoU, ΔE per region, seconds."""
    from fiton_usd import models
    from fiton_usd.pipeline import BuildRequest, DressRequest, build, dress, photo_match, write_build

    t0 = time.perf_counter()
    body, head = models.load("open-body"), models.load("open-head")
    folder = synth_people.case_folder(cache, "dressed", seed, index)
    truth = synth_people.dressed_case(index, seed=seed, cache=cache, models_=(body, head))
    photo = folder / truth["photo"]
    name = truth["name"]
    result = build(BuildRequest(photo=photo, name=name, **({"dress": True} if outfit == "photo" else {})))
    build_s = time.perf_counter() - t0
    row = {"case": name, "outfit_true": "+".join(truth["outfit"])}
    with tempfile.TemporaryDirectory() as scratch:
        root = write_build(result, Path(scratch) / name)
        t1 = time.perf_counter()
        if outfit == "photo":
            from fiton_usd.pipeline import _outfit_selection
            from fiton_usd.usd.garment import list_garments

            default, colours = _outfit_selection(result.report["outfit"], list_garments())
            worn = tuple(g for g in default.values() if g != "none")
            dressed = None if not worn else dress(DressRequest(avatar=Path(root), garments=worn,
                                         out=Path(root).parent / f"{name}.look.usda", name=name,
                                         default={s: g for s, g in default.items() if g != "none"},
                                         colours={g: colours[g] for g in worn if g in colours},
                                         pose_correctives=False))
        else:
            dressed = dress(DressRequest(avatar=Path(root), garments=tuple(truth["outfit"]),
                                         out=Path(root).parent / f"{name}.look.usda", name=f"{name}Look",
                                         colours=_colours(truth), pose_correctives=False))
        dress_s = time.perf_counter() - t1
        camera = result.report["camera"]
        bare = photo_match(root, camera, photo, side=SIDE_PX, spp=SPP)
        if dressed is None:  # the photo read no garment: the look is the avatar itself
            row["outfit"], ours = "none", bare
        else:
            row["outfit"] = "+".join(v for v in dressed.default.values() if v != "none")
            ours = photo_match(dressed.look, camera, photo, side=SIDE_PX, spp=SPP)
    row["iou_dressed"] = ours["silhouette_iou"]
    row["iou_undressed"] = bare["silhouette_iou"]
    for region in REGIONS:
        row[f"de_{region}"] = (ours["delta_e2000"] or {}).get(region)
        row[f"de_{region}_undressed"] = (bare["delta_e2000"] or {}).get(region)
    row |= truth_row(truth, folder)
    row |= {"build_s": build_s, "dress_s": dress_s, "case_s": time.perf_counter() - t0}
    return row


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "n/a"
    return v if isinstance(v, str) else (f"{v:.3f}" if abs(v) < 1 else f"{v:.1f}")


def _median(rows: list[dict], key: str) -> float:
    values = [r[key] for r in rows if r.get(key) is not None]
    return float(np.median(values)) if values else float("nan")


COLUMNS = ["case", "outfit_true", "outfit", "iou_dressed", "iou_undressed", "iou_truth", "de_hair", "de_face",
           "de_top", "de_bottom", "de_top_undressed", "de_bottom_undressed", "de_top_truth", "de_bottom_truth",
           "build_s", "dress_s"]


def report(rows: list[dict], *, seed: int, outfit: str, seconds: float) -> tuple[list[str], float, bool]:
    """The markdown report's lines, the median dressed IoU and whether it meets the target."""
    iou = _median(rows, "iou_dressed")
    met = iou >= TARGET_IOU
    lines = ["# Dressed comparison", "",
             f"{len(rows)} cases of the dressed set (seed {seed}), outfit: {outfit}; each rendered in "
             f"the photo's camera ({SIDE_PX} px, {SPP} spp, denoised) by fiton_usd.pipeline.photo_match.", "",
             "| figure | value | target | met |", "| --- | --- | --- | --- |",
             f"| dressed silhouette IoU, median | {iou:.3f} | ≥ {TARGET_IOU} | {'yes' if met else 'no'} |",
             f"| undressed silhouette IoU, median | {_median(rows, 'iou_undressed'):.3f} | | |",
             f"| the true look's silhouette IoU, median (the ceiling) | {_median(rows, 'iou_truth'):.3f} | | |"]
    for region in REGIONS:
        lines.append(f"| ΔE2000 {region}, median: dressed / undressed / true look | "
                     f"{_fmt(_median(rows, f'de_{region}'))} / {_fmt(_median(rows, f'de_{region}_undressed'))} / "
                     f"{_fmt(_median(rows, f'de_{region}_truth'))} | | |")
    lines += ["", f"Total {seconds:.0f} s ({_median(rows, 'case_s'):.0f} s a case median: "
              f"build {_median(rows, 'build_s'):.0f} s, dress {_median(rows, 'dress_s'):.0f} s).", "",
              "| " + " | ".join(COLUMNS) + " |", "|" + " --- |" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in COLUMNS) + " |" for r in rows]
    return lines, iou, met


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=40, help="dressed cases, from the first (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=11, help="the set's seed (default: %(default)s)")
    parser.add_argument("--outfit", choices=("photo", "truth"), default="photo",
                        help="the outfit the build reads from the photo (fiton build --dress's), or the case's "
                             "true one (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=ROOT / "renders" / "eval", help="report folder")
    parser.add_argument("--cache", type=Path, default=synth_people.CACHE, help="rendered cases (never re-rendered)")
    args = parser.parse_args(argv)
    if not 1 <= args.cases <= 40:
        parser.error(f"--cases {args.cases}: give 1 to 40")
    logging.basicConfig(level=logging.ERROR)
    missing = [i for i in range(args.cases)
               if not (synth_people.case_folder(args.cache, "dressed", args.seed, i) / "truth.json").is_file()]
    if missing:
        print(f"cases {missing[:5]}… are not cached under {args.cache}: run tools/eval_photo.py first "
              "(it renders them; this evaluation never does)", file=sys.stderr)
        return 2
    started = time.perf_counter()
    rows = []
    for i in range(args.cases):
        row = score_case(i, args.seed, args.cache, args.outfit)
        rows.append(row)
        print(f"dressed {i:3d} ({row['case_s']:5.1f} s): " + ", ".join(f"{k} {_fmt(row.get(k))}"
                                                                     for k in COLUMNS[1:]), flush=True)
    lines, iou, met = report(rows, seed=args.seed, outfit=args.outfit, seconds=time.perf_counter() - started)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "dressed_compare.md").write_text("\n".join(lines) + "\n")
    (args.out / "dressed_compare.json").write_text(json.dumps(rows, indent=1) + "\n")
    print("\n".join(lines))
    if not met:
        print(f"target missed: dressed silhouette IoU median {iou:.3f} < {TARGET_IOU}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
