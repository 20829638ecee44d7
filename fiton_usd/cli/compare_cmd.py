"""``fiton compare``: our avatar beside a PIFu-style reconstruction of the same photo (the paper's comparison)."""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path

from ..constants import SAMPLES_PER_PIXEL, TURNTABLE_FRAMES
from ..errors import InputError
from ._args import add_force, bounded, image_size, range_text, subcommand

log = logging.getLogger(__name__)

HELP = "render an avatar beside a PIFu-style mesh of the same photo, with silhouette and mesh figures"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "compare", HELP)
    p.add_argument("--avatar", required=True, metavar="STAGE", help="an avatar written by `fiton build` "
                   "(its fit.json gives the photo's camera)")
    p.add_argument("--fit", metavar="FIT.json", help="the avatar's fit report (default: fit.json beside STAGE; "
                   "give it for a usdz packaged elsewhere)")
    p.add_argument("--other", required=True, metavar="MESH", help="the other reconstruction (OBJ/PLY, PIFu frame)")
    p.add_argument("--photo", required=True, metavar="PHOTO", help="the photo both were made from")
    p.add_argument("--mask", metavar="FILE", help="the person mask (default: the detector's)")
    p.add_argument("--turntable", type=bounded(int, max(1, TURNTABLE_FRAMES[0]), TURNTABLE_FRAMES[1], "frames",
                                               example=4), default=4, metavar="N",
                   help=f"orbit frames of each, {range_text(max(1, TURNTABLE_FRAMES[0]), TURNTABLE_FRAMES[1])}")
    p.add_argument("--size", type=image_size, default=(384, 512), metavar="WxH", help="size of each image")
    p.add_argument("--spp", type=bounded(int, *SAMPLES_PER_PIXEL, "samples per pixel", example=16), default=16,
                   help=f"samples per pixel (denoised), {range_text(*SAMPLES_PER_PIXEL)}")
    p.add_argument("--out", required=True, help="output folder")
    add_force(p, "the --out folder")
    return p


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from .._atomic import atomic_directory, check_output_folder
    from ..capture import observe
    from ..capture.masks import mask_iou
    from ..geometry import weld_by_position
    from ..imageio import srgb_to_linear, write_image
    from ..render._mitsuba import load_mitsuba
    from ..render.camera import Camera, frame_bounds
    from ..render.compare import load_other_mesh, mesh_figures, pifu_to_world
    from ..render.raster import silhouette
    from ..render.render import contact_sheet, denoise, render_frames
    from ..render.scene import RenderMesh, SurfaceMaterial, mitsuba_scene, read_stage
    from ..usd.avatar import vertex_normals
    from ..usd.stage import prepare_stage

    out = Path(args.out)
    policy = {"kind": "comparison", "force": args.force,
              "inputs": [args.avatar, args.other, args.photo, args.mask, args.fit]}
    check_output_folder(out, **policy)  # before any work
    stage_path = Path(args.avatar)
    report = Path(args.fit) if args.fit else stage_path.parent / "fit.json"
    if not report.is_file():
        raise InputError(f"{report} is missing: fiton compare needs an avatar written by `fiton build` "
                         "(its fit.json beside the stage, or given with --fit)")
    fit = json.loads(report.read_text())
    camera = fit["camera"]
    stage = prepare_stage(stage_path)
    variants = stage.GetDefaultPrim().GetVariantSet("clip")
    if "photo" in variants.GetVariantNames():
        stage = prepare_stage(stage_path, clip="photo")
    ours = read_stage(stage, None)
    r, t = np.asarray(camera["R"]), np.asarray(camera["t"])
    skin = max(ours, key=lambda m: len(m.points))
    depth = float(np.median((skin.points @ r.T + t)[:, 2]))
    vertices, faces, colors = load_other_mesh(args.other)
    placed = pifu_to_world(vertices, camera, depth)
    other = RenderMesh(path="/Other", points=placed.astype(np.float32), triangles=faces.astype(np.uint32),
                       normals=vertex_normals(placed, faces), uv=None,
                       material=SurfaceMaterial(diffuse=(0.5, 0.5, 0.5), vertex_colors=colors is not None),
                       colors=None if colors is None else srgb_to_linear(colors))
    # figures: silhouettes against the photo's mask, and mesh health
    obs_mask = observe(args.photo, mask=args.mask).mask if args.mask is None else None
    if args.mask is not None:
        from ..capture.masks import read_mask

        obs_mask = read_mask(args.mask, (camera["height"], camera["width"]))
    photo_cam = Camera.from_opencv(camera["K"], camera["R"], camera["t"], camera["width"], camera["height"])
    figures = {}
    for label, meshes in (("fiton", ours), ("other", [other])):
        sil = np.zeros((camera["height"], camera["width"]), bool)
        for m in meshes:
            sil |= silhouette(m.points, m.triangles.astype(np.int64), photo_cam)
        if label == "fiton":  # render meshes are split at UV seams: weld them back for the topology figures
            welded, welded_faces, _ = weld_by_position(skin.points, skin.triangles.astype(np.int64))
            health = mesh_figures(welded, welded_faces)
        else:
            health = mesh_figures(placed, faces)
        figures[label] = {"silhouette_iou": None if obs_mask is None else mask_iou(sil, obs_mask), **health}
    # renders: the same camera, lights and orbit for both
    mi = load_mitsuba()
    lo = np.minimum(np.min([m.points.min(0) for m in ours], axis=0), placed.min(0))
    hi = np.maximum(np.max([m.points.max(0) for m in ours], axis=0), placed.max(0))
    w, h = args.size
    cam = frame_bounds(lo, hi, width=w, height=h)
    centre = 0.5 * (lo + hi)
    n = max(1, args.turntable)
    cams = [cam.orbit(2 * math.pi * k / n, centre) for k in range(n)]
    rows = {}
    for label, meshes in (("fiton", ours), ("other", [other])):
        scene = mi.load_dict(mitsuba_scene(mi, meshes, cam, spp=args.spp, aovs=True))
        frames = []
        for rgba, albedo, normal, _ in render_frames(mi, scene, cams, spp=args.spp, aovs=True):
            from ..imageio import linear_to_srgb

            frames.append(linear_to_srgb(denoise(rgba[..., :3], albedo, normal) + (1 - rgba[..., 3:4]) * 0.2))
        rows[label] = frames
    with atomic_directory(out, **policy) as tmp:
        pairs = [np.concatenate([a, b], axis=1) for a, b in zip(rows["fiton"], rows["other"], strict=True)]
        for k, pair in enumerate(pairs):
            write_image(tmp / f"compare_{k:04d}.png", pair)
        write_image(tmp / "compare_sheet.png", contact_sheet(pairs, columns=min(2, len(pairs))))
        (tmp / "figures.json").write_text(json.dumps(figures, indent=2) + "\n")
    for label, fig in figures.items():
        iou = "n/a" if fig["silhouette_iou"] is None else f"{fig['silhouette_iou']:.3f}"
        print(f"{label:6s} silhouette IoU {iou}, components {fig['components']}, holes {fig['holes']}, "
              f"non-manifold edges {fig['non_manifold_edges']}")
    print(f"wrote {out}/compare_sheet.png and figures.json")
    return 0
