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


#: What ``fit.json``'s ``camera`` holds, for messages.
_FIT_CAMERA = "'camera' with K (3x3), R (3x3), t (3 numbers), width and height (positive integers)"


def read_fit_camera(report: Path) -> dict:
    """The photo's OpenCV camera from the fit report ``fiton build`` wrote.

    Raises:
        InputError: the file is not JSON, or holds no camera of the expected shape; the message
            names the file and what is missing.
    """
    import numpy as np

    from ..jsonfile import read_json

    fix = "it must be the fit.json `fiton build` wrote beside the avatar (give it with --fit)"
    fit = read_json(report, "fit report", fix)

    def bad(what: str) -> InputError:
        return InputError(f"fit report {str(report)!r}: {what}; {fix}, holding {_FIT_CAMERA}")

    if not isinstance(fit, dict):
        raise bad(f"holds a JSON {type(fit).__name__}, not an object")
    camera = fit.get("camera")
    if not isinstance(camera, dict):
        raise bad("has no 'camera' object" if camera is None else f"'camera' is a {type(camera).__name__}")
    for key, shape in (("K", (3, 3)), ("R", (3, 3)), ("t", (3,))):
        if key not in camera:
            raise bad(f"'camera' has no {key!r}")
        try:
            value = np.asarray(camera[key], dtype=np.float64)
        except (TypeError, ValueError):
            value = None
        if value is None or value.shape != shape or not np.isfinite(value).all():
            raise bad(f"camera {key!r} is {camera[key]!r}, not {'x'.join(map(str, shape))} finite numbers")
    for key in ("width", "height"):
        if key not in camera:
            raise bad(f"'camera' has no {key!r}")
        value = camera[key]
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise bad(f"camera {key!r} is {value!r}, not a positive integer")
    return camera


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
    from ..usd.outputs import stage_dependencies
    from ..usd.validate import open_stage as _open_stage

    _open_stage(args.avatar)  # a junk avatar is named as such before its files are listed
    policy["inputs"] = [*policy["inputs"], *stage_dependencies(args.avatar)[0]]  # its layers and textures too
    check_output_folder(out, **policy)
    stage_path = Path(args.avatar)
    report = Path(args.fit) if args.fit else stage_path.parent / "fit.json"
    if not report.is_file():
        raise InputError(f"{report} is missing: fiton compare needs an avatar written by `fiton build` "
                         "(its fit.json beside the stage, or given with --fit)")
    camera = read_fit_camera(report)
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
