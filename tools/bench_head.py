"""Benchmarks of the head step: alignment methods, whole assembly time, seam colour difference.

- alignment: ``tools/bench_alignment.py``'s figures (50 cases, with scale);
- assembly (cut, align, stitch, rig, texture) of open-head on open-body, median
  seconds, target <= 2 s;
- the seam's colour difference in a render: CIEDE2000 between the mean colour
  of pixels 6 mm above and below the neck seam, on the albedo AOV (texture
  only, target <= 2) and on the lit image, where the neck's own shading under
  the chin shows too: the unstitched body's figure at the same ring is the
  baseline, and the excess over it is held to <= 2.

Usage: python tools/bench_head.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import bench_alignment  # noqa: E402

from fiton_usd import models  # noqa: E402
from fiton_usd.assemble import assemble_avatar  # noqa: E402
from fiton_usd.assemble.colour import delta_e2000, srgb_to_lab  # noqa: E402
from fiton_usd.imageio import linear_to_srgb  # noqa: E402
from fiton_usd.render._mitsuba import load_mitsuba  # noqa: E402
from fiton_usd.render.camera import frame_bounds  # noqa: E402
from fiton_usd.render.render import render_frames  # noqa: E402
from fiton_usd.render.scene import mitsuba_scene, read_stage  # noqa: E402
from fiton_usd.usd import write_avatar  # noqa: E402
from fiton_usd.usd.stage import prepare_stage  # noqa: E402


def seam_points(avatar) -> np.ndarray:
    """Positions of the stitched seam's vertices (shared by head and body faces)."""
    skin = avatar.parts[0]
    head_faces = skin.subsets["head"][0]
    head_v = np.unique(skin.faces[head_faces])
    body_v = np.unique(np.delete(skin.faces, head_faces, axis=0))
    return skin.points[np.intersect1d(head_v, body_v)].astype(np.float64)


def seam_delta_e(root: Path, pts: np.ndarray) -> tuple[float, float]:
    """ΔE2000 across the ring ``pts`` on the albedo AOV and on the beauty render (front view)."""
    mi = load_mitsuba()
    meshes = read_stage(prepare_stage(root), None)
    lo, hi = pts.min(axis=0) - 0.08, pts.max(axis=0) + 0.08
    cam = frame_bounds(lo, hi, width=384, height=384, azimuth_deg=0.0, elevation_deg=0.0)
    rgba, albedo, normal, _ = next(render_frames(
        mi, mi.load_dict(mitsuba_scene(mi, meshes, cam, spp=64, aovs=True)), [cam], spp=64, aovs=True))
    front = pts[pts[:, 2] > pts[:, 2].mean()]
    out = []
    for image in (albedo, rgba[..., :3]):
        srgb = linear_to_srgb(image)
        sides = []
        for dy in (0.006, -0.006):  # a few pixels either side of the seam
            px = np.round(cam.project(front + [0.0, dy, 0.0]) - 0.5).astype(int)
            inside = (px[:, 0] >= 0) & (px[:, 0] < 384) & (px[:, 1] >= 0) & (px[:, 1] < 384)
            sides.append(srgb_to_lab(srgb[px[inside, 1], px[inside, 0]]).mean(axis=0))
        out.append(float(delta_e2000(sides[0], sides[1])))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    bench_alignment.main([])
    body, head = models.load("open-body"), models.load("open-head")
    times = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        avatar = assemble_avatar(body, head, name="Seam", identity=np.array([1.0, -0.5]), texture_size=1024)
        times.append(time.perf_counter() - t)
    from fiton_usd.assemble import body_avatar

    with tempfile.TemporaryDirectory() as tmp:
        root = write_avatar(avatar, Path(tmp) / "Seam")
        de_albedo, de_beauty = seam_delta_e(root, seam_points(avatar))
        # the same ring on the body's own neck: the shading a lit render shows with no seam at all
        plain = write_avatar(body_avatar(body, name="Plain"), Path(tmp) / "Plain")
        ring = body.forward(dtype=np.float64).vertices[body.neck_loop]
        base_albedo, base_beauty = seam_delta_e(plain, ring)
    print(f"\n{'figure':48s} {'value':>10s} {'target':>10s}")
    for name, value, target in (("assembly of open-head on open-body (s, median)", statistics.median(times), 2.0),
                                ("seam ΔE2000, albedo AOV", de_albedo, 2.0),
                                ("seam ΔE2000, lit render", de_beauty, None),
                                ("  same ring on the unstitched body, albedo", base_albedo, None),
                                ("  same ring on the unstitched body, lit", base_beauty, None),
                                ("  lit excess over the unstitched body", de_beauty - base_beauty, 2.0)):
        if target is None:
            print(f"{name:48s} {value:10.3f}")
            continue
        print(f"{name:48s} {value:10.3f} {'<=':>4s}{target:6.2f} {'ok' if value <= target else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
