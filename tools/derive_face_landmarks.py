"""Derive the open head's face-landmark correspondence: which surface point each MediaPipe landmark is.

Renders the default open-body avatar (open head included) straight on, runs the
face mesh (the same detector ``fiton build`` uses) on the render, and
back-projects each of the 468 face landmarks onto the head: the front-most
triangle under the landmark's pixel and its barycentric coordinates. Writes
``fiton_usd/data/models/open-head-landmarks.npz`` (``triangle``, ``bary``,
``valid``; triangles index the open head's quads split 0-2). Deterministic for
a given renderer and detector.

Usage: python tools/derive_face_landmarks.py [--size PX]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from derive_open_models import save_npz  # noqa: E402  (bit-identical zip entries)

from fiton_usd import models  # noqa: E402
from fiton_usd.assemble import body_avatar  # noqa: E402
from fiton_usd.capture.detector import detect  # noqa: E402
from fiton_usd.imageio import read_image  # noqa: E402
from fiton_usd.render import RenderOptions, render_stage  # noqa: E402
from fiton_usd.usd import write_avatar  # noqa: E402

FACE_LANDMARKS = 468  # the iris landmarks (468-477) sit on the eyes, not the skin


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=768)
    parser.add_argument("--out", type=Path, default=ROOT / "fiton_usd" / "data" / "models" / "open-head-landmarks.npz")
    args = parser.parse_args(argv)
    body, head = models.load("open-body"), models.load("open-head")
    with tempfile.TemporaryDirectory() as tmp:
        root = write_avatar(body_avatar(body, name="Face", texture_size=512), Path(tmp) / "Face")
        result = render_stage(root, Path(tmp) / "r", RenderOptions(width=args.size, height=args.size, spp=32,
                                                                   denoise=True, focus="head", azimuth_deg=0.0,
                                                                   elevation_deg=0.0))
        image = read_image(result.frames[0])[..., :3]
    found = detect(image)
    if found.face is None:
        raise SystemExit("the face mesh found no face on the head render")
    marks = found.face[:FACE_LANDMARKS, :2]
    # the head's vertices in the render are the body's (identity zero is the body's own head)
    head_points = body.template.astype(np.float64)[head.body_vertex_ids]
    tris = head.faces
    px = result.camera.project(head_points)
    cv = result.camera.opencv()
    depth = (head_points @ cv["R"].T + cv["t"])[:, 2]
    triangle = np.full(FACE_LANDMARKS, -1)
    bary = np.zeros((FACE_LANDMARKS, 3))
    for i, (x, y) in enumerate(marks):
        a, b, c = px[tris[:, 0]], px[tris[:, 1]], px[tris[:, 2]]
        d = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        ok = np.abs(d) > 1e-12
        w1 = ((x - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (y - a[:, 1])) / np.where(ok, d, 1)
        w2 = ((b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (x - a[:, 0]) * (b[:, 1] - a[:, 1])) / np.where(ok, d, 1)
        w0 = 1 - w1 - w2
        inside = ok & (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if not inside.any():
            continue
        cand = np.flatnonzero(inside)
        z = (w0[cand] * depth[tris[cand, 0]] + w1[cand] * depth[tris[cand, 1]] + w2[cand] * depth[tris[cand, 2]])
        best = cand[np.argmin(z)]  # the front-most surface under the landmark
        triangle[i] = best
        bary[i] = [w0[best], w1[best], w2[best]]
    valid = triangle >= 0
    save_npz(args.out, triangle=triangle.astype(np.int32), bary=bary.astype(np.float32), valid=valid)
    print(f"wrote {args.out}: {valid.sum()} of {FACE_LANDMARKS} landmarks on the head")
    return 0


if __name__ == "__main__":
    sys.exit(main())
