"""Evaluation of photo → avatar on synthetic photos with ground truth (and on real photo folders).

Synthetic set (seeded): avatars of random shapes (components 1–9 within ±2σ,
component 0 — overall size — within ±1σ, since ±2σ of it leaves the human range
of our broad PCA), mild random poses, varied skin tones, backdrops and camera
angles, rendered by our own renderer; each is run through capture and the body
fit and scored against its truth:

- PVE-T: mean vertex error of the T-posed bodies after translation alignment (mm),
  and PVE-T-SC, the same after scale correction (SSP-3D's measure);
- MPJPE / PA-MPJPE: posed-joint errors in the camera frame after pelvis
  alignment / after a Procrustes similarity (mm);
- height error of the rest bodies (mm), and PVE-T and height error again when the
  camera-to-pelvis distance is known (``distance_m``: a rig's, or EXIF's); mask IoU of the detected mask against
  the rendered silhouette; 2-D keypoint error of the detector (px).

With ``--photos DIR`` it also scores real photos (``NAME.jpg`` with optional
``NAME_mask.png`` and ``NAME_keypoints.json``) by mask IoU and keypoint error.
Writes ``report.md`` and ``overlays.png`` into ``--out``; exits 1 when a median
misses its target (the issue's figures), 0 when all are met.

Usage: python tools/eval_photo.py [--cases N] [--seed S] [--out DIR] [--photos DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd import models  # noqa: E402
from fiton_usd.assemble import Clip, body_avatar  # noqa: E402
from fiton_usd.assemble.clips import T_POSE_DEG, arm_pose  # noqa: E402
from fiton_usd.capture import observe  # noqa: E402
from fiton_usd.capture.masks import mask_iou  # noqa: E402
from fiton_usd.capture.overlay import draw_overlay  # noqa: E402
from fiton_usd.fit import fit_body_keypoints  # noqa: E402
from fiton_usd.fit.body import FIT_JOINTS, _Problem, _project  # noqa: E402
from fiton_usd.imageio import write_image  # noqa: E402
from fiton_usd.render import RenderOptions, render_stage  # noqa: E402
from fiton_usd.render.raster import silhouette  # noqa: E402
from fiton_usd.render.render import contact_sheet  # noqa: E402
from fiton_usd.usd import write_avatar  # noqa: E402

SILHOUETTE = True
TONES = ((0.93, 0.78, 0.68), (0.85, 0.66, 0.55), (0.76, 0.57, 0.45), (0.60, 0.42, 0.31), (0.42, 0.28, 0.20))


def procrustes_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-point distance after the similarity that best maps ``a`` onto ``b``."""
    ma, mb = a.mean(0), b.mean(0)
    a0, b0 = a - ma, b - mb
    u, s, vt = np.linalg.svd(b0.T @ a0)
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(u @ vt))
    r = u @ d @ vt
    scale = np.trace(np.diag(s) @ d) / (a0 ** 2).sum()
    return np.linalg.norm(scale * a0 @ r.T - b0, axis=1)


def synthetic_case(body, rng, folder: Path, index: int) -> dict:
    names = list(body.joint_names)
    beta = np.zeros(body.num_shape)
    beta[0] = rng.uniform(-1, 1)
    beta[1:10] = rng.uniform(-2, 2, 9)
    pose = arm_pose(names, body.forward(shape=beta, dtype=np.float64).joints, rng.uniform(-55, -30))
    for j in FIT_JOINTS[1:]:
        if j.startswith(("spine", "neck", "head", "thigh", "calf")):
            pose[names.index(j)] += rng.normal(0, 0.08, 3)
    pose[0] = Rotation.from_euler("y", rng.uniform(-15, 15), degrees=True).as_rotvec()
    avatar = body_avatar(body, name=f"Case{index:02d}", shape=beta, skin_tone=TONES[rng.integers(len(TONES))],
                         texture_size=256, seed=index)
    avatar.clips["photo"] = Clip("photo", np.array([1.0]), pose[None], np.zeros((1, 3)))
    root = write_avatar(avatar, folder / avatar.name)
    backdrop = (rng.uniform(0.05, 0.5, 3), rng.uniform(0.02, 0.2, 3))
    options = RenderOptions(width=384, height=512, spp=16, denoise=True, clip="photo", fov_deg=rng.uniform(24, 36),
                            azimuth_deg=rng.uniform(-20, 20), elevation_deg=rng.uniform(0, 12), backdrop=backdrop)
    result = render_stage(root, folder / "frames", options, name=avatar.name)
    return {"beta": beta, "pose": pose, "render": result, "root": root}


def score(body, case: dict, prob: _Problem) -> tuple[dict, np.ndarray]:
    result = case["render"]
    cv = result.camera.opencv()
    obs = observe(result.frames[0])
    f = cv["K"][0, 0]
    fit = fit_body_keypoints(body, obs.keypoints, cv["width"], cv["height"], focal_px=f,
                             mask=obs.mask if SILHOUETTE else None)
    names = list(body.joint_names)
    true_posed = body.forward(shape=case["beta"], pose=case["pose"], dtype=np.float64)
    fit_posed = body.forward(shape=fit.shape, pose=fit.pose, dtype=np.float64)
    r_fit, t_fit = np.asarray(fit.camera["R"]), np.asarray(fit.camera["t"])
    true_cam = true_posed.joints @ cv["R"].T + cv["t"]
    fit_cam = fit_posed.joints @ r_fit.T + t_fit
    body_joints = [names.index(j) for j in FIT_JOINTS[1:]] + [names.index("pelvis")]
    pelvis = names.index("pelvis")
    mpjpe = np.linalg.norm((fit_cam - fit_cam[pelvis]) - (true_cam - true_cam[pelvis]), axis=1)[body_joints]
    pa = procrustes_error(fit_cam[body_joints], true_cam[body_joints])
    tpose_true = body.forward(shape=case["beta"], pose=arm_pose(names, body.forward(
        shape=case["beta"], dtype=np.float64).joints, T_POSE_DEG), dtype=np.float64).vertices
    tpose_fit = body.forward(shape=fit.shape, pose=arm_pose(names, body.forward(
        shape=fit.shape, dtype=np.float64).joints, T_POSE_DEG), dtype=np.float64).vertices
    a, b = tpose_fit - tpose_fit.mean(0), tpose_true - tpose_true.mean(0)
    pve = np.linalg.norm(a - b, axis=1)
    # scale-corrected as SSP-3D's PVE-T-SC: one image cannot tell a big person far away from a small one near
    pve_sc = np.linalg.norm(a * (np.linalg.norm(b) / np.linalg.norm(a)) - b, axis=1)
    heights = [np.ptp(body.forward(shape=s, dtype=np.float64).vertices[:, 1]) for s in (case["beta"], fit.shape)]
    meshes_truth = silhouette(true_posed.vertices, body.faces, result.camera)
    # the detector's keypoints against the true ones (the same correspondence the fit uses)
    rot = np.stack([Rotation.from_rotvec(p).as_matrix() for p in case["pose"]])
    rot[0] = cv["R"] @ rot[0]
    true_root_cam = cv["R"] @ prob.rest(case["beta"][: prob.k])[0] + cv["t"]
    t_true = true_root_cam - prob.rest(case["beta"][: prob.k])[0]
    pts, modelled, _ = prob.keypoints(rot, case["beta"][: prob.k], t_true, False)
    uv, _ = _project(pts, f, cv["K"][:2, 2], None)
    seen = (obs.keypoints[:, 2] > 0.3) & modelled
    kp_err = np.linalg.norm(obs.keypoints[seen, :2] - uv[seen], axis=1)
    # the same photo with a known camera distance (a capture rig's, or EXIF's): the scale cue one photo lacks
    depth = float(true_cam[pelvis, 2])
    fit_d = fit_body_keypoints(body, obs.keypoints, cv["width"], cv["height"], focal_px=f,
                               mask=obs.mask if SILHOUETTE else None, distance_m=depth)
    tpose_d = body.forward(shape=fit_d.shape, pose=arm_pose(names, body.forward(
        shape=fit_d.shape, dtype=np.float64).joints, T_POSE_DEG), dtype=np.float64).vertices
    height_d = np.ptp(body.forward(shape=fit_d.shape, dtype=np.float64).vertices[:, 1])
    figures = {
        "pve_t_mm": 1000 * pve.mean(), "pve_t_sc_mm": 1000 * pve_sc.mean(),
        "mpjpe_mm": 1000 * mpjpe.mean(), "pa_mpjpe_mm": 1000 * pa.mean(),
        "height_err_mm": 1000 * abs(heights[1] - heights[0]),
        "pve_t_known_distance_mm": 1000 * np.linalg.norm((tpose_d - tpose_d.mean(0)) - b, axis=1).mean(),
        "height_err_known_distance_mm": 1000 * abs(height_d - heights[0]),
        "mask_iou": mask_iou(obs.mask, meshes_truth) if obs.mask is not None else float("nan"),
        "keypoint_err_px": float(np.median(kp_err)) if len(kp_err) else float("nan"),
        "fit_s": fit.seconds,
    }
    overlay = draw_overlay(obs.photo.pixels, obs.keypoints, obs.mask, None,
                           silhouette=silhouette(fit_posed.vertices, body.faces, type(result.camera).from_opencv(
                               fit.camera["K"], fit.camera["R"], fit.camera["t"], cv["width"], cv["height"])))
    return figures, overlay


def real_photos(folder: Path) -> list[dict]:
    from fiton_usd.capture.keypoints import read_keypoints
    from fiton_usd.capture.masks import read_mask

    rows = []
    for photo in sorted(p for p in folder.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png", ".tif", ".exr")
                        and not p.stem.endswith("_mask")):
        obs = observe(photo)
        row = {"photo": photo.name}
        mask = folder / f"{photo.stem}_mask.png"
        if mask.exists() and obs.mask is not None:
            row["mask_iou"] = mask_iou(obs.mask, read_mask(mask, obs.mask.shape))
        kpf = folder / f"{photo.stem}_keypoints.json"
        if kpf.exists():
            truth = read_keypoints(kpf)[0]
            seen = (truth[:, 2] > 0) & (obs.keypoints[:, 2] > 0.3)
            row["keypoint_err_px"] = float(np.median(np.linalg.norm(obs.keypoints[seen, :2] - truth[seen, :2], axis=1)))
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=20)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--out", type=Path, default=ROOT / "renders" / "eval")
    parser.add_argument("--photos", type=Path, help="a folder of real photos to score as well")
    parser.add_argument("--no-silhouette", action="store_true", help="keypoints only (no shape refinement)")
    args = parser.parse_args(argv)
    global SILHOUETTE
    SILHOUETTE = not args.no_silhouette
    body = models.load("open-body")
    prob = _Problem(body)
    rng = np.random.default_rng(args.seed)
    rows, overlays = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.cases):
            case = synthetic_case(body, rng, Path(tmp), i)
            figures, overlay = score(body, case, prob)
            rows.append(figures)
            overlays.append(overlay[::2, ::2])
            print(f"case {i:2d}: " + ", ".join(f"{k} {v:.1f}" if "iou" not in k else f"{k} {v:.3f}"
                                                for k, v in figures.items()), flush=True)
    keys = list(rows[0])
    medians = {k: float(np.nanmedian([r[k] for r in rows])) for k in keys}
    targets = {"pve_t_mm": 15.0, "mask_iou": 0.92, "keypoint_err_px": 6.0, "height_err_mm": 20.0}
    lines = ["# Photo → avatar evaluation", "", f"{args.cases} synthetic cases, seed {args.seed}.", "",
             "| figure | median | target | met |", "| --- | --- | --- | --- |"]
    higher_is_better = {"mask_iou"}
    missed = []
    for k in keys:
        t = targets.get(k)
        if t is None or np.isnan(medians[k]):
            met = "" if t is None else "n/a"
        else:
            met = "yes" if (medians[k] >= t if k in higher_is_better else medians[k] <= t) else "no"
        if met == "no":
            missed.append(k)
        lines.append(f"| {k} | {medians[k]:.3f} | {'' if t is None else t} | {met} |")
    if args.photos:
        lines += ["", "## Real photos", "", "| photo | mask IoU | keypoint error (px) |", "| --- | --- | --- |"]
        for row in real_photos(args.photos):
            lines.append(f"| {row['photo']} | {row.get('mask_iou', '')} | {row.get('keypoint_err_px', '')} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.md").write_text("\n".join(lines) + "\n")
    write_image(args.out / "overlays.png", contact_sheet(overlays, columns=5))
    print("\n".join(lines))
    if missed:
        print(f"targets missed: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
