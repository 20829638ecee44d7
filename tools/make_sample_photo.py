"""Make the demo's sample photo: a photoreal render of a random avatar, with its ground truth beside it.

Writes ``catalog/samples/synthetic_01.png`` and ``synthetic_01.truth.json`` (shape
coefficients, pose, the OpenCV camera, height). Seeded: the same files every
run on the same renderer. The render is ours (Mitsuba, the open body, CC0 data),
so it can ship; a real photo with a licence that allows it can join it later.

Usage: python tools/make_sample_photo.py [--seed S] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import eval_photo  # noqa: E402

from fiton_usd import models  # noqa: E402
from fiton_usd._atomic import atomic_write_text  # noqa: E402
from fiton_usd.imageio import read_image, write_image  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=ROOT / "catalog" / "samples")
    args = parser.parse_args(argv)
    body = models.load("open-body")
    with tempfile.TemporaryDirectory() as tmp:
        case = eval_photo.synthetic_case(body, np.random.default_rng(args.seed), Path(tmp), 1)
        frame = read_image(case["render"].frames[0])[..., :3]
        args.out.mkdir(parents=True, exist_ok=True)
        write_image(args.out / "synthetic_01.png", frame)
    cv = case["render"].camera.opencv()
    height = float(np.ptp(body.forward(shape=case["beta"], dtype=np.float64).vertices[:, 1]))
    truth = {"model": "open-body", "shape": case["beta"].tolist(), "pose_axis_angle": case["pose"].tolist(),
             "height_m": height, "camera": {"K": cv["K"].tolist(), "R": cv["R"].tolist(), "t": cv["t"].tolist(),
                                            "width": cv["width"], "height": cv["height"]},
             "licence": "rendered by fiton-usd from the CC0 open body; free to use"}
    atomic_write_text(args.out / "synthetic_01.truth.json", json.dumps(truth, indent=1) + "\n")
    print(f"wrote {args.out / 'synthetic_01.png'} ({height:.3f} m tall person)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
