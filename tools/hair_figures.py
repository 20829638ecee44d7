"""The hair figures of the photo evaluation (tools/eval_photo.py): style class, colour, head-region IoU.

- **Style class**: a style's (length, volume, tied) classes from the catalogue. A build is right
  when the style it grew has the true style's classes, or when both are bald; and right as the
  photo shows it when a tied true style (its tail behind the head) is read as a flat style
  above the chin.
- **Colour**: ΔE2000 between the true hair's colour and the grown hair's, each the fibre's
  multiple-scattering albedo of its melanin (:func:`fiton_usd.hair.photo.melanin_colour`): what
  Mitsuba's hair BSDF makes of it, so a reading that is right in melanin is right here.
- **Head-region IoU**: the person mask of the photo (``fiton_usd.capture.observe``'s, as the build
  sees it; the renderer's alpha covers the scene's walls and floor too) against the built avatar's
  silhouette, both above the shoulder line (the fitted body's shoulder joints
  projected by the fitted camera: the photo's own frame; the true body's joints live in the
  renderer's frame, which its stage preparation moves). The avatar is read from its written stage
  as plain UsdSkel skins it (meshes and BasisCurves at the photo clip's time) and drawn through the
  fitted camera: meshes by
  :func:`fiton_usd.render.raster.silhouette`, strands as lines :data:`SUPERSAMPLE` times finer than
  the photo, at their width (at least a sub-pixel's), then averaged back to the photo's pixels
  (covered where more than half is). The same with the hair prims left out is the bald figure.
"""

from __future__ import annotations

import numpy as np

#: Strands are drawn this many times finer than the photo, then averaged: a strand 0.1 px wide
#: covers a tenth of a pixel, not a whole one.
SUPERSAMPLE = 4
#: A pixel is covered when more than this share of it is (the mask's alpha is thresholded alike).
COVERED = 0.5


def style_class(style_id: str | None) -> tuple | None:
    """``(length, volume, tied)`` of a catalogue style (None: bald)."""
    if style_id is None:
        return None
    from fiton_usd.hair.catalog import load_style

    style = load_style(style_id)
    return style.length, style.volume, style.tied


def frontal_classes(style_id: str | None) -> set:
    """The classes a front photo can show of a style: its own, and for a tied style (a ponytail or a braid
    gathered behind the head, its tail hidden) a flat style that ends above the chin."""
    own = style_class(style_id)
    if own is None or not own[2]:
        return {own}
    return {own} | {(length, "flat", False) for length in ("cropped", "short", "ears")}


def style_figures(report: dict, truth: dict) -> dict:
    """``hair_style_true``/``hair_style_fit``, ``hair_class_correct`` (1/0: the grown style has the true
    style's classes) and ``hair_class_frontal`` (1/0: it has classes a front photo of the true style shows,
    :func:`frontal_classes`) for one build."""
    record = report.get("hair") or {}
    fit = record.get("style")
    true = truth["hair"]["style"]
    return {"hair_style_true": true or "bald", "hair_style_fit": fit or "bald",
            "hair_class_correct": float(style_class(fit) == style_class(true)),
            "hair_class_frontal": float(style_class(fit) in frontal_classes(true))}


def colour_delta_e(report: dict, truth: dict) -> float:
    """ΔE2000 between the true and the grown hair's albedo (NaN when either is bald)."""
    from fiton_usd.assemble.colour import delta_e2000, srgb_to_lab
    from fiton_usd.hair.photo import melanin_colour
    from fiton_usd.imageio import linear_to_srgb

    colour = ((report.get("hair") or {}).get("colour")) or {}
    if truth["hair"]["style"] is None or "eumelanin" not in colour:
        return float("nan")
    fit = linear_to_srgb(melanin_colour(colour["eumelanin"], colour["pheomelanin"]))
    true = linear_to_srgb(melanin_colour(truth["hair"]["eumelanin"], truth["hair"]["pheomelanin"]))
    return float(delta_e2000(srgb_to_lab(np.asarray(true, dtype=np.float64)),
                             srgb_to_lab(np.asarray(fit, dtype=np.float64))))


def shoulder_row(model, shape, pose, translation, camera: dict, size: tuple[int, int]) -> float:
    """The shoulder line's image row: the base of the neck (the ``neck_01`` joint, level with the top of
    the shoulders; the shoulder joints lie lower, where sleeves and collars widen the person) of the
    body ``shape``, ``pose``, ``translation`` (a fit's), projected by its ``camera`` (OpenCV ``K``,
    ``R``, ``t``) at ``size`` (width, height)."""
    from fiton_usd.render.camera import Camera

    cam = Camera.from_opencv(np.asarray(camera["K"]), np.asarray(camera["R"]), np.asarray(camera["t"]), *size)
    joints = model.forward(shape=np.asarray(shape), pose=np.asarray(pose), dtype=np.float64).joints.reshape(-1, 3)
    joints = joints + np.asarray(translation, dtype=np.float64).reshape(1, 3)
    names = list(model.joint_names)
    return float(cam.project(joints[[names.index("neck_01")]])[0, 1])


def _strand_coverage(curves: list[tuple[np.ndarray, np.ndarray, np.ndarray]], camera) -> np.ndarray:
    """``(H, W) float``: the share of each pixel the strands ``(points, counts, widths)`` cover."""
    import cv2

    h, w = camera.height, camera.width
    fine = np.zeros((h * SUPERSAMPLE, w * SUPERSAMPLE), dtype=np.uint8)
    cv = camera.opencv()
    focal = float(cv["K"][0, 0]) * SUPERSAMPLE
    for points, counts, widths in curves:
        depth = points @ cv["R"].T[:, 2] + cv["t"][2]
        px = camera.project(points) * SUPERSAMPLE
        thick = np.maximum(1, np.round(focal * widths / np.maximum(depth, 1e-3))).astype(int)
        start = 0
        for n in counts:
            line = np.round(px[start:start + n]).astype(np.int32)
            t = int(thick[start:start + n].mean())
            cv2.polylines(fine, [line.reshape(-1, 1, 2)], False, 1, thickness=t)
            start += n
    return fine.reshape(h, SUPERSAMPLE, w, SUPERSAMPLE).mean(axis=(1, 3))


def person_mask(photo) -> np.ndarray:
    """``(H, W) bool``: the person mask of ``photo`` as ``fiton build`` detects it, at the photo's size."""
    import cv2

    from fiton_usd.capture import observe

    obs = observe(photo)
    mask = np.asarray(obs.mask, dtype=np.uint8)
    if mask.shape != (obs.photo.height, obs.photo.width):
        mask = cv2.resize(mask, (obs.photo.width, obs.photo.height), interpolation=cv2.INTER_NEAREST)
    return mask > 0


def fan_triangles(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """``(T, 3)`` triangles of polygons given as USD ``faceVertexCounts`` and ``faceVertexIndices`` (fans)."""
    from fiton_usd.geometry import fan_triangulate

    return fan_triangulate(counts, indices)


def head_region_iou(stage_path, fit_camera: dict, true_mask: np.ndarray, row: float) -> tuple[float, float]:
    """``(with hair, bald)`` IoU of the avatar's silhouette and ``true_mask`` above image row ``row``."""
    from pxr import Usd, UsdGeom

    from fiton_usd.render.camera import Camera
    from fiton_usd.render.raster import silhouette
    from fiton_usd.usd.skel import skinned_points

    h, w = true_mask.shape
    camera = Camera.from_opencv(np.asarray(fit_camera["K"]), np.asarray(fit_camera["R"]),
                                np.asarray(fit_camera["t"]), w, h)
    stage = Usd.Stage.Open(str(stage_path))
    time = stage.GetStartTimeCode()
    body = np.zeros((h, w), dtype=bool)
    for path, points in skinned_points(stage, time).items():
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
        body |= silhouette(points, fan_triangles(counts, indices), camera)
    curves = []
    for path, points in skinned_points(stage, time, schema=UsdGeom.BasisCurves).items():
        prim = UsdGeom.BasisCurves(stage.GetPrimAtPath(path))
        counts = np.asarray(prim.GetCurveVertexCountsAttr().Get())
        widths = np.asarray(prim.GetWidthsAttr().Get(), dtype=np.float64)
        if len(widths) != len(points):
            widths = np.full(len(points), float(widths.mean()) if len(widths) else 1e-4)
        curves.append((points, counts, widths))
    hair = _strand_coverage(curves, camera) > COVERED if curves else np.zeros((h, w), bool)
    region = np.arange(h)[:, None] < row
    truth = true_mask & region

    def iou(avatar):
        avatar = avatar & region
        union = (avatar | truth).sum()
        return float((avatar & truth).sum() / union) if union else float("nan")

    return iou(body | hair), iou(body)
