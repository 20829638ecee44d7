"""Hair through the clips, on the composed stage as plain UsdSkel skins it: roots on the scalp, no strand in the body.

For every catalogue hairstyle, an avatar with a stitched, personalised head (the demo's Kai:
``open-head``, identity 1,-0.5,0.5) grows the style (``pipeline.make_avatar``), is written
(``usd.write_avatar``) and opened again. In every frame of the clips asked for, the skin Mesh and
the style's BasisCurves are skinned by UsdSkel (``usd.skel.skinned_points``) and measured:

* **root offset**: each strand's root to the skinned skin surface (exact closest points), mm;
* **inside**: control points after the root on the inner side of the skinned skin (exact closest
  point within 3 cm, side from the interpolated vertex normal), their count and depth, mm.

Figures (issue 13, item 4): roots 0 mm off the scalp (within ``ROOT_TOLERANCE_M``) and no point
inside the body, in every frame. ``--unsettled`` grows the strands without the clip settle
(hair.settle), to show what it fixes. Exit 0: every figure met; 1: a figure missed; 2: usage.

    .venv/bin/python tools/eval_hair_clips.py [--styles long01,bob01] [--clips head_turn,neck_bend]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

log = logging.getLogger(__name__)

#: Roots are float32 points skinned in float32 by UsdSkel: 0.1 mm is far below a strand's width
#: (0.25 mm) and far above float32 rounding at 1.7 m (0.1 µm).
ROOT_TOLERANCE_M = 1e-4
#: Points farther than this from the skin are not measured for depth (a strand that reached so
#: deep would cross the surface closer first).
WITHIN_M = 0.03
#: Kai's head identity (the demo's).
IDENTITY = (1.0, -0.5, 0.5)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--styles", default="all", help="comma-separated hairstyle ids, or all (the catalogue's)")
    p.add_argument("--clips", default="rest,head_turn,neck_bend", help="comma-separated clips to measure")
    p.add_argument("--frame-step", type=int, default=1, help="measure every n-th frame of each clip")
    p.add_argument("--unsettled", action="store_true", help="grow without the clip settle (the figures before it)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    return p.parse_args(argv)


def _triangles(mesh) -> np.ndarray:
    from fiton_usd.geometry import fan_triangulate

    return fan_triangulate(mesh.GetFaceVertexCountsAttr().Get(), mesh.GetFaceVertexIndicesAttr().Get())


def measure_stage(root: Path, style_id: str, clips: list[str], frame_step: int = 1) -> dict:
    """Per clip: frames, max root offset (m), max points inside in a frame and max depth (m), on the composed stage."""
    from pxr import Usd, UsdGeom

    from fiton_usd.garments.skinning import closest_points
    from fiton_usd.hair._surface import signed_distance
    from fiton_usd.hair.strands import ROOT_REPEATS
    from fiton_usd.usd.skel import skinned_points
    from fiton_usd.usd.stage import prepare_stage

    out = {}
    for clip in clips:
        stage = prepare_stage(root, clip=clip, variants={"hair": style_id})
        name = stage.GetDefaultPrim().GetPath()
        skin_path = next(str(p.GetPath()) for p in stage.Traverse()
                         if p.IsA(UsdGeom.Mesh) and p.GetName() in ("Stitched", "Skin"))
        triangles = _triangles(UsdGeom.Mesh(stage.GetPrimAtPath(skin_path)))
        curves_path = f"{name}/Character/Hair/{style_id}/Strands"
        counts = np.asarray(UsdGeom.BasisCurves(stage.GetPrimAtPath(curves_path)).GetCurveVertexCountsAttr().Get())
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        is_root = np.zeros(int(counts.sum()), bool)
        for r in range(ROOT_REPEATS):
            is_root[starts + r] = True
        anim = stage.GetPrimAtPath(f"{name}/Character/Animations/{clip}")
        times = list(anim.GetAttribute("rotations").GetTimeSamples()) or [Usd.TimeCode.Default()]
        times = times[::max(1, frame_step)]
        worst_root, inside, depth = 0.0, 0, 0.0
        for t in times:
            skin = skinned_points(stage, t)[skin_path]
            strands = skinned_points(stage, t, schema=UsdGeom.BasisCurves)[curves_path]
            worst_root = max(worst_root, float(closest_points(strands[starts], skin, triangles)[2].max()))
            d = signed_distance(strands[~is_root], skin, triangles, within=WITHIN_M)
            bad = d < 0
            if bad.any():
                inside, depth = max(inside, int(bad.sum())), max(depth, float(-d[bad].min()))
        out[clip] = {"frames": len(times), "root_offset_m": worst_root, "inside": inside, "depth_m": depth}
    return out


def evaluate(style_id: str, folder: Path, clips: list[str], *, frame_step: int, unsettled: bool) -> dict:
    from fiton_usd.hair.settle import settle_for_avatar
    from fiton_usd.pipeline import AvatarRequest, make_avatar
    from fiton_usd.usd import write_avatar

    request = AvatarRequest(name="Kai", head="open-head", identity=np.array(IDENTITY), hair=style_id,
                            texture_size=64)
    if unsettled:
        with mock.patch("fiton_usd.hair.settle.settle_for_avatar", lambda strands, avatar: (strands, {})):
            avatar = make_avatar(request)
    else:
        avatar = make_avatar(request)
    # the settle's cost: the same sweeps again, on the strands as grown and carried (before the settle)
    _, figures = settle_for_avatar(avatar.hair[style_id], avatar)
    root = write_avatar(avatar, folder / style_id, force=True)
    return {"style": style_id, "settle_s": figures["seconds"], "settle": figures,
            "clips": measure_stage(root, style_id, clips, frame_step)}


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    from fiton_usd.errors import InputError
    from fiton_usd.hair.catalog import list_styles

    valid = list_styles(kind="hair")
    styles = valid if args.styles == "all" else args.styles.split(",")
    unknown = [s for s in styles if s not in valid]
    if unknown or args.frame_step < 1:
        print(f"eval_hair_clips: unknown styles {unknown}; valid: {', '.join(valid)}" if unknown else
              "eval_hair_clips: --frame-step must be at least 1", file=sys.stderr)
        return 2
    clips = args.clips.split(",")
    results, failed = [], False
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for sid in styles:
            try:
                r = evaluate(sid, Path(tmp), clips, frame_step=args.frame_step, unsettled=args.unsettled)
            except InputError as exc:
                print(f"eval_hair_clips: {sid}: {exc}", file=sys.stderr)
                return 2
            root = max(c["root_offset_m"] for c in r["clips"].values())
            inside = max(c["inside"] for c in r["clips"].values())
            depth = max(c["depth_m"] for c in r["clips"].values())
            r["pass"] = root <= ROOT_TOLERANCE_M and inside == 0
            failed |= not r["pass"]
            results.append(r)
            if not args.json:
                per_clip = "  ".join(f"{c}: {v['root_offset_m'] * 1e3:.4f} mm, {v['inside']} in "
                                     f"({v['depth_m'] * 1e3:.1f} mm)" for c, v in r["clips"].items())
                print(f"{sid:11s} root offset {root * 1e3:7.4f} mm  inside {inside:6d} / {depth * 1e3:5.1f} mm  "
                      f"settle {r['settle_s']:5.2f} s  {'ok' if r['pass'] else 'MISSED'}   [{per_clip}]", flush=True)
    if args.json:
        print(json.dumps({"styles": results, "root_tolerance_m": ROOT_TOLERANCE_M, "pass": not failed}, indent=1))
    else:
        print(f"hair through the clips ({', '.join(clips)}, every {args.frame_step}. frame"
              f"{', unsettled' if args.unsettled else ''}): targets roots <= {ROOT_TOLERANCE_M * 1e3:g} mm, "
              f"0 points inside; {'all met' if not failed else 'MISSED'} ({time.perf_counter() - t0:.0f} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
