"""Garment fitting benchmark: seconds per fit by method, on a held-out body (medians of repeated runs).

Prints, per catalogue garment: its vertex count, the ``surface`` fit (binding
cached: the transfer and the relax), the ``regression`` fit (when trained), one
``drape`` (the full simulation), and the same per 10k vertices. Issue 6 asks
≤ 1 s (surface, 10k vertices), ≤ 50 ms (regression) and ≤ 60 s (drape).

Usage: python tools/bench_garments.py [--garments tshirt,trousers] [--repeat 5] [--no-drape] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd.garments.body import body_of_shape  # noqa: E402
from fiton_usd.garments.fit import fit_garment, template_binding  # noqa: E402
from fiton_usd.usd.garment import catalog_dir, read_garment  # noqa: E402

#: A held-out body among one size's wearers (β₀ 0.25: 8 cm taller than the template), not a training shape.
SHAPE = np.array([0.25, -0.6, 0.4, 0.3, -0.2])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--garments", default="tshirt,trousers,dress,jacket", help="comma-separated ids")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-drape", action="store_true", help="skip the (slow) drape timing")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    body = body_of_shape(SHAPE)
    rows = {}
    for gid in args.garments.split(","):
        path = catalog_dir() / gid / f"{gid}.usda"
        if not path.exists():
            print(f"{gid}: no asset {path}; build it with `fiton garment build`", file=sys.stderr)
            return 2
        garment = read_garment(path)
        started = time.perf_counter()
        template_binding(garment)
        row = {"vertices": len(garment.mesh.points), "binding_once_s": time.perf_counter() - started}
        methods = ["surface"] + (["regression"] if garment.regression else [])
        for method in methods:
            times = [fit_garment(garment, body, method=method, fallback=False).figures["fit_seconds"]
                     for _ in range(args.repeat)]
            row[f"{method}_s"] = float(np.median(times))
        if not args.no_drape:
            row["drape_s"] = fit_garment(garment, body, method="drape").figures["fit_seconds"]
        row["surface_s_per_10k"] = row["surface_s"] * 10_000 / row["vertices"]
        rows[gid] = row
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    keys = ["vertices", "binding_once_s", "surface_s", "surface_s_per_10k", "regression_s", "drape_s"]
    print("garment fitting, seconds (medians of", args.repeat, "runs; drape: one run)")
    print(f"{'garment':12s}" + "".join(f"{k:>19s}" for k in keys))
    for gid, row in rows.items():
        cells = [f"{row[k]:19.3f}" if isinstance(row.get(k), float) else f"{row.get(k, 'n/a')!s:>19s}" for k in keys]
        print(f"{gid:12s}" + "".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
