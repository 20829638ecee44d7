"""Evaluation of garment fitting: ``surface`` and ``regression`` against ``drape`` on held-out bodies.

For every catalogue garment and N held-out shapes (not the training seed), the
pattern is draped on the body (the reference), then fitted by the faster
methods. The shapes are those of one size's wearers (``--population wearers``,
``body.sample_wearer_shapes``: stature spread like adults', about 10 cm) or of
the whole shape space (``shape-space``: every coefficient N(0, 1), which for
open-body's stature means 1.1–2.4 m bodies in one garment size).

Reported per method (``--uncorrected`` adds the surface fit without the garment's learned
correction, for comparison): per-vertex error against the drape (mm,
median and 95th percentile), the share of garment vertices more than 1 mm inside
the body at rest, the same share during the test motion (the ``arms_raise``
clip, garment skinned by its transferred weights; before and after the push-out
of ``skinning.push_out_layers``), and seconds per fit.

Writes ``renders/eval/garments.md`` (a markdown table) and prints it; exits 1
when a target of issue 6 is missed (surface: median ≤ 10 mm, ≤ 0.5 % inside at
rest, ≤ 2 % during the motion, ≤ 1 s; drape ≤ 60 s; regression ≤ 50 ms).

Usage: python tools/eval_garments.py [--garments tshirt,skirt] [--shapes 5] [--seed 2027] [--frames 6]
       [--population wearers|shape-space] [--uncorrected] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _drapes import drape  # noqa: E402

from fiton_usd.assemble.clips import standard_clips  # noqa: E402
from fiton_usd.garments.body import SHAPE_LIMIT, body_of_shape, sample_wearer_shapes  # noqa: E402
from fiton_usd.garments.collision import BodyCollider  # noqa: E402
from fiton_usd.garments.fit import INSIDE_DEPTH, fit_garment, inside_fraction  # noqa: E402
from fiton_usd.garments.skinning import linear_blend_skin, pose_body, push_out_layers  # noqa: E402
from fiton_usd.usd.garment import read_garment  # noqa: E402

POPULATIONS = ("wearers", "shape-space")
#: The row of ``--uncorrected``: the surface fit without the garment's learned correction (not a target).
UNCORRECTED = "surface-uncorrected"
TARGETS = {"surface_median_mm": 10.0, "surface_inside_rest_pct": 0.5, "surface_inside_motion_pct": 2.0,
           "surface_seconds": 1.0, "drape_seconds": 60.0, "regression_seconds": 0.05}


def motion_inside(fitted, body, frames: int) -> tuple[float, float]:
    """Worst share (%) of garment vertices > 1 mm inside the posed body over the clip, before / after push-out."""
    clip = standard_clips(body.joint_names, body.parents, body.rest_joints)["arms_raise"]
    picks = np.linspace(0, len(clip.times) - 1, frames).round().astype(int)
    before, after = 0.0, 0.0
    collider = None
    for k in picks:
        posed_body, transforms = pose_body(body, clip.pose[k], clip.translation[k])
        posed = linear_blend_skin(fitted.points, fitted.joint_indices, fitted.joint_weights, transforms)
        if collider is None:
            collider = BodyCollider(posed_body, body.triangles)
        else:
            collider.update(posed_body)
        before = max(before, 100 * inside_fraction(posed, collider))
        (pushed,) = push_out_layers([(posed, fitted.garment.mesh.triangles)], posed_body, body.triangles)
        after = max(after, 100 * inside_fraction(pushed, collider))
    return before, after


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--garments", help="comma-separated ids (default: every catalogue garment)")
    parser.add_argument("--shapes", type=int, default=5, help="held-out shapes per garment (>= 5 for the record)")
    parser.add_argument("--seed", type=int, default=2027, help="not the training seed")
    parser.add_argument("--uncorrected", action="store_true",
                        help=f"also the surface fit without its learned correction ({UNCORRECTED!r} rows)")
    parser.add_argument("--cache", type=Path, help="reuse reference drapes kept here (tools/_drapes.py); "
                        "their time is then not measured")
    parser.add_argument("--population", choices=POPULATIONS, default="wearers",
                        help="the bodies sampled (see the module docstring)")
    parser.add_argument("--frames", type=int, default=6, help="frames of the test motion checked")
    parser.add_argument("--catalog", type=Path, default=ROOT / "catalog")
    parser.add_argument("--out", type=Path, help="default: renders/eval/garments.md (garments-shape-space.md)")
    args = parser.parse_args(argv)
    if args.out is None:
        suffix = "" if args.population == "wearers" else f"-{args.population}"
        args.out = ROOT / "renders" / "eval" / f"garments{suffix}.md"

    assets = sorted(args.catalog.glob("*/*.usda"))
    ids = args.garments.split(",") if args.garments else [a.stem for a in assets if a.stem == a.parent.name]
    rng = np.random.default_rng(args.seed)
    if args.population == "wearers":
        shapes = sample_wearer_shapes(rng, args.shapes)
    else:
        shapes = np.clip(rng.standard_normal((args.shapes, 10)), -SHAPE_LIMIT, SHAPE_LIMIT)
    rows, summary = [], {}
    for gid in ids:
        path = args.catalog / gid / f"{gid}.usda"
        if not path.exists():
            print(f"{gid}: no asset {path}; build it with `fiton garment build`", file=sys.stderr)
            return 2
        garment = read_garment(path)
        methods = ["surface"] + (["regression"] if garment.regression else [])
        if args.uncorrected and garment.correction is not None:
            methods.append(UNCORRECTED)
        per = {m: {"err": [], "p95": [], "rest": [], "motion": [], "motion_pushed": [], "s": []} for m in methods}
        drape_s = []
        for shape in shapes:
            body = body_of_shape(shape)
            reference, seconds = drape(garment.pattern, shape, garment.resolution_cm, args.cache)
            if len(reference) != len(garment.mesh.points):
                print(f"{gid}: its pattern no longer meshes to the asset's points; rebuild it with "
                      "`fiton garment build`", file=sys.stderr)
                return 1
            if seconds is not None:
                drape_s.append(seconds)
            for m in methods:
                if m == UNCORRECTED:
                    fitted = fit_garment(replace(garment, correction=None), body, method="surface", fallback=False)
                else:
                    fitted = fit_garment(garment, body, method=m, fallback=False)
                d = np.linalg.norm(fitted.points.astype(np.float64) - reference, axis=1) * 1000
                per[m]["err"].append(np.median(d))
                per[m]["p95"].append(np.percentile(d, 95))
                per[m]["rest"].append(100 * fitted.figures["inside_share"])
                before, after = motion_inside(fitted, body, args.frames)
                per[m]["motion"].append(before)
                per[m]["motion_pushed"].append(after)
                per[m]["s"].append(fitted.figures["fit_seconds"])
        for m in methods:
            f = {k: float(np.median(v)) for k, v in per[m].items()}
            rows.append((gid, m, len(garment.mesh.points), f["err"], f["p95"], f["rest"], f["motion"],
                         f["motion_pushed"], f["s"]))
            summary[f"{gid}/{m}"] = f
        summary[f"{gid}/drape_seconds"] = float(np.median(drape_s)) if drape_s else float("nan")
        rows.append((gid, "drape", len(garment.mesh.points), 0.0, 0.0, float("nan"), float("nan"), float("nan"),
                     summary[f"{gid}/drape_seconds"]))
    lines = [f"Garment fitting against `drape`, {args.shapes} held-out shapes per garment ({args.population}, "
             f"seed {args.seed}; medians over shapes; "
             f"inside: share of vertices > {INSIDE_DEPTH * 1000:.0f} mm inside the body)", "",
             "| garment | method | vertices | error median mm | error p95 mm | inside rest % | inside motion % "
             "| after push-out % | seconds |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r[0], r[1], str(r[2])] + ["n/a" if np.isnan(v) else f"{v:.2f}" for v in r[3:]]
        lines.append("| " + " | ".join(cells) + " |")
    missed = []
    surf = [v for k, v in summary.items() if k.endswith("/surface")]
    checks = {
        "surface_median_mm": max((s["err"] for s in surf), default=0.0),
        "surface_inside_rest_pct": max((s["rest"] for s in surf), default=0.0),
        "surface_inside_motion_pct": max((s["motion_pushed"] for s in surf), default=0.0),
        "surface_seconds": max((s["s"] for s in surf), default=0.0),
        "drape_seconds": max((v for k, v in summary.items() if k.endswith("/drape_seconds") and not np.isnan(v)),
                             default=float("nan")),
        "regression_seconds": max((v["s"] for k, v in summary.items() if k.endswith("/regression")), default=0.0),
    }
    lines += ["", "| figure (worst garment) | value | target | met |", "|---|---|---|---|"]
    for name, value in checks.items():
        if np.isnan(value):  # every drape came from --cache
            lines.append(f"| {name} | not measured (cached) | ≤ {TARGETS[name]} | n/a |")
            continue
        ok = value <= TARGETS[name]
        missed += [] if ok else [name]
        lines.append(f"| {name} | {value:.3f} | ≤ {TARGETS[name]} | {'yes' if ok else 'NO'} |")
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    (args.out.with_suffix(".json")).write_text(json.dumps({"figures": summary, "checks": checks}, indent=1))
    print(text)
    print(f"wrote {args.out}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
