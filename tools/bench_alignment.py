"""Head-alignment benchmark with known truth: the body's own head, perturbed, put back.

Each case cuts the open body's head (the open head's vertices), turns it by a
random rotation of up to 30° about its neck centre, shifts it by up to 5 cm and
scales it by up to ±10 %, then recovers the placement with `procrustes` and
with the paper's iterative method (both weightings). Reported per method,
median and worst over the cases: rotation error (°), translation error of the
head's centre (mm), remaining neck gap (mean distance of corresponding neck
loop vertices, mm), iterations and time (ms).

Usage: python tools/bench_alignment.py [--cases N] [--seed S] [--no-scale]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd import models  # noqa: E402
from fiton_usd.assemble.align import align_paper, align_procrustes, order_loop, paper_target  # noqa: E402


def cases(n: int, seed: int, with_scale: bool):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.radians(rng.uniform(0, 30))
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        yield (Rotation.from_rotvec(axis * angle).as_matrix(), direction * rng.uniform(0, 0.05),
               rng.uniform(0.9, 1.1) if with_scale else 1.0)


def run(n: int = 50, seed: int = 7, with_scale: bool = True, methods: tuple[str, ...] | None = None) -> dict:
    """Figures per method: lists of per-case errors (see the module docstring)."""
    body, head = models.load("open-body"), models.load("open-head")
    points = body.template.astype(np.float64)
    ids = head.body_vertex_ids
    own_head = points[ids]
    head_loop = order_loop(head.neck_loop, head.template.astype(np.float64))
    body_loop = points[ids[head_loop]]  # the same ring, in body numbering
    target = paper_target(head.template.astype(np.float64), head.mirror, head_loop)
    pivot = own_head[head_loop].mean(axis=0)
    results: dict[str, dict[str, list]] = {}
    all_methods = {
        "procrustes": lambda moved: align_procrustes(moved[head_loop], body_loop),
        "paper (gaussian)": lambda moved: align_paper(moved, body_loop, target, weighting="gaussian"),
        "paper (printed)": lambda moved: align_paper(moved, body_loop, target, weighting="printed"),
    }
    if methods is not None:
        methods_all = methods
        methods = {k: v for k, v in all_methods.items() if k in methods_all}
    else:
        methods = all_methods
    for r_true, t_true, s_true in cases(n, seed, with_scale):
        moved = s_true * (own_head - pivot) @ r_true.T + pivot + t_true
        for name, method in methods.items():
            fit = method(moved)
            back = fit.apply(moved)
            r_total = fit.rotation @ r_true
            row = results.setdefault(name, {k: [] for k in ("rot_deg", "trans_mm", "gap_mm", "iters", "ms",
                                                            "converged")})
            row["rot_deg"].append(np.degrees(Rotation.from_matrix(r_total).magnitude()))
            row["trans_mm"].append(1000 * np.linalg.norm(back.mean(axis=0) - own_head.mean(axis=0)))
            row["gap_mm"].append(1000 * np.linalg.norm(back[head_loop] - body_loop, axis=1).mean())
            row["iters"].append(fit.iterations)
            row["ms"].append(1000 * fit.seconds)
            row["converged"].append(fit.converged)
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=50)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--no-scale", action="store_true", help="perturb rotation and translation only")
    args = parser.parse_args(argv)
    results = run(args.cases, args.seed, not args.no_scale)
    print(f"{args.cases} cases, rotations <= 30°, shifts <= 5 cm, scale {'±10 %' if not args.no_scale else 'none'}")
    print(f"{'method':18s} {'rot° med/max':>16s} {'trans mm med/max':>18s} {'gap mm med/max':>16s} "
          f"{'iters med':>9s} {'ms med':>8s} {'converged':>9s}")
    def mm(r, key):
        return f"{np.median(r[key]):7.3f}/{np.max(r[key]):7.3f}"

    for name, r in results.items():
        print(f"{name:18s} {mm(r, 'rot_deg'):>16s} {mm(r, 'trans_mm'):>18s} {mm(r, 'gap_mm'):>16s} "
              f"{np.median(r['iters']):9.0f} {np.median(r['ms']):8.3f} {np.mean(r['converged']):9.0%}")
    speed = np.median(results["paper (gaussian)"]["ms"]) / np.median(results["procrustes"]["ms"])
    print(f"procrustes is {speed:.0f}x faster than the paper method (gaussian weighting), medians")
    return 0


if __name__ == "__main__":
    sys.exit(main())
