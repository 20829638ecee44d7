"""Benchmark the cloth simulator and body collider: prints median seconds per case.

Cases: 10k signed-distance queries against the open-body template; a square cloth of
``--side``² vertices dropped over a sphere (system build, one step, the whole drape to rest);
a 20-step relax of that drape onto a grown sphere; a sewn tube of cloth (a skirt) around the
open-body template's hips, held at the waist while it settles.

Usage: ``python tools/bench_cloth.py [--side 100] [--repeat 3] [--json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from fiton_usd.garments import ClothMesh, Fabric
from fiton_usd.garments.collision import BodyCollider
from fiton_usd.garments.sim import ClothState, ClothSystem, SimSettings, relax, simulate, step


def square_cloth(side: int, size: float, y: float) -> ClothMesh:
    """A flat square of ``side × side`` vertices in the xz-plane at height ``y``, one panel."""
    u = np.linspace(0.0, size, side)
    gx, gz = np.meshgrid(u, u, indexing="ij")
    points = np.stack([gx.ravel() - size / 2, np.full(side * side, y), gz.ravel() - size / 2], axis=1)
    idx = np.arange(side * side).reshape(side, side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, d, b], 1), np.stack([b, d, c], 1)])
    rest_xy = np.stack([gx.ravel(), gz.ravel()], axis=1)[triangles]
    return ClothMesh(points=points, triangles=triangles, rest_xy=rest_xy,
                     face_panel=np.zeros(len(triangles), dtype=np.int64), panel_names=("square",))


def tube_cloth(around: int, tall: int, radius: float, y_low: float, y_high: float, z: float) -> ClothMesh:
    """A rectangle wrapped into a vertical cylinder, its two side edges sewn; the top row is ``waist``."""
    circumference = 2 * np.pi * radius
    s = np.linspace(0.0, circumference, around)  # first and last columns coincide after wrapping: the seam
    h = np.linspace(0.0, y_high - y_low, tall)
    gs, gh = np.meshgrid(s, h, indexing="ij")
    angle = gs.ravel() / radius
    points = np.stack([radius * np.sin(angle), y_low + gh.ravel(), z + radius * np.cos(angle)], axis=1)
    points[(around - 1) * tall:] += 0.004 * np.stack([np.cos(angle), 0 * angle, -np.sin(angle)], 1)[
        (around - 1) * tall:]  # the panel's two ends overlap a little before they are sewn
    idx = np.arange(around * tall).reshape(around, tall)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, d], 1), np.stack([b, c, d], 1)])  # outward-facing
    rest_xy = np.stack([gs.ravel(), gh.ravel()], axis=1)[triangles]
    seams = np.stack([idx[0], idx[-1]], axis=1)
    return ClothMesh(points=points, triangles=triangles, rest_xy=rest_xy,
                     face_panel=np.zeros(len(triangles), dtype=np.int64), panel_names=("skirt",), seams=seams,
                     attachments={"waist": idx[:, -1]})


def _sphere(radius: float) -> BodyCollider:
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    return BodyCollider(np.asarray(mesh.vertices), np.asarray(mesh.faces))


def _median(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), out


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--side", type=int, default=100, help="vertices along a side of the square cloth")
    parser.add_argument("--repeat", type=int, default=3, help="runs of the quick cases (medians)")
    parser.add_argument("--skip-body", action="store_true", help="skip the open-body cases")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.side < 3 or args.repeat < 1:
        print(f"--side must be >= 3 and --repeat >= 1, got {args.side} and {args.repeat}", file=sys.stderr)
        return 2
    fabric = Fabric()
    figures: dict[str, object] = {}

    # square over a sphere
    cloth = square_cloth(args.side, 1.2, 0.35)
    figures["square_vertices"] = len(cloth.points)
    figures["system_build_s"], system = _median(lambda: ClothSystem(cloth, fabric), args.repeat)
    ball = _sphere(0.3)
    settings = SimSettings()
    state = ClothState(cloth.points.copy(), np.zeros_like(cloth.points))
    figures["step_s"], _ = _median(lambda: step(state, system, ball, settings), args.repeat)
    drape = simulate(cloth, fabric, ball, settings, system=system)
    figures.update(square_drape_s=drape.seconds, square_drape_steps=drape.steps,
                   square_drape_converged=drape.converged, square_drape_penetrations=drape.penetrations)
    grown = _sphere(0.31)
    figures["relax20_s"], relaxed = _median(lambda: relax(drape.points, cloth, fabric, grown, steps=20,
                                                          system=system), args.repeat)
    figures["relax20_penetrations"] = relaxed.penetrations

    if not args.skip_body:
        from fiton_usd.models import load

        model = load("open-body")
        vertices = np.asarray(model.forward(shape=None).vertices, dtype=np.float64)
        faces = np.asarray(model.faces)
        body = BodyCollider(vertices, faces)
        queries = vertices[np.random.default_rng(0).integers(0, len(vertices), 10_000)]
        queries = queries + np.random.default_rng(1).normal(scale=0.02, size=queries.shape)
        figures["body_triangles"] = len(faces)
        figures["query10k_s"], _ = _median(lambda: body.signed_distance(queries), max(args.repeat, 5))
        figures["collider_update_s"], _ = _median(lambda: body.update(vertices), args.repeat)
        skirt = tube_cloth(120, 45, 0.21, 0.62, 1.02, 0.02)
        figures["skirt_vertices"] = len(skirt.points)
        result = simulate(skirt, fabric, body, SimSettings(max_steps=300))
        figures.update(skirt_drape_s=result.seconds, skirt_drape_steps=result.steps,
                       skirt_converged=result.converged, skirt_penetrations=result.penetrations,
                       skirt_seam_gap_max_m=float(np.linalg.norm(np.subtract(*result.points[skirt.seams.T]),
                                                                 axis=1).max()))

    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        for key, value in figures.items():
            print(f"{key:28s} {value:.4g}" if isinstance(value, float) else f"{key:28s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
