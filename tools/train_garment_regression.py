"""Train the ``regression`` garment fit (the paper's baseline) on drapes over sampled bodies.

For each garment: the pattern is draped on the template body and on N sampled
bodies (shape coefficients ~ N(0, 1) clipped to ±2σ on the first K components);
each drape gives the least-squares per-axis scale and translation that takes the
template drape to it; a ridge regression from [1, β₁..β_K] to those six numbers
is stored in the garment asset (``fiton:garment:regression``). Drapes for
training use a coarser mesh (``--resolution``): the six numbers barely depend on it.

Usage: python tools/train_garment_regression.py [--garments tshirt,trousers] [--bodies 50]
       [--shape-dims 10] [--resolution 3.0] [--seed 7] [--jobs 2] [--catalog DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd.garments.body import body_of_shape, template_body  # noqa: E402
from fiton_usd.garments.build import drape_pattern  # noqa: E402
from fiton_usd.garments.fit import fit_scale_translation  # noqa: E402
from fiton_usd.garments.pattern import load_pattern  # noqa: E402

#: Ridge penalty on the shape coefficients (not the intercept): keeps 50 samples well conditioned.
RIDGE = 1e-3


def sample_shapes(rng: np.random.Generator, count: int, dims: int) -> np.ndarray:
    """``(count, dims)`` shape coefficients, standard normal clipped to ±2σ."""
    return np.clip(rng.standard_normal((count, dims)), -2.0, 2.0)


def bbox_centre(points: np.ndarray) -> np.ndarray:
    return 0.5 * (points.min(axis=0) + points.max(axis=0))


def _drape(args) -> np.ndarray:
    pattern_path, shape, resolution = args
    body = template_body() if shape is None else body_of_shape(shape)
    mesh, _ = drape_pattern(load_pattern(pattern_path), body, resolution_cm=resolution)
    return mesh.points


def train(pattern_path: Path, shapes: np.ndarray, resolution: float, jobs: int) -> dict:
    """The regression record of one garment (see the module docstring)."""
    tasks = [(str(pattern_path), None, resolution)] + [(str(pattern_path), s, resolution) for s in shapes]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        drapes = list(pool.map(_drape, tasks))
    template, samples = drapes[0], drapes[1:]
    centre = bbox_centre(template)
    y = np.stack([fit_scale_translation(template, d, centre) for d in samples])  # (N, 6)
    x = np.hstack([np.ones((len(shapes), 1)), shapes])
    penalty = RIDGE * np.eye(x.shape[1])
    penalty[0, 0] = 0.0
    coef = np.linalg.solve(x.T @ x + penalty, x.T @ y)
    residual = y - x @ coef
    # the per-vertex error of the six-number fit itself, on the training drapes (mm)
    fit_err = [np.median(np.linalg.norm(st[:3] * (template - centre) + centre + st[3:] - d, axis=1)) * 1000
               for st, d in zip(x @ coef, samples, strict=True)]
    return {"shape_dims": int(shapes.shape[1]), "coef": coef.tolist(), "centre": centre.tolist(),
            "bodies": int(len(shapes)), "resolution_cm": float(resolution),
            "residual_rms": np.sqrt((residual**2).mean(axis=0)).tolist(),
            "train_median_vertex_error_mm": float(np.median(fit_err))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--garments", help="comma-separated garment ids (default: every catalogue garment)")
    parser.add_argument("--bodies", type=int, default=50, help="sampled bodies per garment (>= 50 for the record)")
    parser.add_argument("--shape-dims", type=int, default=10, help="shape coefficients regressed from")
    parser.add_argument("--resolution", type=float, default=3.0, help="drape mesh edge length, cm")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--catalog", type=Path, default=ROOT / "catalog")
    args = parser.parse_args(argv)
    from fiton_usd.usd.garment import read_garment, write_garment

    ids = args.garments.split(",") if args.garments else sorted(
        p.parent.name for p in args.catalog.glob("*/*.pattern.json"))
    if not ids:
        print(f"no patterns under {args.catalog}", file=sys.stderr)
        return 2
    shapes = sample_shapes(np.random.default_rng(args.seed), args.bodies, args.shape_dims)
    for gid in ids:
        asset = args.catalog / gid / f"{gid}.usda"
        pattern = args.catalog / gid / f"{gid}.pattern.json"
        if not asset.exists() or not pattern.exists():
            print(f"{gid}: needs {pattern} and {asset} (build it with `fiton garment build`)", file=sys.stderr)
            return 2
        started = time.perf_counter()
        record = train(pattern, shapes, args.resolution, args.jobs)
        garment = read_garment(asset)
        garment.regression = record
        write_garment(garment, asset.parent)
        print(json.dumps({"garment": gid, "seconds": round(time.perf_counter() - started, 1),
                          "train_median_vertex_error_mm": round(record["train_median_vertex_error_mm"], 2),
                          "residual_rms": [round(v, 4) for v in record["residual_rms"]]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
