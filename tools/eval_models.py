"""Evaluation of the open models: the figures behind the foundation's accuracy claims.

Prints, for held-out adult phenotypes, the error of phenotype → shape
coefficients → vertices against MakeHuman's direct macro-target evaluation; the
explained variance of the shape and identity spaces; the template's mirror
symmetry; and the height range the shape space spans at ±1σ and ±2σ.

Usage: python tools/eval_models.py [--samples N] [--seed S] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd import geometry, models  # noqa: E402
from fiton_usd.models.phenotype import sample_adult_phenotypes  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=500, help="held-out phenotypes")
    parser.add_argument("--seed", type=int, default=2026, help="not the derivation's seed")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    body, head = models.load("open-body"), models.load("open-head")
    ph = sample_adult_phenotypes(np.random.default_rng(args.seed), args.samples)
    errors = []
    for i in range(0, len(ph), 50):
        chunk = ph[i:i + 50]
        via = body.forward(shape=body.phenotype_to_shape(chunk), dtype=np.float64).vertices
        errors.append(np.linalg.norm(via - body.evaluate_phenotype(chunk), axis=-1))
    err_mm = np.concatenate(errors) * 1000
    per_body_max = err_mm.max(axis=1)
    t = body.template.astype(np.float64)
    sym = np.linalg.norm(t[body.mirror] * [-1, 1, 1] - t, axis=1).max() * 1000
    heights = {}
    for sigma in (1.0, 2.0):
        hs = []
        for k in range(body.num_shape):
            for sign in (-1, 1):
                beta = np.zeros(body.num_shape)
                beta[k] = sign * sigma
                hs.append(geometry.height(body.forward(shape=beta).vertices))
        heights[f"{sigma:.0f}sigma"] = [round(min(hs), 3), round(max(hs), 3)]
    ev = body.data.extras["shape_explained_variance"]
    figures = {
        "phenotype_roundtrip_median_mm": float(np.median(err_mm)),
        "phenotype_roundtrip_p99_mm": float(np.percentile(err_mm, 99)),
        "phenotype_roundtrip_max_mm": float(err_mm.max()),
        "phenotype_roundtrip_worst_body_median_mm": float(np.median(per_body_max)),
        "shape_explained_variance_16": float(ev[:16].sum()),
        "shape_explained_variance_all": float(ev.sum()),
        "identity_explained_variance": float(head.data.extras["identity_explained_variance"].sum()),
        "template_mirror_error_max_mm": float(sym),
        "height_range_m": heights,
        "samples": args.samples,
    }
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for k, v in figures.items():
            print(f"{k:42s} {v:.6g}" if isinstance(v, float) else f"{k:42s} {v}")
    ok = figures["phenotype_roundtrip_median_mm"] <= 2 and figures["phenotype_roundtrip_max_mm"] <= 10
    print("targets (median <= 2 mm, max <= 10 mm):", "met" if ok else "MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
