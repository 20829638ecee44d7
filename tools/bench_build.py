"""Benchmark of ``fiton build``: one photo to a written avatar, head included (target ≤ 20 s).

Runs ``fiton_usd.pipeline.build`` + ``write_build`` on the sample photo, as
``fiton build`` does: the default (both sexes fitted, the personalised head),
and with everything known (``--sex``, ``--height``, ``--weight``, ``--age``:
one sex, plus the fits that check the stated values against the photo); then
the dressed sample with hair (``catalog/samples/dressed_01.jpg``) as it is and
with ``--hair none``: the hair's cost is the median of its ``hair_s`` step and
the difference of the two builds' medians (target ≤ 5 s).
Prints the median seconds of each and the steps' timings of the last run; exits
1 when a median is over its target.

Usage: python tools/bench_build.py [--repeat N] [--photo PATH]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd.pipeline import BuildRequest, build, write_build  # noqa: E402

TARGET_S = 20.0
#: What hair may add to a build (issue 13).
HAIR_TARGET_S = 5.0
HAIR_PHOTO = ROOT / "catalog" / "samples" / "dressed_01.jpg"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--photo", type=Path, default=ROOT / "catalog" / "samples" / "synthetic_01.png")
    args = parser.parse_args(argv)
    runs = {"default": {}, "sex, height, weight, age given": {"sex": "male", "height_m": 1.75, "weight_kg": 68.0,
                                                              "age_years": 30.0}}
    failed = False
    print(f"fiton build {args.photo.name}: median of {args.repeat} runs (target <= {TARGET_S:g} s)")
    medians, hair_steps = {}, []
    runs |= {"dressed_01 with hair": {"photo": HAIR_PHOTO}, "dressed_01 --hair none": {"photo": HAIR_PHOTO,
                                                                                          "hair": "none"}}
    for label, known in runs.items():
        seconds, result = [], None
        known = {"photo": args.photo} | known
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                result = build(BuildRequest(name="Bench", **known))
                write_build(result, Path(tmp) / "Bench")
                seconds.append(time.perf_counter() - t0)
                if label == "dressed_01 with hair":
                    hair_steps.append(result.report["timings"].get("hair_s", 0.0))
        medians[label] = median = statistics.median(seconds)
        failed |= median > TARGET_S
        steps = {k: round(v, 2) for k, v in result.report["timings"].items() if isinstance(v, float)}
        print(f"  {label}: {median:.1f} s (runs {', '.join(f'{s:.1f}' for s in seconds)}); steps {steps}")
    hair_step = statistics.median(hair_steps)
    added = medians["dressed_01 with hair"] - medians["dressed_01 --hair none"]
    failed |= hair_step > HAIR_TARGET_S
    print(f"  hair: {hair_step:.1f} s median hair step (reading, growing, carrying onto the head, the cap); "
          f"{added:+.1f} s between the builds' medians (target <= {HAIR_TARGET_S:g} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
