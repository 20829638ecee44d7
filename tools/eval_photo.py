"""Evaluation of photo → avatar on synthetic photos with ground truth: a dressed set and a naked set.

The cases come from ``tools/synth_people.py`` (seeded, rendered once and cached
under ``renders/eval/cache``; a rerun only fits again). Every case is scored
through the library pipeline exactly as users run it,
``fiton_usd.pipeline.build(BuildRequest(...))``:

dressed set (people in catalogue garments, the personalised head, varied
cameras, lights and exposure), three builds per case:

- (a) the default (sex estimated, head ``open-head``): sex accuracy, lean error
  (the pelvis→neck line against the vertical, fit against truth, degrees),
  PVE-T-SC, skin albedo ΔE2000, visible-face texture coverage, jawOpen error, and
  the hair's figures (``tools/hair_figures.py``): style class right, hair colour
  ΔE2000, head-region silhouette IoU with the hair and bald;
- (b) ``sex`` given (head none): sex accuracy with ``--sex``, PVE-T-SC;
- (c) ``height_m`` and ``weight_kg`` given (head none): PVE-T, height error,
  volume error (%).

naked set (the set this evaluation always had: random shape coefficients, the
studio rig), one build per case (head none): PVE-T-SC, PVE-T, height error.

PVE-T is the mean vertex distance of the T-posed fitted and true bodies, both
centred (mm); PVE-T-SC the same after scaling the fit to the truth's size
(SSP-3D's measure: one photo cannot tell a big person far away from a small one
near). Report keys the fit does not produce yet are shown as n/a.

Writes ``report.md`` (per case and medians with the issue's targets and whether
each is met), ``photos.png`` (the dressed photos) and ``overlays.png`` (the fits'
overlays) into ``--out``, prints the table, and exits 1 when a target is missed.

Usage: python tools/eval_photo.py [--dressed-cases N] [--cases N] [--seed S] [--out DIR] [--only dressed|naked]
                               [--jobs N] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import synth_people  # noqa: E402

from fiton_usd.assemble.clips import T_POSE_DEG, arm_pose  # noqa: E402
from fiton_usd.fit.person import mesh_volume, upright_lean_deg  # noqa: E402

#: The issue's figures: key → (what, target, "max" (at most) | "min" (at least), statistic).
TARGETS = {
    "sex_correct": ("sex estimated correctly (share)", 0.95, "min", "mean"),
    "sex_correct_given": ("sex correct with --sex (share)", 1.0, "min", "mean"),
    "lean_err_deg": ("lean error median (deg)", 3.0, "max", "median"),
    "lean_err_worst_deg": ("lean error worst (deg)", 8.0, "max", "max"),
    "pve_t_sc_mm": ("PVE-T-SC median (mm)", 18.0, "max", "median"),
    "pve_t_sc_sex_mm": ("PVE-T-SC with --sex, median (mm)", 18.0, "max", "median"),
    "pve_t_hw_mm": ("PVE-T with --height --weight, median (mm)", 20.0, "max", "median"),
    "height_err_hw_mm": ("height error with --height --weight, median (mm)", 15.0, "max", "median"),
    "volume_err_hw_pct": ("volume error with --height --weight, median (%)", 5.0, "max", "median"),
    "skin_de2000": ("skin albedo ΔE2000 median", 5.0, "max", "median"),
    "jaw_open_err": ("jawOpen abs error median", 0.15, "max", "median"),
    "face_coverage": ("visible-face texture coverage median", 0.95, "min", "median"),
    "hair_class_correct": ("hair style class right (share)", 0.80, "min", "mean"),
    "hair_class_frontal": ("hair style class right as a front photo shows it (share)", None, "min", "mean"),
    "hair_de2000": ("hair colour ΔE2000 median", 8.0, "max", "median"),
    "head_iou": ("head-region silhouette IoU with hair, median", 0.90, "min", "median"),
    "head_iou_bald": ("head-region silhouette IoU bald (the figure before hair), median", None, "min", "median"),
    "hair_s": ("hair's seconds in the default build, median", 5.0, "max", "median"),
}
NAKED_TARGETS = {
    "pve_t_sc_mm": ("PVE-T-SC median (mm)", 12.0, "max", "median"),
    "pve_t_mm": ("PVE-T median (mm)", None, "max", "median"),
    "height_err_mm": ("height error median (mm)", None, "max", "median"),
}
NA = float("nan")


# ------------------------------------------------------------------------------------------ measures
def t_posed(model, shape: np.ndarray) -> np.ndarray:
    """``(V, 3)`` vertices of ``model`` at ``shape`` in the T-pose, centred on their mean."""
    names = list(model.joint_names)
    rest = model.forward(shape=shape, dtype=np.float64)
    v = model.forward(shape=shape, pose=arm_pose(names, rest.joints, T_POSE_DEG), dtype=np.float64).vertices
    return v - v.mean(0)


def pve_t(model, fit_shape, true_shape) -> tuple[float, float]:
    """PVE-T and PVE-T-SC (mm) of a fitted shape against the true one."""
    a, b = t_posed(model, np.asarray(fit_shape)), t_posed(model, np.asarray(true_shape))
    pve = np.linalg.norm(a - b, axis=1).mean()
    # scale-corrected as SSP-3D's PVE-T-SC
    sc = np.linalg.norm(a * (np.linalg.norm(b) / np.linalg.norm(a)) - b, axis=1).mean()
    return 1000 * float(pve), 1000 * float(sc)


def stature_volume(model, shape) -> tuple[float, float]:
    rest = model.forward(shape=np.asarray(shape), dtype=np.float64).vertices
    return float(np.ptp(rest[:, 1])), mesh_volume(rest, model.faces)


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return None
        d = d[k]
    return d


def skin_delta_e(report: dict, truth_srgb) -> float:
    from fiton_usd.assemble.colour import delta_e2000, srgb_to_lab

    fitted = _get(report, "skin", "albedo_srgb")
    if fitted is None:
        return NA
    return float(np.asarray(delta_e2000(srgb_to_lab(np.asarray(fitted, dtype=np.float64)),
                                        srgb_to_lab(np.asarray(truth_srgb, dtype=np.float64)))).reshape(-1)[0])


def face_coverage(report: dict) -> float:
    value = _get(report, "face_texture", "visible_face_coverage")
    if value is None:  # where the texture's figures were before they had their own record
        value = _get(report, "timings", "texture", "visible_face_coverage")
    return NA if value is None else float(value)


def sex_correct(report: dict, truth_sex: str) -> float:
    sex = _get(report, "person", "sex")
    return NA if sex is None else float(sex == truth_sex)


# ------------------------------------------------------------------------------------------ runs
def _build(photo: Path, name: str, **fields):
    from fiton_usd.pipeline import BuildRequest, build

    t0 = time.perf_counter()
    result = build(BuildRequest(photo=photo, name=name, **fields))
    return result, time.perf_counter() - t0


def score_dressed(model, truth: dict, folder: Path) -> tuple[dict, np.ndarray]:
    """The dressed case's figures from its three builds, and the default build's overlay."""
    photo = folder / truth["photo"]
    shape = np.asarray(truth["shape"])
    row = {"case": truth["name"], "sex": truth["sex"], "age": truth["age_years"], "bmi": truth["bmi"],
           "skin": truth["skin_type"], "outfit": "+".join(truth["outfit"]),
           "cam_h": truth["camera"]["height_m"], "pitch": truth["camera"]["pitch_deg"]}
    # (a) as a user runs it: nothing known of the person, the personalised head
    res, sec_a = _build(photo, truth["name"])
    rep = res.report
    row["sex_fit"] = _get(rep, "person", "sex") or "n/a"
    row["sex_correct"] = sex_correct(rep, truth["sex"])
    lean = upright_lean_deg(model, res.fit.shape, res.fit.pose)
    row["lean_deg"] = lean
    row["lean_err_deg"] = abs(lean - truth["lean_deg"])
    row["lean_reported"] = _get(rep, "stance", "lean_deg")
    row["pitch_fit"] = _get(rep, "stance", "camera_pitch_deg")
    row["pve_t_sc_mm"] = pve_t(model, res.fit.shape, shape)[1]
    row["skin_de2000"] = skin_delta_e(rep, truth["skin_srgb"])
    row["face_coverage"] = face_coverage(rep)
    jaw = _get(rep, "face", "expression", "jawOpen")
    row["jaw_true"] = truth["expression"]["jawOpen"]
    row["jaw_fit"] = NA if jaw is None else float(jaw)
    row["jaw_open_err"] = NA if jaw is None else abs(float(jaw) - truth["expression"]["jawOpen"])
    overlay = res.overlay
    row |= hair_row(model, truth, folder, res)
    # (b) the sex given
    res_b, sec_b = _build(photo, truth["name"], head=None, sex=truth["sex"])
    row["sex_correct_given"] = sex_correct(res_b.report, truth["sex"])
    row["pve_t_sc_sex_mm"] = pve_t(model, res_b.fit.shape, shape)[1]
    # (c) height and weight given
    res_c, sec_c = _build(photo, truth["name"], head=None, height_m=truth["height_m"], weight_kg=truth["weight_kg"])
    row["pve_t_hw_mm"] = pve_t(model, res_c.fit.shape, shape)[0]
    height, volume = stature_volume(model, res_c.fit.shape)
    row["height_err_hw_mm"] = 1000 * abs(height - truth["height_m"])
    row["volume_err_hw_pct"] = 100 * abs(volume - truth["volume_m3"]) / truth["volume_m3"]
    row["build_s"] = sec_a + sec_b + sec_c
    row["build_a_s"] = sec_a
    return row, overlay


def hair_row(model, truth: dict, folder: Path, res) -> dict:
    """The hair's figures of the default build ``res`` (see tools/hair_figures.py)."""
    import hair_figures

    from fiton_usd.pipeline import write_build

    row = hair_figures.style_figures(res.report, truth)
    row["hair_colour"] = truth["hair"]["colour_name"]
    row["hair_de2000"] = hair_figures.colour_delta_e(res.report, truth)
    row["hair_s"] = _get(res.report, "timings", "hair_s") or NA
    mask = hair_figures.person_mask(folder / truth["photo"])
    with tempfile.TemporaryDirectory() as scratch:
        stage = write_build(res, Path(scratch) / truth["name"])
        row["head_iou"], row["head_iou_bald"] = hair_figures.head_region_iou(
            stage, res.report["camera"], mask,
            hair_figures.shoulder_row(model, res.fit.shape, res.fit.pose, res.fit.root_translation,
                                      res.report["camera"], mask.shape[::-1]))
    return row


def score_naked(model, truth: dict, folder: Path) -> tuple[dict, np.ndarray]:
    res, sec = _build(folder / truth["photo"], truth["name"], head=None)
    pve, sc = pve_t(model, res.fit.shape, np.asarray(truth["shape"]))
    height, _ = stature_volume(model, res.fit.shape)
    lean = upright_lean_deg(model, res.fit.shape, res.fit.pose)
    return ({"case": truth["name"], "pve_t_sc_mm": sc, "pve_t_mm": pve,
             "height_err_mm": 1000 * abs(height - truth["height_m"]),
             "lean_err_deg": abs(lean - truth["lean_deg"]), "build_s": sec}, res.overlay)


# ------------------------------------------------------------------------------------------ report
def summarise(rows: list[dict], targets: dict) -> tuple[list[tuple], list[str]]:
    """``(key, what, value, target, met)`` per figure, and the keys whose target is missed."""
    lines, missed = [], []
    for key, (what, target, sense, stat) in targets.items():
        source = "lean_err_deg" if key == "lean_err_worst_deg" else key
        values = np.array([r.get(source, NA) for r in rows], dtype=np.float64)
        values = values[~np.isnan(values)]
        if len(values) == 0:
            lines.append((key, what, NA, target, "n/a"))
            continue
        value = float({"mean": np.mean, "median": np.median, "max": np.max}[stat](values))
        if target is None:
            met = ""
        else:
            met = "yes" if (value >= target if sense == "min" else value <= target) else "no"
        if met == "no":
            missed.append(key)
        lines.append((key, what, value, target, met))
    return lines, missed


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if isinstance(v, float | int | np.floating):
        return "n/a" if np.isnan(v) else (f"{v:.3f}" if abs(v) < 1 and v != 0 else f"{v:.1f}")
    return str(v)


def table(rows: list[dict], columns: list[str]) -> list[str]:
    out = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
    for r in rows:
        out.append("| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |")
    return out


DRESSED_COLUMNS = ["case", "sex", "sex_fit", "age", "bmi", "skin", "outfit", "cam_h", "pitch", "pitch_fit",
                   "lean_err_deg", "pve_t_sc_mm", "pve_t_sc_sex_mm", "pve_t_hw_mm", "height_err_hw_mm",
                   "volume_err_hw_pct", "skin_de2000", "jaw_true", "jaw_fit", "face_coverage", "hair_style_true",
                   "hair_style_fit", "hair_colour", "hair_de2000", "head_iou", "head_iou_bald", "hair_s", "build_s"]
NAKED_COLUMNS = ["case", "pve_t_sc_mm", "pve_t_mm", "height_err_mm", "lean_err_deg", "build_s"]


def figures_table(summary: list[tuple], targets: dict) -> list[str]:
    out = ["| figure | value | target | met |", "| --- | --- | --- | --- |"]
    for key, what, value, target, met in summary:
        sense = "≥" if targets[key][2] == "min" else "≤"
        out.append(f"| {what} | {_fmt(value)} | {'' if target is None else f'{sense} {target:g}'} | {met} |")
    return out


def _sheet(images: list[np.ndarray], columns: int, height: int = 384) -> np.ndarray:
    """Images scaled to ``height`` rows (nearest), padded to one width, tiled."""
    from fiton_usd.render.render import contact_sheet

    scaled = []
    for im in images:
        step = im.shape[0] / height
        rows = (np.arange(height) * step).astype(int)
        cols = (np.arange(int(im.shape[1] / step)) * step).astype(int)
        scaled.append(np.asarray(im, dtype=np.float32)[rows][:, cols, :3])
    width = max(s.shape[1] for s in scaled)
    scaled = [np.pad(s, ((0, 0), (0, width - s.shape[1]), (0, 0))) for s in scaled]
    return contact_sheet(scaled, columns=columns)


_MODELS: dict = {}


def _models():
    from fiton_usd import models

    if not _MODELS:
        _MODELS["body"], _MODELS["head"] = models.load("open-body"), models.load("open-head")
    return _MODELS["body"], _MODELS["head"]


def run_case(kind: str, index: int, seed: int, cache: Path) -> tuple[dict, np.ndarray, np.ndarray, float]:
    """Render case ``index`` of the ``kind`` set unless cached, and score it: (row, overlay, photo, seconds)."""
    from fiton_usd.imageio import read_image

    logging.basicConfig(level=logging.ERROR)
    t0 = time.perf_counter()
    body, head = _models()
    folder = synth_people.case_folder(cache, kind, seed, index)
    if kind == "dressed":
        truth = synth_people.dressed_case(index, seed=seed, cache=cache, models_=(body, head))
        row, overlay = score_dressed(body, truth, folder)
    else:
        truth = synth_people.naked_case(index, seed=seed, cache=cache, body=body)
        row, overlay = score_naked(body, truth, folder)
    photo = np.asarray(read_image(folder / truth["photo"]))[..., :3]
    return row, overlay, photo, time.perf_counter() - t0


def run_set(kind: str, count: int, seed: int, cache: Path, jobs: int):
    """Every case of a set, in order, ``jobs`` at a time (processes); prints a line per case."""
    columns = DRESSED_COLUMNS if kind == "dressed" else NAKED_COLUMNS

    def report(i, done):
        row, _, _, seconds = done
        print(f"{kind} {i:3d} ({seconds:5.1f} s): " + ", ".join(f"{k} {_fmt(row.get(k))}" for k in columns[1:]),
              flush=True)
        return done

    if jobs <= 1:
        return [report(i, run_case(kind, i, seed, cache)) for i in range(count)]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_case, kind, i, seed, cache) for i in range(count)]
        return [report(i, f.result()) for i, f in enumerate(futures)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dressed-cases", type=int, default=40, help="dressed cases (default: %(default)s)")
    parser.add_argument("--cases", type=int, default=20, help="naked cases (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=11, help="seed of both sets (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=ROOT / "renders" / "eval", help="report folder")
    parser.add_argument("--cache", type=Path, default=synth_people.CACHE, help="rendered cases (reused)")
    parser.add_argument("--only", choices=("dressed", "naked"), help="run one set only")
    parser.add_argument("--jobs", type=int, default=1, help="cases at a time, in processes (default: %(default)s)")
    args = parser.parse_args(argv)
    if args.dressed_cases < 0 or args.cases < 0:
        parser.error("--cases and --dressed-cases must be 0 or more")
    logging.basicConfig(level=logging.ERROR)
    from fiton_usd.imageio import write_image

    lines = ["# Photo → avatar evaluation", "",
             f"Seed {args.seed}; cases rendered by tools/synth_people.py (generator version "
             f"{synth_people.GENERATOR_VERSIONS}), each built with fiton_usd.pipeline.build.", ""]
    missed: list[str] = []
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    if args.only != "naked" and args.dressed_cases:
        done = run_set("dressed", args.dressed_cases, args.seed, args.cache, args.jobs)
        rows = [d[0] for d in done]
        summary, miss = summarise(rows, TARGETS)
        missed += [f"dressed {k}" for k in miss]
        lines += [f"## Dressed set ({len(rows)} cases)", "", *figures_table(summary, TARGETS), "",
                  f"Time per case: {np.median([r['build_s'] for r in rows]):.1f} s median for the three builds "
                  f"({np.median([r['build_a_s'] for r in rows]):.1f} s the default build with the head).", "",
                  "### Per case", "", *table(rows, DRESSED_COLUMNS), ""]
        write_image(args.out / "photos.png", _sheet([d[2] for d in done], columns=10))
        write_image(args.out / "overlays.png", _sheet([d[1] for d in done], columns=10))
        (args.out / "dressed.json").write_text(json.dumps(rows, indent=1, default=float) + "\n")
    if args.only != "dressed" and args.cases:
        done = run_set("naked", args.cases, args.seed, args.cache, args.jobs)
        rows = [d[0] for d in done]
        summary, miss = summarise(rows, NAKED_TARGETS)
        missed += [f"naked {k}" for k in miss]
        lines += [f"## Naked set ({len(rows)} cases)", "", *figures_table(summary, NAKED_TARGETS), "",
                  "### Per case", "", *table(rows, NAKED_COLUMNS), ""]
        write_image(args.out / "overlays_naked.png", _sheet([d[1] for d in done], columns=10))
    lines += [f"Total {time.perf_counter() - started:.0f} s."]
    with tempfile.NamedTemporaryFile("w", dir=args.out, delete=False, suffix=".md") as f:
        f.write("\n".join(lines) + "\n")
    Path(f.name).replace(args.out / "report.md")
    print("\n".join(lines))
    if missed:
        print(f"targets missed: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
