"""Evaluation of the photo's outfit reading (``fiton_usd.fit.outfit.read_outfit``) on the synthetic dressed set.

The cases are ``tools/synth_people.py``'s dressed set (seeded, rendered once and
cached under ``renders/eval/cache``; a missing case is rendered). Each photo is
observed as ``fiton build`` observes it (``fiton_usd.capture.observe``: the
detector's keypoints, mask and face) and read with the catalogue; the truth is
the case's ``outfit`` (garment ids) and ``fabrics`` (each garment's sRGB albedo).

Figures, per split: the slot category right (per slot — top, bottom, full,
outer; feet are not read — and overall, over every slot of every case), the
colour ΔE2000 median per slot (the reading's de-lit CIELAB colour against the
fabric's, over garments whose slot was chosen right and whose colour was seen)
and a confusion table per slot.

The rules' thresholds (``fiton_usd/fit/outfit.py``) were tuned looking at the
even cases only: the odd cases are the held-out split the targets are checked
on; the even and all-case figures are shown beside them. The split is also the
set's sex split (``synth_people`` draws even cases female, odd male, and
dresses and skirts only for women): the held-out cases hold no dress or skirt
and more jackets over a top.

Writes ``outfit.md`` and ``outfit.json`` into ``--out``, prints the table and
exits 1 when a target is missed on the held-out split.

Usage: python tools/eval_outfit.py [--cases N] [--seed S] [--cache DIR] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import synth_people  # noqa: E402

#: The issue's figures: key → (what, target, "min" | "max").
TARGETS = {"category_right": ("slot category right, all slots (share)", 0.90, "min"),
           "colour_de2000": ("garment colour ΔE2000 median", 8.0, "max")}
#: The slots scored (feet are not read from the photo).
SLOTS = ("top", "bottom", "full", "outer")


def score_case(index: int, seed: int, cache: Path, infos) -> dict:
    """Observe and read case ``index``: its truth and reading per slot, and the colour errors."""
    from fiton_usd.assemble.colour import delta_e2000, srgb_to_lab
    from fiton_usd.capture import observe
    from fiton_usd.fit.outfit import read_outfit

    folder = synth_people.case_folder(cache, "dressed", seed, index)
    truth = synth_people.read_case(folder) or synth_people.dressed_case(index, seed=seed, cache=cache)
    slot_of = {g.id: g.slot for g in infos}
    obs = observe(folder / truth["photo"])
    reading = read_outfit(obs.photo.pixels, infos, keypoints=obs.keypoints, person_mask=obs.mask,
                          face_landmarks=obs.face)
    true = {slot: None for slot in SLOTS}
    for gid in truth["outfit"]:
        true[slot_of[gid]] = gid
    colours = {}
    for path, srgb in truth["fabrics"].items():
        gid = next((g for g in truth["outfit"] if f"/{slot_of[g]}/{g}/" in path), None)
        slot = slot_of.get(gid)
        lab = reading.colour_lab.get(slot) if slot else None
        if gid is not None and reading.choice.get(slot) == gid and lab is not None:
            colours[slot] = float(delta_e2000(np.asarray(lab), srgb_to_lab(np.asarray(srgb))))
    return {"index": index, "true": true, "read": {s: reading.choice.get(s) for s in SLOTS},
            "colour_de2000": colours, "evidence": reading.as_dict()["evidence"]}


def figures(rows: list[dict]) -> dict:
    """Per slot and overall: the share right, the colour ΔE2000 median, and the confusion counts."""
    out = {"cases": len(rows), "slots": {}}
    right_all = []
    de_all = []
    for slot in SLOTS:
        right = [r["true"][slot] == r["read"][slot] for r in rows]
        de = [r["colour_de2000"][slot] for r in rows if slot in r["colour_de2000"]]
        confusion = Counter(f"{r['true'][slot] or 'none'} → {r['read'][slot] or 'none'}" for r in rows)
        out["slots"][slot] = {"category_right": float(np.mean(right)) if right else float("nan"),
                              "colour_de2000_median": float(np.median(de)) if de else float("nan"),
                              "colours_scored": len(de), "confusion": dict(sorted(confusion.items()))}
        right_all += right
        de_all += de
    out["category_right"] = float(np.mean(right_all)) if right_all else float("nan")
    out["outfit_right"] = float(np.mean([all(r["true"][s] == r["read"][s] for s in SLOTS) for r in rows]))
    out["colour_de2000"] = float(np.median(de_all)) if de_all else float("nan")
    return out


def met(key: str, value: float) -> bool:
    _, target, kind = TARGETS[key]
    return bool(np.isfinite(value) and (value >= target if kind == "min" else value <= target))


def report(splits: dict, rows: list[dict], seed: int) -> str:
    lines = ["# Outfit matching on the synthetic dressed photos", "",
             f"Seed {seed}, dressed generator version {synth_people.GENERATOR_VERSIONS['dressed']}; "
             "the rules were tuned on the even cases, the odd ones are held out (the targets are checked on them); "
             "even cases are the women, odd the men (no dress or skirt among them).",
             "", "| figure | target | " + " | ".join(splits) + " |", "|---|---|" + "---|" * len(splits)]
    for key, (what, target, kind) in TARGETS.items():
        cells = [f"{s[key]:.3g}{'' if met(key, s[key]) else ' ✗'}" for s in splits.values()]
        lines.append(f"| {what} | {'≥' if kind == 'min' else '≤'} {target:g} | " + " | ".join(cells) + " |")
    lines.append("| whole outfit right (share) | | " + " | ".join(f"{s['outfit_right']:.3g}"
                                                               for s in splits.values()) + " |")
    for slot in SLOTS:
        lines.append(f"| {slot}: category right | | " + " | ".join(
            f"{s['slots'][slot]['category_right']:.3g}" for s in splits.values()) + " |")
        lines.append(f"| {slot}: colour ΔE2000 median (n) | | " + " | ".join(
            f"{s['slots'][slot]['colour_de2000_median']:.3g} ({s['slots'][slot]['colours_scored']})"
            for s in splits.values()) + " |")
    lines += ["", "## Confusion (all cases): truth → read: count", ""]
    for slot in SLOTS:
        counts = splits["all"]["slots"][slot]["confusion"]
        lines.append(f"- **{slot}**: " + ", ".join(f"{k}: {v}" for k, v in counts.items()))
    lines += ["", "## Cases", "", "| case | truth | read | ΔE2000 per slot |", "|---|---|---|---|"]
    for r in rows:
        t = "+".join(g for g in r["true"].values() if g)
        p = "+".join(g for g in r["read"].values() if g) or "-"
        de = ", ".join(f"{k} {v:.1f}" for k, v in r["colour_de2000"].items())
        lines.append(f"| {r['index']} | {t} | {p}{'' if r['true'] == r['read'] else ' ✗'} | {de} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=40, help="dressed cases")
    parser.add_argument("--seed", type=int, default=11, help="the dressed set's seed")
    parser.add_argument("--cache", type=Path, default=synth_people.CACHE, help="rendered cases (reused)")
    parser.add_argument("--out", type=Path, default=ROOT / "renders" / "eval", help="report folder")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from fiton_usd.usd.garment import list_garments

    infos = list_garments()
    rows = []
    for i in range(args.cases):
        rows.append(score_case(i, args.seed, args.cache, infos))
        r = rows[-1]
        print(f"case {i:2d}: {'+'.join(g for g in r['true'].values() if g):28s} read "
              f"{'+'.join(g for g in r['read'].values() if g) or '-':28s} "
              + " ".join(f"{k} ΔE {v:.1f}" for k, v in r["colour_de2000"].items()), flush=True)
    splits = {"odd (held out)": figures([r for r in rows if r["index"] % 2]),
              "even (tuned on)": figures([r for r in rows if not r["index"] % 2]), "all": figures(rows)}
    text = report(splits, rows, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "outfit.md").write_text(text)
    (args.out / "outfit.json").write_text(json.dumps({"splits": splits, "cases": rows}, indent=1) + "\n")
    print(text)
    held = splits["odd (held out)"]
    return 0 if all(met(k, held[k]) for k in TARGETS) else 1


if __name__ == "__main__":
    sys.exit(main())
