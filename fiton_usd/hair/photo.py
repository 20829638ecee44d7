"""Hair from one photo: its segment, its colour (de-lit; melanin for the hair BSDF), the closest catalogue style.

Segmenting (classic vision, no network weights)
    Everything happens on a crop around the head, resampled so the face is
    :data:`CROP_FACE_WIDTH_PX` wide (GrabCut's cost then does not grow with
    the photo). The face oval (MediaPipe's ``FACEMESH_FACE_OVAL``) is never
    hair, nor is skin: pixels near the face's own skin colour (the cheeks,
    forehead and nose regions of :mod:`fiton_usd.assemble.skin`, in CIELAB after
    de-lighting) with a wide lightness tolerance for shading
    (:data:`SKIN_TOLERANCE`). The **crown** — the person mask above the face
    oval's top, over the face's width — is the seed: a bald head's crown is
    skin, a head of hair's is not (:data:`MIN_CROWN_HAIR_SHARE`). The crown's
    non-skin pixels give the hair's colour model; the head region's pixels are
    clustered in CIELAB (k-means, :data:`COLOUR_CLUSTERS`) and clusters near
    that model are probable hair, the crown's core is certain hair, the face,
    skin and backdrop certain background; GrabCut (OpenCV) settles the rest.
    What stays is hair connected to the crown, never inside the face oval.

Colour
    The hair's pixels (the segment's inside, eroded off its edge so the
    backdrop does not mix in) are multiplied by the skin estimator's
    ``photo_gain_linear`` (grey-world exposure and white balance, see
    :mod:`fiton_usd.assemble.skin`); highlights and deep shadows beyond
    :data:`COLOUR_TRIM_SIGMA` robust sigmas in lightness are dropped and the
    per-channel median of the rest, in linear light, is the de-lit colour: the
    display colour. For Mitsuba's ``hair`` BSDF (Chiang et al. 2016) the colour
    is read as the fibre's multiple-scattering albedo ``c``: Chiang et al.'s
    Eq. 9 (pbrt-v3's ``SigmaAFromReflectance``) gives the absorption
    ``σa = (ln c / f(βn))²`` at the BSDF's azimuthal roughness βn, and the
    melanin pair is the one whose absorption ``eu·σ_eu + ph·σ_ph`` (Mitsuba's
    and pbrt's pigment coefficients, :data:`EUMELANIN_SIGMA_A`,
    :data:`PHEOMELANIN_SIGMA_A`) gives the colour closest to the observed one in
    CIELAB (a bounded least-squares fit in log concentration). Pure melanin
    cannot make every colour (a saturated red or a dyed blue): the fit's
    ΔE2000 to the display colour is in the figures.

Style
    Three measures in units of the face (MediaPipe landmarks) and the
    shoulders (BODY_25 keypoints): **length**, the hair's lowest extent beside
    the face, as a position on :data:`~fiton_usd.hair.LENGTH_CLASSES` between
    anchors (brows: short, the nose's base: ears, just below the chin: chin,
    the shoulder line: shoulders, a face height below it: long); **volume**,
    the hair's widest extent over the face's width and its height over the
    forehead, as a position on :data:`~fiton_usd.hair.VOLUME_CLASSES`;
    **tied**, hair below the ears on one side only (a braid or a ponytail
    brought over a shoulder). A tied style seen from the front shows its
    gathered hair close to the skull: unless a tail is seen it is expected to
    look short. Each catalogue style is scored by a Gaussian of its distance to
    the measures (:data:`STYLE_SIGMA`); the best and the runner-up are kept.
    A parting is too fine to see at full-body photo sizes (a face 40-80 px
    wide) and is not measured.

A head cut off at the top of the frame, not seen (no face landmarks) or bald
gives ``present=False`` and says why in the figures' ``warnings``.
"""

from __future__ import annotations

import importlib.util
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import MissingDependencyError, ShapeError
from ..imageio import linear_to_srgb, srgb_to_linear
from ._types import LENGTH_CLASSES, VOLUME_CLASSES, HairColour, HairStyle

log = logging.getLogger(__name__)

__all__ = ["HairReading", "read_hair", "hair_segment", "hair_colour_from_srgb", "melanin_colour",
           "score_styles", "EUMELANIN_SIGMA_A", "PHEOMELANIN_SIGMA_A", "CROP_FACE_WIDTH_PX"]

#: Pigment absorption per unit concentration, linear RGB (Chiang et al. 2016, Sec. 4.1; the values of
#: Mitsuba 3's ``hair`` plugin and pbrt-v3's ``HairBSDF::SigmaAFromConcentration``).
EUMELANIN_SIGMA_A = np.array([0.419, 0.697, 1.37])
PHEOMELANIN_SIGMA_A = np.array([0.187, 0.4, 1.05])
#: Azimuthal roughness βn of the BSDF the colour is fitted for (Mitsuba's default, 0.3).
AZIMUTHAL_ROUGHNESS = 0.3
#: Longitudinal roughness written into the :class:`HairColour` (Mitsuba's default).
LONGITUDINAL_ROUGHNESS = 0.3
#: Melanin concentrations the fit may use: 0 (white hair) to 8 (the blackest hair, Chiang et al. Fig. 8
#: stops at 8; beyond it the colour is black to 0.1 %).
MELANIN_RANGE = (1e-3, 8.0)

#: The head crop is resampled so the face oval (landmarks 234-454) is this wide: GrabCut's cost is fixed.
CROP_FACE_WIDTH_PX = 64.0
#: The crop reaches this many face widths either side of the face's centre (an afro is about 2.2 wide) ...
CROP_HALF_WIDTH = 2.4
#: ... and this many face heights above the face oval's top (an afro stands about 1 face height above it) ...
CROP_ABOVE = 1.4
#: ... and this many face heights below the shoulder line (long hair reaches the chest).
CROP_BELOW_SHOULDERS = 1.6
#: Without shoulder keypoints the shoulder line is this many face heights below the chin (adult average).
SHOULDERS_BELOW_CHIN = 0.75

#: Skin: within these CIELAB tolerances of the face's skin median (L, a, b), or :data:`SKIN_SIGMA` robust
#: sigmas of the face's skin if wider. Lightness is wide for shading (a bald scalp in these renders is
#: 8-10 L darker than the cheeks); a and b are where most hair colours part from skin.
SKIN_TOLERANCE = (15.0, 6.0, 6.0)
SKIN_SIGMA = 2.0
#: Face regions (:data:`fiton_usd.assemble.skin.FACE_REGIONS`) the skin reference is sampled from.
SKIN_REFERENCE_REGIONS = ("nose", "right_cheek", "left_cheek")
#: The crown (person mask above the face oval, over the face's width) must be this share non-skin for hair.
MIN_CROWN_HAIR_SHARE = 0.35
#: The crown must be at least this many face-width² in area to judge (else the top of the head is not seen).
MIN_CROWN_AREA = 0.03
#: Hair's colour model: within this many robust sigmas of the crown's hair, with floors (L, a, b).
HAIR_COLOUR_SIGMA = 3.0
HAIR_COLOUR_FLOOR = (10.0, 5.0, 5.0)
#: k-means clusters over the head region's CIELAB (the hair's clusters become probable hair).
COLOUR_CLUSTERS = 6
#: GrabCut runs on CIELAB with a and b scaled by this (L spans 0-255): hue differences weigh as much as
#: lightness ones.
GRABCUT_CHROMA_GAIN = 3.0
#: Hair may reach this many face widths past the person mask (a segmentation that cut a halo or curtain).
BEYOND_MASK = 0.35
#: GrabCut iterations on the crop's undecided box (each about 50-100 ms at the crop's size).
GRABCUT_ITERATIONS = 3
#: Hair pixels further than this many robust sigmas in lightness from the median are highlights or
#: shadows, left out of the colour.
COLOUR_TRIM_SIGMA = 2.0
#: A segment smaller than this share of the face's area is no hair.
MIN_HAIR_AREA = 0.08

#: Length anchors: the lowest extent's position on LENGTH_CLASSES; the chin anchor sits this many face
#: heights below the chin, the long anchor this many below the shoulder line.
CHIN_ANCHOR_BELOW = 0.15
LONG_ANCHOR_BELOW = 0.9
#: Volume anchors: hair width over face width for flat, full, big (a skull with flat hair is about 1.25
#: face-oval widths; an afro 2 or more).
VOLUME_WIDTH_ANCHORS = (1.3, 1.6, 2.1)
#: ... and hair height above the face oval's top, in face heights (the bald skull is about 0.35). Big
#: hair starts where the catalogue's flat and full styles end: photographed (tools/eval_photo.py's
#: dressed set) they reach 0.25-0.52 face heights over the oval, afro01 0.55-0.72 (its shell stands
#: 2.1 cm off the skull, the others 0.5-0.8 cm); a real afro stands higher still.
VOLUME_HEIGHT_ANCHORS = (0.36, 0.46, 0.6)
#: A side with less than this share of the other side's hair below the ears is bare (a tail on one side).
TIED_SIDE_RATIO = 0.25
#: Hair below the ears on a side must cover this share of a face width² to count as a side's hair.
SIDE_HAIR_MIN_AREA = 0.05
#: Style scores: exp(-d²/2) with d the distance over these scales (length classes, volume classes, tied 0-1).
#: Length is the class a viewer names first; volume is read less surely (a flat and a full style differ
#: by a few centimetres a side).
STYLE_SIGMA = {"length": 0.5, "volume": 0.8, "tied": 0.5}
#: A big style's (an afro's) length scale: its bulk, not its strands' length, sets its lowest extent.
BIG_STYLE_LENGTH_SIGMA = 1.5

#: Brow pixels darker than the skin by this much CIELAB lightness are brow hair.
BROW_CONTRAST_L = 6.0

#: Until ``fiton_usd.hair.catalog`` is committed: the attributes of ``catalog/hair/styles.json`` (c61f5bb).
#: TODO: drop once hair.catalog.styles() is in every checkout (it is read first when present).
_ANNOUNCED_STYLES = (
    HairStyle("afro01", length="short", volume="big"),
    HairStyle("bob01", length="chin", volume="full"),
    HairStyle("bob02", length="chin", volume="full"),
    HairStyle("braid01", length="long", volume="flat", tied=True),
    HairStyle("long01", length="long", volume="flat"),
    HairStyle("ponytail01", length="shoulders", volume="flat", tied=True),
    HairStyle("short01", length="short", volume="full"),
    HairStyle("short02", length="ears", volume="full"),
    HairStyle("short03", length="ears", volume="flat"),
    HairStyle("short04", length="cropped", volume="flat"),
)

_FACE_OVAL = (10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377, 152,
              148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109)
_FACE_TOP, _CHIN, _FACE_RIGHT, _FACE_LEFT, _NOSE_BASE = 10, 152, 234, 454, 2
_BROWS = ((46, 53, 52, 65, 55, 70, 63, 105, 66, 107), (276, 283, 282, 295, 285, 300, 293, 334, 296, 336))
_SHOULDERS = (2, 5)  # BODY_25 right, left
_KEYPOINT_MIN_CONFIDENCE = 0.3


@dataclass
class HairReading:
    """What the photo shows of the person's hair.

    Attributes:
        present: hair was found (False: bald, the head cut off or not seen; ``figures["warnings"]`` says).
        style: the closest catalogue style id, or None when not present.
        runner_up: the next closest style id, or None.
        colour: the hair's :class:`~fiton_usd.hair.HairColour` (de-lit display colour and melanin), or None.
        eyebrow_colour: the brows' de-lit sRGB ``(r, g, b)`` in [0, 1], or None without face landmarks.
        figures: JSON-ready: ``segment`` (area in px, share of the head region, share of the face),
            ``colour`` (lit and de-lit sRGB, melanin, the melanin fit's ΔE2000), ``evidence`` (length,
            volume and tied measures), ``scores`` (per style), ``style``/``runner_up`` with their scores,
            ``eyebrows``, ``seconds`` and ``warnings``.
        segment: ``(H, W) bool`` the hair's pixels in the photo (for overlays; not in the figures), or None
            when the head was not read.
    """

    present: bool
    style: str | None = None
    runner_up: str | None = None
    colour: HairColour | None = None
    eyebrow_colour: tuple[float, float, float] | None = None
    figures: dict = field(default_factory=dict)
    segment: np.ndarray | None = field(default=None, repr=False)


def _styles() -> tuple[HairStyle, ...]:
    """The catalogue's hair styles (``hair.catalog.styles()`` when it exists, else :data:`_ANNOUNCED_STYLES`)."""
    if importlib.util.find_spec(f"{__package__}.catalog") is not None:
        from . import catalog

        listed = catalog.styles()
        listed = list(listed.values()) if isinstance(listed, dict) else list(listed)
        hair = tuple(s for s in listed if getattr(s, "kind", "hair") == "hair")
        if hair:
            return hair
    return _ANNOUNCED_STYLES


def _check(name: str, array, shape: tuple) -> np.ndarray | None:
    if array is None:
        return None
    a = np.asarray(array, dtype=np.float64)
    if a.ndim != len(shape) or any(want is not None and got < want for got, want in zip(a.shape, shape, strict=True)):
        raise ShapeError(f"{name} must have shape {tuple('N' if s is None else s for s in shape)}, got {a.shape}")
    return a


def _cv2():
    try:
        import cv2
    except ModuleNotFoundError as exc:
        raise MissingDependencyError("reading hair from a photo needs OpenCV: "
                                     "pip install 'fiton-usd[capture]'") from exc
    return cv2


def _lab(linear: np.ndarray) -> np.ndarray:
    from ..assemble.colour import linear_to_lab

    return linear_to_lab(linear)


def _robust(lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    centre = np.median(lab, axis=0)
    return centre, 1.4826 * np.median(np.abs(lab - centre), axis=0)


def _within(lab: np.ndarray, centre: np.ndarray, tolerance: np.ndarray) -> np.ndarray:
    return np.sum(((lab - centre) / tolerance) ** 2, axis=-1) <= 1.0


# --- melanin ------------------------------------------------------------------------------------------

def _albedo_factor(beta_n: float) -> float:
    """Chiang et al. 2016 Eq. 9's denominator: ``σa = (ln c / f(βn))²``."""
    return (5.969 - 0.215 * beta_n + 2.532 * beta_n ** 2 - 10.73 * beta_n ** 3 + 5.574 * beta_n ** 4
            + 0.245 * beta_n ** 5)


def melanin_colour(eumelanin: float, pheomelanin: float, *, beta_n: float = AZIMUTHAL_ROUGHNESS) -> np.ndarray:
    """The multiple-scattering albedo (linear RGB) of hair with these melanin concentrations (Chiang Eq. 9 inverted)."""
    sigma_a = eumelanin * EUMELANIN_SIGMA_A + pheomelanin * PHEOMELANIN_SIGMA_A
    return np.exp(-np.sqrt(sigma_a) * _albedo_factor(beta_n))


def hair_colour_from_srgb(display_srgb, *, beta_n: float = AZIMUTHAL_ROUGHNESS) -> tuple[HairColour, float]:
    """The :class:`HairColour` whose melanin pair looks closest to ``display_srgb`` (de-lit sRGB, [0, 1]).

    Returns:
        The colour (``display_srgb`` kept as given) and the ΔE2000 between it and the fitted melanin's colour.
    """
    from scipy.optimize import least_squares

    from ..assemble.colour import delta_e2000, srgb_to_lab

    target_srgb = np.clip(np.asarray(display_srgb, dtype=np.float64), 0.0, 1.0)
    target = srgb_to_lab(target_srgb)
    linear = np.clip(srgb_to_linear(target_srgb).astype(np.float64), 1e-4, 0.999)
    # start: the least-squares melanin pair of the absorption Chiang's Eq. 9 gives
    sigma_a = (np.log(linear) / _albedo_factor(beta_n)) ** 2
    basis = np.stack([EUMELANIN_SIGMA_A, PHEOMELANIN_SIGMA_A], 1)
    start = np.clip(np.linalg.lstsq(basis, sigma_a, rcond=None)[0], *MELANIN_RANGE)
    lo, hi = np.log(MELANIN_RANGE[0]), np.log(MELANIN_RANGE[1])

    def residual(log_c):
        return _lab(melanin_colour(*np.exp(log_c), beta_n=beta_n)) - target

    fit = least_squares(residual, np.log(start), bounds=([lo, lo], [hi, hi]))
    eu, ph = (float(v) for v in np.exp(fit.x))
    de = float(delta_e2000(target, _lab(melanin_colour(eu, ph, beta_n=beta_n))))
    colour = HairColour(display_srgb=tuple(float(c) for c in target_srgb), eumelanin=round(eu, 4),
                        pheomelanin=round(ph, 4), roughness=LONGITUDINAL_ROUGHNESS)
    return colour, de


# --- the segment -------------------------------------------------------------------------------------

@dataclass
class _Head:
    """The head's frame in the crop: landmark positions (crop pixels), the face's width and height."""

    face: np.ndarray
    centre_x: float
    face_width: float
    face_height: float
    top_y: float
    chin_y: float
    nose_base_y: float
    brow_y: float
    shoulder_y: float


def _head(face: np.ndarray, shoulder_y: float | None) -> _Head:
    xy = face[:, :2]
    oval = xy[list(_FACE_OVAL)]
    width = float(np.linalg.norm(xy[_FACE_LEFT] - xy[_FACE_RIGHT]))
    height = float(np.linalg.norm(xy[_FACE_TOP] - xy[_CHIN]))
    brow = float(np.mean([xy[list(b)][:, 1].mean() for b in _BROWS]))
    chin = float(xy[_CHIN, 1])
    shoulders = chin + SHOULDERS_BELOW_CHIN * height if shoulder_y is None else float(shoulder_y)
    return _Head(xy, float(oval[:, 0].mean()), width, height, float(xy[_FACE_TOP, 1]), chin,
                 float(xy[_NOSE_BASE, 1]), brow, max(shoulders, chin + 0.2 * height))


def _shoulder_y(keypoints: np.ndarray | None) -> float | None:
    if keypoints is None:
        return None
    seen = [keypoints[i, 1] for i in _SHOULDERS if keypoints[i, 2] >= _KEYPOINT_MIN_CONFIDENCE]
    return float(np.mean(seen)) if seen else None


def _polygon(points: np.ndarray, shape: tuple[int, int], grow: float = 0.0) -> np.ndarray:
    from ..assemble.skin import _convex_polygon

    return _convex_polygon(points, shape, grow=grow)


def hair_segment(crop: np.ndarray, *, head: _Head, person: np.ndarray, gain: np.ndarray) -> tuple[np.ndarray, dict]:
    """The hair's pixels in a head crop (see the module docstring, "Segmenting").

    Args:
        crop: ``(h, w, 3) float32`` sRGB of the head crop.
        head: the head's frame in crop pixels.
        person: ``(h, w) bool`` the person mask over the crop.
        gain: ``(3,)`` the de-lighting gain (linear).

    Returns:
        ``(h, w) bool`` hair (empty when the crown is skin) and figures (crown share, skin reference,
        what GrabCut was seeded with).
    """
    from scipy import ndimage
    from scipy.cluster.vq import kmeans2

    from ..assemble.skin import FACE_REGIONS, skin_pixels

    cv2 = _cv2()
    h, w = crop.shape[:2]
    fw, fh = head.face_width, head.face_height
    lab = _lab(srgb_to_linear(np.clip(crop, 0, 1)).astype(np.float64) * gain)
    figures: dict = {}
    oval = _polygon(head.face[list(_FACE_OVAL)], (h, w), grow=1.0)

    # the face's skin, the reference every "is it skin" question asks: cheeks and nose (a fringe may
    # cover the forehead)
    regions = np.zeros((h, w), dtype=bool)
    for name in SKIN_REFERENCE_REGIONS:
        regions |= _polygon(head.face[list(FACE_REGIONS[name])], (h, w))
    is_skin, centre = skin_pixels(lab[regions])
    skin = np.zeros((h, w), dtype=bool)
    if is_skin.sum() >= 20:
        centre, sigma = _robust(lab[regions][is_skin])
        tolerance = np.maximum(SKIN_SIGMA * sigma, SKIN_TOLERANCE)
        skin = _within(lab, centre, tolerance)
        figures["skin_lab"] = [round(float(v), 2) for v in centre]
    else:
        figures["skin_lab"] = None

    # the crown: the person above the face oval's top, over the face's width
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    above = ys < head.top_y - 0.04 * fh
    crown = person & above & (np.abs(xs - head.centre_x) < 0.5 * fw) & ~oval
    crown_area = float(crown.sum()) / fw ** 2
    crown_hair = crown & ~skin
    share = float(crown_hair.sum() / crown.sum()) if crown.any() else 0.0
    figures.update({"crown_area_face_widths2": round(crown_area, 4), "crown_hair_share": round(share, 4)})
    empty = np.zeros((h, w), dtype=bool)
    if crown_area < MIN_CROWN_AREA or share < MIN_CROWN_HAIR_SHARE:
        return empty, figures

    # the hair's colour model, from the crown; the head region's colours clustered in CIELAB
    hair_centre, hair_sigma = _robust(lab[crown_hair])
    hair_tolerance = np.maximum(HAIR_COLOUR_SIGMA * hair_sigma, HAIR_COLOUR_FLOOR)
    figures["crown_hair_lab"] = [round(float(v), 2) for v in hair_centre]
    grown = ndimage.binary_dilation(person, iterations=max(1, round(BEYOND_MASK * fw)))
    region = grown & ~oval & (ys < head.shoulder_y + CROP_BELOW_SHOULDERS * fh)
    near = np.zeros((h, w), dtype=bool)
    pixels = lab[region]
    if len(pixels) >= COLOUR_CLUSTERS * 4:
        rng = np.random.default_rng(0)
        sample = pixels[rng.choice(len(pixels), size=min(len(pixels), 4000), replace=False)]
        centres, _ = kmeans2(sample, COLOUR_CLUSTERS, minit="++", seed=0)
        nearest = np.argmin(((pixels[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
        hairy = _within(centres, hair_centre, hair_tolerance)
        near[region] = hairy[nearest] | _within(pixels, hair_centre, hair_tolerance)
    near &= ~skin

    # GrabCut: crown core certain hair, face/skin/backdrop certain background
    labels = np.full((h, w), cv2.GC_BGD, dtype=np.uint8)
    labels[grown] = cv2.GC_PR_BGD
    labels[near] = cv2.GC_PR_FGD
    core = ndimage.binary_erosion(crown_hair, iterations=1)
    if core.sum() < 10:
        core = crown_hair
    labels[core] = cv2.GC_FGD
    labels[oval | (skin & person & ~crown_hair)] = cv2.GC_BGD
    # GrabCut's colour models over CIELAB with chroma stretched: blond hair and light skin are
    # neighbours in RGB but part in hue
    image = np.clip(np.stack([lab[..., 0] * 2.55, 128 + GRABCUT_CHROMA_GAIN * lab[..., 1],
                              128 + GRABCUT_CHROMA_GAIN * lab[..., 2]], -1), 0, 255).astype(np.uint8)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    # only the undecided pixels' box (and a margin of backdrop for its colour model) goes to GrabCut
    rows, cols = np.nonzero(labels != cv2.GC_BGD)
    r0, r1 = max(0, rows.min() - 6), min(h, rows.max() + 7)
    c0, c1 = max(0, cols.min() - 6), min(w, cols.max() + 7)
    box = labels[r0:r1, c0:c1].copy()
    try:
        cv2.grabCut(np.ascontiguousarray(image[r0:r1, c0:c1]), box, None, bgd, fgd, GRABCUT_ITERATIONS,
                    cv2.GC_INIT_WITH_MASK)
        labels[r0:r1, c0:c1] = box
        hair = np.isin(labels, (cv2.GC_FGD, cv2.GC_PR_FGD))
        figures["grabcut"] = True
    except cv2.error as exc:  # a degenerate seed (one label only): the colour model's pixels
        log.warning("hair: GrabCut failed (%s); keeping the colour model's pixels", exc)
        hair = near | core
        figures["grabcut"] = False
    hair &= grown
    # highlights and dark streaks GrabCut left out inside the hair are hair too
    hair = ndimage.binary_fill_holes(ndimage.binary_opening(hair, iterations=1) | core) & ~oval
    # hair is one piece with the crown
    parts, _ = ndimage.label(hair)
    keep = np.unique(parts[core & hair])
    hair = np.isin(parts, keep[keep > 0])
    return hair, figures


# --- the style ---------------------------------------------------------------------------------------

def _position(value: float, anchors, positions) -> float:
    return float(np.interp(value, anchors, positions))


def _evidence(hair: np.ndarray, head: _Head) -> dict:
    """Length, volume and tied measures of a hair segment (crop pixels; see the module docstring, "Style")."""
    fw, fh = head.face_width, head.face_height
    ys, xs = np.nonzero(hair)
    ys, xs = ys + 0.5, xs + 0.5
    # the lowest extent beside the face (under the face, the neck and chest are not hair's length)
    side = np.abs(xs - head.centre_x) > 0.35 * fw
    rows = ys[side] if side.sum() >= 10 else ys
    lowest = float(np.quantile(rows, 0.99)) if len(rows) else head.top_y
    anchors = (head.brow_y, head.nose_base_y, head.chin_y + CHIN_ANCHOR_BELOW * fh, head.shoulder_y,
               head.shoulder_y + LONG_ANCHOR_BELOW * fh)
    length = _position(lowest, anchors, (1, 2, 3, 4, 5))
    # cropped: hair that stops above the brows and barely stands off the skull
    top = float(np.quantile(ys, 0.01))
    height = (head.top_y - top) / fh
    if lowest < head.brow_y:
        length = _position(height, (0.38, 0.5), (0, 1))
    # volume: widest extent above the chin, and height over the forehead
    upper = ys < head.chin_y
    width = float(np.quantile(xs[upper], 0.995) - np.quantile(xs[upper], 0.005)) / fw if upper.sum() > 10 else 0.0
    volume = max(_position(width, VOLUME_WIDTH_ANCHORS, (0, 1, 2)), _position(height, VOLUME_HEIGHT_ANCHORS, (0, 1, 2)))
    # tied: hair below the ears on one side only
    below = ys > head.nose_base_y
    right = float((below & (xs < head.centre_x - 0.35 * fw)).sum()) / fw ** 2
    left = float((below & (xs > head.centre_x + 0.35 * fw)).sum()) / fw ** 2
    more, less = max(left, right), min(left, right)
    tail = more >= SIDE_HAIR_MIN_AREA and less < TIED_SIDE_RATIO * more
    return {"lowest_face_heights_below_chin": round((lowest - head.chin_y) / fh, 3),
            "lowest_face_heights_below_shoulders": round((lowest - head.shoulder_y) / fh, 3),
            "length_position": round(length, 3), "length_class": LENGTH_CLASSES[int(round(length))],
            "width_face_widths": round(width, 3), "height_face_heights": round(height, 3),
            "volume_position": round(volume, 3), "volume_class": VOLUME_CLASSES[int(round(volume))],
            "below_ears_right_face_widths2": round(right, 4), "below_ears_left_face_widths2": round(left, 4),
            "tail_seen": bool(tail), "tied": 1.0 if tail else 0.0}


def score_styles(evidence: dict, styles: tuple[HairStyle, ...] | None = None) -> dict[str, float]:
    """Each style's score in (0, 1]: ``exp(-d²/2)`` over the length, volume and tied measures.

    A tied style with no tail seen is expected to look short from the front (its hair is gathered
    behind the head); a big style's length counts less (:data:`BIG_STYLE_LENGTH_SIGMA`).
    """
    styles = _styles() if styles is None else styles
    scores = {}
    for style in styles:
        length = LENGTH_CLASSES.index(style.length)
        if style.tied and not evidence["tail_seen"]:
            length = LENGTH_CLASSES.index("short")
        length_sigma = BIG_STYLE_LENGTH_SIGMA if style.volume == "big" else STYLE_SIGMA["length"]
        d2 = (((evidence["length_position"] - length) / length_sigma) ** 2
              + ((evidence["volume_position"] - VOLUME_CLASSES.index(style.volume)) / STYLE_SIGMA["volume"]) ** 2
              + ((evidence["tied"] - float(style.tied)) / STYLE_SIGMA["tied"]) ** 2)
        scores[style.id] = round(float(np.exp(-d2 / 2)), 6)
    return scores


# --- colours -----------------------------------------------------------------------------------------

def _hair_colour(crop: np.ndarray, hair: np.ndarray, gain: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The hair's lit and de-lit linear colour (trimmed per-channel median) and the pixels used."""
    from scipy import ndimage

    inner = ndimage.binary_erosion(hair, iterations=1)
    if inner.sum() < 20:
        inner = hair
    linear = srgb_to_linear(np.clip(crop[inner], 0, 1)).astype(np.float64)
    lab = _lab(linear * gain)
    centre, sigma = _robust(lab)
    keep = np.abs(lab[:, 0] - centre[0]) <= COLOUR_TRIM_SIGMA * max(sigma[0], 1.0)
    lit = np.median(linear[keep], axis=0)
    return lit, lit * gain, int(keep.sum())


def _eyebrows(photo: np.ndarray, face: np.ndarray, gain: np.ndarray, skin_l: float | None) -> tuple[tuple | None, dict]:
    """The brows' de-lit sRGB: their pixels darker than the skin by :data:`BROW_CONTRAST_L`."""
    shape = photo.shape[:2]
    brow = np.zeros(shape, dtype=bool)
    for idx in _BROWS:
        brow |= _polygon(face[list(idx), :2], shape)
    if brow.sum() < 3:
        return None, {"pixels": int(brow.sum()), "note": "brows too small to read"}
    linear = srgb_to_linear(np.clip(photo[brow], 0, 1)).astype(np.float64) * gain
    lab = _lab(linear)
    dark = lab[:, 0] < (skin_l - BROW_CONTRAST_L if skin_l is not None else np.median(lab[:, 0]))
    note = "brow pixels darker than the skin"
    if dark.sum() < 3:  # no brow hair stands out: the darkest third
        dark = lab[:, 0] <= np.quantile(lab[:, 0], 1 / 3)
        note = "no brow hair darker than the skin: the darkest third of the brow region"
    colour = tuple(float(c) for c in linear_to_srgb(np.clip(np.median(linear[dark], axis=0), 0, 1)))
    return colour, {"pixels": int(brow.sum()), "hair_pixels": int(dark.sum()), "srgb": [round(c, 4) for c in colour],
                    "note": note}


# --- the reader --------------------------------------------------------------------------------------

def _round(values) -> list[float]:
    return [round(float(v), 4) for v in values]


def read_hair(photo: np.ndarray, *, face_landmarks: np.ndarray | None, keypoints: np.ndarray | None,
              person_mask: np.ndarray | None, gain_linear=None) -> HairReading:
    """Read the person's hair from ``photo`` (see the module docstring).

    Args:
        photo: ``(H, W, 3) float32`` sRGB in [0, 1].
        face_landmarks: ``(478, 3)`` (or 468) MediaPipe face-mesh landmarks, x, y in photo pixels; None: the
            face was not seen (no hair is read).
        keypoints: ``(25, 3)`` BODY_25 x, y (pixels), confidence; the shoulders set the length's anchors
            (None: the shoulders are assumed :data:`SHOULDERS_BELOW_CHIN` face heights below the chin).
        person_mask: ``(h, w) bool`` the person (any resolution); None: the whole crop may be hair.
        gain_linear: ``(3,)`` per-channel linear de-lighting gain (the skin estimator's
            ``SkinEstimate.photo_gain_linear``); None: no de-lighting (gain 1).

    Returns:
        A :class:`HairReading`.

    Raises:
        ShapeError: ``photo`` not ``(H, W, 3)``; landmarks, keypoints or gain of the wrong shape.
        MissingDependencyError: OpenCV is not installed.
    """
    started = time.perf_counter()
    photo = np.asarray(photo, dtype=np.float32)
    if photo.ndim != 3 or photo.shape[2] != 3:
        raise ShapeError(f"photo must have shape (H, W, 3), got {photo.shape}")
    face = _check("face_landmarks", face_landmarks, (468, 2))
    kp = _check("keypoints", keypoints, (25, 3))
    gain = np.ones(3) if gain_linear is None else np.asarray(gain_linear, dtype=np.float64).reshape(-1)
    if gain.shape != (3,) or not np.all(np.isfinite(gain)) or np.any(gain <= 0):
        raise ShapeError(f"gain_linear must be 3 positive numbers, got {gain_linear!r}")
    H, W = photo.shape[:2]
    mask = None
    if person_mask is not None:
        from ..assemble.skin import _resample

        mask = _resample(np.asarray(person_mask, dtype=bool), (H, W))
    warnings: list[str] = []
    figures: dict = {"warnings": warnings, "gain_linear": _round(gain)}

    def done(reading: HairReading, segment: np.ndarray | None = None) -> HairReading:
        reading.figures, reading.segment = figures, segment
        figures["present"] = reading.present
        figures["seconds"] = round(time.perf_counter() - started, 4)
        for message in warnings:
            log.warning("hair: %s", message)
        return reading

    if face is None:
        warnings.append("no face landmarks: the head is not seen (hidden or turned away); no hair is read")
        return done(HairReading(False))
    eyebrow_colour = None
    head_full = _head(face, _shoulder_y(kp))
    fw, fh = head_full.face_width, head_full.face_height
    if fw < 4 or fh < 4:
        warnings.append(f"the face is {fw:.1f} px wide: too small to read hair from")
        return done(HairReading(False))

    # a head cut off at the top: the skull's top would lie above the frame, or the person touches it
    skull_top = head_full.top_y - 0.45 * fh
    touches = False
    if mask is not None:
        x0, x1 = max(0, int(head_full.centre_x - 0.6 * fw)), min(W, int(head_full.centre_x + 0.6 * fw) + 1)
        touches = bool(mask[0, x0:x1].any()) if x1 > x0 else False
    if skull_top < 0 or touches:
        warnings.append("the head is cut off at the top of the frame: its hair cannot be read; no hair is read")

    # the crop, resampled to a fixed face width
    cv2 = _cv2()
    x0 = int(np.floor(max(0.0, head_full.centre_x - CROP_HALF_WIDTH * fw)))
    x1 = int(np.ceil(min(W, head_full.centre_x + CROP_HALF_WIDTH * fw)))
    y0 = int(np.floor(max(0.0, head_full.top_y - CROP_ABOVE * fh)))
    y1 = int(np.ceil(min(H, head_full.shoulder_y + CROP_BELOW_SHOULDERS * fh)))
    scale = float(np.clip(CROP_FACE_WIDTH_PX / fw, 0.25, 4.0))
    size = (max(8, round((x1 - x0) * scale)), max(8, round((y1 - y0) * scale)))
    crop = cv2.resize(photo[y0:y1, x0:x1], size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    if mask is not None:
        person = cv2.resize(mask[y0:y1, x0:x1].astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    else:
        person = np.ones(crop.shape[:2], dtype=bool)
        warnings.append("no person mask: the hair is told from the backdrop by colour alone")
    local = face.copy()
    local[:, 0] = (local[:, 0] - x0) * scale
    local[:, 1] = (local[:, 1] - y0) * scale
    shoulder = _shoulder_y(kp)
    head = _head(local, None if shoulder is None else (shoulder - y0) * scale)
    figures["crop"] = {"box_px": [x0, y0, x1, y1], "scale": round(scale, 4), "size_px": list(size)}

    hair, seg_figures = hair_segment(crop, head=head, person=person, gain=gain)
    figures["segment"] = seg_figures
    skin_lab = seg_figures.get("skin_lab")
    eyebrow_colour, figures["eyebrows"] = _eyebrows(photo, face, gain, None if skin_lab is None else skin_lab[0])

    ys = np.arange(crop.shape[0])[:, None] + 0.5
    head_region = person & (ys < head.shoulder_y)
    area_px = float(hair.sum()) / scale ** 2
    seg_figures.update({
        "area_px": round(area_px, 1),
        "head_region_px": round(float(head_region.sum()) / scale ** 2, 1),
        "share_of_head_region": round(float((hair & head_region).sum() / max(1, head_region.sum())), 4),
        "share_of_face": round(float(hair.sum()) / (head.face_width * head.face_height), 4),
    })
    segment = np.zeros((H, W), dtype=bool)
    segment[y0:y1, x0:x1] = cv2.resize(hair.astype(np.uint8), (x1 - x0, y1 - y0), interpolation=cv2.INTER_NEAREST) > 0
    segment &= ~_polygon(face[list(_FACE_OVAL), :2], (H, W))  # resampling must not bring face pixels back
    if warnings and warnings[-1].startswith("the head is cut off"):
        return done(HairReading(False, eyebrow_colour=eyebrow_colour), segment & False)
    if not hair.any() or float(hair.sum()) < MIN_HAIR_AREA * head.face_width * head.face_height:
        share = seg_figures.get("crown_hair_share", 0.0)
        figures["bald"] = True
        log.info("hair: little hair above the forehead (crown %.0f %% non-skin): bald", 100 * share)
        return done(HairReading(False, eyebrow_colour=eyebrow_colour), segment & False)

    lit, delit, used = _hair_colour(crop, hair, gain)
    display = tuple(float(c) for c in linear_to_srgb(np.clip(delit, 0, 1)))
    colour, melanin_de = hair_colour_from_srgb(display)
    figures["colour"] = {"lit_srgb": _round(linear_to_srgb(np.clip(lit, 0, 1))), "delit_srgb": _round(display),
                         "eumelanin": colour.eumelanin, "pheomelanin": colour.pheomelanin,
                         "melanin_fit_delta_e2000": round(melanin_de, 3), "pixels": used}
    evidence = _evidence(hair, head)
    scores = score_styles(evidence)
    ranked = sorted(scores, key=lambda k: (-scores[k], k))
    style, runner_up = ranked[0], (ranked[1] if len(ranked) > 1 else None)
    figures.update({"evidence": evidence, "scores": scores, "style": {"id": style, "score": scores[style]},
                    "runner_up": None if runner_up is None else {"id": runner_up, "score": scores[runner_up]}})
    return done(HairReading(True, style, runner_up, colour, eyebrow_colour), segment)
