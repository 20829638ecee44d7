"""Benchmarks of the model layer: load time, forward for one body and a batch, file sizes.

Prints medians over repeated runs (these are shared 2-core machines: read the
figures as medians and ratios from one run, not as absolute truths). Exit 0.

Usage: python tools/bench_models.py [--repeat N] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd import models  # noqa: E402
from fiton_usd.models._io import model_file  # noqa: E402

TARGETS_MS = {"load open-body": 200.0, "forward open-body x1": 2.0, "forward open-body x100": 40.0}
SIZE_TARGET_MB = 30.0


def median_ms(fn, repeat: int) -> float:
    fn()  # warm caches (and JIT-free numpy paths)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1000.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=30, help="timed runs per figure")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(0)
    body = models.load("open-body")
    head = models.load("open-head")
    one_shape, one_pose = rng.normal(size=32), rng.normal(scale=0.2, size=(53, 3))
    shapes, poses = rng.normal(size=(100, 32)), rng.normal(scale=0.2, size=(100, 53, 3))
    expr = rng.uniform(0, 1, size=52)
    figures = {
        "load open-body": median_ms(lambda: models.load("open-body"), max(5, args.repeat // 3)),
        "load open-head": median_ms(lambda: models.load("open-head"), max(5, args.repeat // 3)),
        "forward open-body x1": median_ms(lambda: body.forward(one_shape, one_pose), args.repeat * 5),
        "forward open-body x1 float64": median_ms(
            lambda: body.forward(one_shape, one_pose, dtype=np.float64), args.repeat * 5),
        "forward open-body x100": median_ms(lambda: body.forward(shapes, poses), args.repeat),
        "forward open-head x1 (expression)": median_ms(
            lambda: head.forward(expression=expr), args.repeat * 5),
        "phenotype_to_shape x100": median_ms(
            lambda: body.phenotype_to_shape(np.tile([0.5] * 6 + [1 / 3] * 3, (100, 1))), args.repeat),
    }
    sizes = {p.name: p.stat().st_size for p in sorted(model_file("").glob("*.npz"))}
    total_mb = sum(sizes.values()) / 2**20
    if args.json:
        print(json.dumps({"median_ms": figures, "file_bytes": sizes, "total_mb": total_mb}, indent=2))
        return 0
    print(f"{'figure':38s} {'median':>10s} {'target':>10s}")
    for name, ms in figures.items():
        target = TARGETS_MS.get(name)
        mark = "" if target is None else ("  ok" if ms <= target else "  MISSED")
        print(f"{name:38s} {ms:8.2f}ms {'' if target is None else f'{target:8.1f}ms'}{mark}")
    for name, size in sizes.items():
        print(f"file {name:33s} {size / 2**20:8.2f}MB")
    mark = "  ok" if total_mb <= SIZE_TARGET_MB else "  MISSED"
    print(f"{'model files together':38s} {total_mb:8.2f}MB {SIZE_TARGET_MB:8.1f}MB{mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
