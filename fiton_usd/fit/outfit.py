"""The outfit in one photo: per slot the catalogue garment nearest to what the person wears, and its colour.

What is measured (BODY_25 keypoints, the person mask, the person's own skin)
    Every pixel of the person is classified **skin or cloth** (:func:`skin_mask`)
    in CIELAB after de-lighting, by its chromaticity ``(a, b) / (L + 16)`` —
    unchanged by shading, so a limb in shade is still skin — against two
    references: the cheeks and nose (:data:`SKIN_REFERENCE_REGIONS`; the
    forehead is often under a fringe) within :data:`SKIN_TOLERANCE`, and the
    hands (beyond each wrist, their pixels the face's skin takes with the looser
    :data:`HAND_TOLERANCE`): a body's skin is often a little warmer or paler than
    its face's. Lightness may be :data:`SKIN_DARKER` darker or :data:`SKIN_LIGHTER`
    lighter than the face's. Without a face the skin locus of
    :mod:`fiton_usd.assemble.skin` alone decides.

    Strips are sampled along keypoint chains inside the person mask (eroded by
    :data:`MASK_MARGIN_PX`), :data:`STRIP_BINS` bins per segment, each
    :data:`ARM_RADIUS` (arms) or :data:`LEG_RADIUS` (legs) of the segment's length
    wide each side: shoulder → elbow → wrist → the hand's end (:data:`HAND_REACH`
    of the forearm past the wrist) and hip → knee → ankle → big toe (when seen:
    the detector places the ankles of a long dress at its hem, and trousers
    cover the heel). A bin is skin when :data:`BIN_SKIN_SHARE` of its pixels
    are. Along each chain the **cover** is where cloth ends: the break (chain
    units: 0 at the first keypoint, 1 at the second, …) that best splits the
    bins into cloth before and skin after (:func:`_cover`). Both sides are read
    and their median kept.

    The **gap** between the legs (:func:`_gap_cloth`): the cloth share of the
    middle third of the line from one leg's axis to the other's, at the levels
    :data:`GAP_LEVELS` down the legs, up to :data:`GAP_ABOVE_HEM` above the
    cover's hem; the least is kept. A skirt or a dress fills it; trousers and
    shorts leave the backdrop, or the thighs' skin, somewhere.

    The **torso's hem**: along lines halfway between the neck and each shoulder,
    down over the hips to the knees, the break between two colours
    (:func:`_colour_break`, :data:`HEM_BINS` bins per segment) from the torso's
    garment to what is worn below, in the same chain units (1 at the hips, 2 at
    the knees), and the two colours' ΔE2000 (a break between like colours is
    not evidence). A top ends at the hips, the catalogue's jacket about 11 cm
    lower (the rest shapes' hems: 0.754 m against the long sleeve's 0.869 m).

    The **neckline**: the cloth just below the neck keypoint, against the
    torso's colour: an open front shows the garment beneath there.

How slots are chosen (the rules, in order; thresholds tuned on the even cases of the synthetic dressed set)
    - **Legs**: a leg cover at or past :data:`TROUSERS_HEM` (over the heel) is
      trousers; else a filled gap (:data:`GAP_FILLED`) is a skirt or a dress, an
      open one shorts.
    - **Outer**: a jacket when the arms are covered (:data:`LONG_SLEEVE_COVER`)
      and the torso's garment ends at or below :data:`JACKET_HEM` (a break of at
      least :data:`DRESS_DELTA_E`), or the sleeves reach over the hands
      (:data:`JACKET_SLEEVE`: the jacket's sleeves are about 4 cm longer than the
      long sleeve's), or the neckline shows another colour (ΔE2000 over
      :data:`LAYER_DELTA_E`: an open front) with long sleeves. The catalogue's
      jacket is closed as fitted; at full-body photo sizes the inner garment's
      edge at its collar is a pixel or two and is not read.
    - **Dress or top + skirt**: one colour from the chest to the hem (ΔE2000
      within :data:`DRESS_DELTA_E`) is a dress, two a top and a skirt. Under a
      closed jacket the chest is unseen: the skirt part is read as a dress
      unless the neckline shows a top of another colour.
    - **Top**: an arm cover past :data:`LONG_SLEEVE_COVER` is a long sleeve, else
      a t-shirt (whose catalogue sleeves reach the elbows). Under a jacket the
      top is unseen: the t-shirt is chosen and the rule says so.
    - **Bare**: legs whose cover ends above :data:`BARE_COVER` wear no bottom, a
      chest with less than :data:`BARE_TORSO` cloth no top (a naked body reads
      as nothing, not as shorts and a t-shirt).
    - **Feet**: not read (shoes are rarely resolved at full-body sizes).

    A slot whose catalogue has no garment of the chosen category is left None,
    with a warning.

Colours
    Each garment's colour is the median in CIELAB of its region's cloth pixels
    (lightness beyond :data:`COLOUR_TRIM_SIGMA` robust sigmas dropped: speculars,
    deep folds), de-lit by the same gain as the skin and the face texture
    (:func:`~fiton_usd.assemble.skin.scene_gain`, grey-world over the backdrop):
    the torso box for the top, the dress or the jacket; the neckline for what a
    jacket shows beneath; the thigh strips from below the crotch to above the
    hem for the bottom (and for a dress under a jacket). The tint is the same
    colour in linear RGB, the fabric's ``diffuseColor``. The grey-world prior
    limits it as it limits the skin's: a warm room leaves a cool cast and a
    bright or dark backdrop shifts the lightness (tools/eval_outfit.py).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..assemble.colour import delta_e2000, lab_to_srgb, linear_to_lab
from ..assemble.skin import SKIN_CHROMA, SKIN_HUE_DEG, SKIN_LIGHTNESS, face_region_masks, scene_gain
from ..errors import NoPersonError, ShapeError
from ..imageio import srgb_to_linear

log = logging.getLogger(__name__)

__all__ = ["OutfitReading", "read_outfit", "skin_mask", "limb_profile", "SLOTS"]

#: The slots read from a photo, in the order a reading lists them.
SLOTS = ("top", "bottom", "full", "outer", "feet")
#: BODY_25 indices.
_KP = {"neck": 1, "right_shoulder": 2, "right_elbow": 3, "right_wrist": 4, "left_shoulder": 5, "left_elbow": 6,
       "left_wrist": 7, "mid_hip": 8, "right_hip": 9, "right_knee": 10, "right_ankle": 11, "left_hip": 12,
       "left_knee": 13, "left_ankle": 14, "left_big_toe": 19, "right_big_toe": 22}
_ARMS = {"right": ("right_shoulder", "right_elbow", "right_wrist"),
         "left": ("left_shoulder", "left_elbow", "left_wrist")}
_LEGS = {"right": ("right_hip", "right_knee", "right_ankle"), "left": ("left_hip", "left_knee", "left_ankle")}
#: Keypoints below this confidence are not used (as the skin estimator's).
KEYPOINT_MIN_CONFIDENCE = 0.3

#: Skin: within this distance of the face's skin in chromaticity ``(a, b) / (L + 16)`` (:func:`_chromaticity`),
#: or this many times the face's own robust spread if wider ...
SKIN_TOLERANCE = 0.07
SKIN_SIGMA = 2.0
#: The hands' pixels within this chromaticity distance of the face's skin are the hands' skin (the second
#: reference): a body's skin is often a little warmer or paler than its face's.
HAND_TOLERANCE = 0.12
#: The hand: from the wrist on, this fraction of the forearm's length, this wide each side.
HAND_REACH = 0.5
HAND_RADIUS = 0.12
#: ... and lightness (CIELAB L) at most this much darker (a limb in shade) or lighter than the face's median.
SKIN_DARKER = 50.0
SKIN_LIGHTER = 50.0
#: The face's regions that give the skin reference: not the forehead, which a fringe covers (as the hair reader's).
SKIN_REFERENCE_REGIONS = ("nose", "right_cheek", "left_cheek")
#: The person mask is eroded by this many pixels before strips are sampled (no backdrop at the edge).
MASK_MARGIN_PX = 2
#: Bins per keypoint segment along a strip.
STRIP_BINS = 10
#: Strip half-widths, as fractions of the segment's length (inside the limb's outline).
ARM_RADIUS = 0.10
LEG_RADIUS = 0.08
#: The torso's hem is read at this many bins per segment, on strips this wide (fraction of the segment's length).
HEM_BINS = 25
HEM_RADIUS = 0.04
#: A bin with at least this share of skin pixels is skin (a limb in shade is only partly taken as skin).
BIN_SKIN_SHARE = 0.15
#: A bin with fewer pixels in the mask than this is unseen.
MIN_BIN_PIXELS = 4
#: Where the gap between the legs is read: these levels down the legs (chain units: 1 knee, 2 ankle) ...
GAP_LEVELS = (0.5, 0.7, 0.9, 1.1, 1.3, 1.5)
#: ... as far as this above the leg cover's hem.
GAP_ABOVE_HEM = 0.15

#: Rules (tuned on the even cases of the synthetic dressed set: tools/eval_outfit.py).
#: Legs whose cover ends above this (chain units: 1 knee) are bare: no bottom (swimwear is not catalogued).
BARE_COVER = 0.2
#: A chest (the torso box) with less than this share of cloth pixels is bare: no top.
BARE_TORSO = 0.5
#: Leg cover at or past this (chain units: 1 knee, 2 ankle, 3 big toe) is trousers: over the heel. The
#: detector places the ankles of a long dress at its hem, so a dress reads up to 2.
TROUSERS_HEM = 2.15
#: A gap between the legs with at least this share of cloth is filled: a skirt or a dress.
GAP_FILLED = 0.75
#: Arm cover past this (1 elbow, 2 wrist) is a long sleeve.
LONG_SLEEVE_COVER = 1.4
#: The torso garment's hem at or below this (1 hips, 2 knees) is the jacket's.
JACKET_HEM = 1.27
#: Arm cover at or past this (2 wrist, 3 the hand's end) is the jacket's sleeves: the catalogue's jacket
#: sleeves reach about 4 cm further than the long-sleeve top's (their rest shapes' x extents, 0.497 and 0.459 m).
JACKET_SLEEVE = 2.15
#: The neckline's colour this far (ΔE2000) from the torso's shows a layer beneath.
LAYER_DELTA_E = 12.0
#: The torso's and the skirt part's colours within this (ΔE2000) are one garment: a dress.
DRESS_DELTA_E = 10.0
#: Colour samples: lightness beyond this many robust sigmas of the median is dropped (highlights, folds' shade).
COLOUR_TRIM_SIGMA = 2.0
#: A region with fewer cloth pixels than this gives no colour.
MIN_COLOUR_PIXELS = 30

#: Category of each rule's outcome (``GarmentInfo.category``).
_CATEGORIES = {"tshirt": "short_sleeve_top", "longsleeve": "long_sleeve_top", "trousers": "trousers",
               "shorts": "shorts", "skirt": "skirt", "dress": "short_sleeve_dress", "jacket": "long_sleeve_outwear"}


@dataclass
class OutfitReading:
    """What a photo shows the person wearing.

    Attributes:
        choice: slot → catalogue garment id, or None (nothing, or not read: feet).
        evidence: JSON-ready measures: ``arm_cover`` and ``leg_cover`` (chain units, per side and the
            median), ``leg_gap_cloth``, ``torso_cloth`` (the chest's cloth share), ``torso_hem`` and
            ``torso_hem_delta_e``, ``neckline_delta_e``, ``dress_delta_e``, the skin reference, the
            gain, and per slot the rule that chose (``rules``).
        colour_lab: slot → the de-lit CIELAB colour ``(3,)`` of its garment (None: not seen).
        tint_linear: garment id → linear RGB ``(r, g, b)`` for the chosen garments whose colour was seen.
        confidence: slot → a margin in [0, 1]: how far the deciding measure is from its threshold.
        warnings: what the caller should know (no face: skin from the locus alone, an arm unseen, …).
    """

    choice: dict
    evidence: dict = field(default_factory=dict)
    colour_lab: dict = field(default_factory=dict)
    tint_linear: dict = field(default_factory=dict)
    confidence: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """The reading as plain JSON-ready values (``fit.json``'s ``outfit``)."""
        def plain(v):
            if isinstance(v, dict):
                return {str(k): plain(x) for k, x in v.items()}
            if isinstance(v, np.ndarray):
                return [plain(x) for x in v.tolist()]
            if isinstance(v, list | tuple):
                return [plain(x) for x in v]
            if isinstance(v, np.floating | float):
                return None if not np.isfinite(v) else round(float(v), 4)
            if isinstance(v, np.integer):
                return int(v)
            return v

        return plain({"choice": self.choice, "evidence": self.evidence,
                      "colour_lab": {k: None if v is None else list(v) for k, v in self.colour_lab.items()},
                      "colour_srgb": {k: None if v is None else lab_to_srgb(np.asarray(v)).tolist()
                                      for k, v in self.colour_lab.items()},
                      "tint_linear": {k: list(v) for k, v in self.tint_linear.items()},
                      "confidence": self.confidence, "warnings": list(self.warnings)})


# ------------------------------------------------------------------------------------------ pixels
def _chromaticity(lab: np.ndarray) -> np.ndarray:
    """``(a, b) / (L + 16)`` of CIELAB ``(..., 3)``: unchanged by shading (a, b and L + 16 all scale as Y^(1/3))."""
    lab = np.asarray(lab, dtype=np.float64)
    return lab[..., 1:] / np.maximum(lab[..., :1] + 16.0, 1.0)


def skin_mask(lab: np.ndarray, reference: np.ndarray | None, *, tolerance: float = SKIN_TOLERANCE,
              sigma: float = SKIN_SIGMA) -> np.ndarray:
    """Skin pixels of ``lab (..., 3)`` de-lit CIELAB: ``(...) bool`` (see the module docstring).

    Args:
        lab: de-lit CIELAB of the pixels to classify.
        reference: ``(M, 3)`` CIELAB of pixels known to be skin (the face's); None: the skin locus alone.
        tolerance: the chromaticity distance taken as skin (at least).
        sigma: ... or this many times the reference's robust spread, if wider (0: ``tolerance`` alone).
    """
    lab = np.asarray(lab, dtype=np.float64)
    if reference is None or len(reference) == 0:
        chroma = np.hypot(lab[..., 1], lab[..., 2])
        hue = np.degrees(np.arctan2(lab[..., 2], lab[..., 1])) % 360
        return ((SKIN_HUE_DEG[0] <= hue) & (hue <= SKIN_HUE_DEG[1]) & (SKIN_CHROMA[0] <= chroma)
                & (chroma <= SKIN_CHROMA[1]) & (SKIN_LIGHTNESS[0] <= lab[..., 0]) & (lab[..., 0] <= SKIN_LIGHTNESS[1]))
    ref = np.asarray(reference, dtype=np.float64).reshape(-1, 3)
    uv, ref_uv = _chromaticity(lab), _chromaticity(ref)
    centre = np.median(ref_uv, axis=0)
    spread = 1.4826 * float(np.median(np.linalg.norm(ref_uv - centre, axis=-1)))
    reach = max(tolerance, sigma * spread)
    lightness = float(np.median(ref[:, 0]))
    return ((np.linalg.norm(uv - centre, axis=-1) <= reach)
            & (lab[..., 0] >= lightness - SKIN_DARKER) & (lab[..., 0] <= lightness + SKIN_LIGHTER))


def _strip_pixels(a: np.ndarray, b: np.ndarray, radius: float, bins: int, inside: np.ndarray
                  ) -> list[np.ndarray]:
    """Per bin along ``a → b``: ``(N, 2)`` int (row, col) of the pixels within ``radius`` of the axis and ``inside``."""
    h, w = inside.shape
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1.0:
        return [np.zeros((0, 2), int) for _ in range(bins)]
    normal = np.array([-d[1], d[0]]) / length
    steps_along = max(2, int(np.ceil(length / bins)))
    across = np.linspace(-radius, radius, max(3, int(np.ceil(2 * radius)) + 1))
    out = []
    for k in range(bins):
        t = (k + (np.arange(steps_along) + 0.5) / steps_along) / bins
        pts = a + t[:, None, None] * d + across[None, :, None] * normal
        cols = np.round(pts[..., 0] - 0.5).astype(int).ravel()
        rows = np.round(pts[..., 1] - 0.5).astype(int).ravel()
        ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        idx = np.unique(np.stack([rows[ok], cols[ok]], 1), axis=0) if ok.any() else np.zeros((0, 2), int)
        if len(idx):
            idx = idx[inside[idx[:, 0], idx[:, 1]]]
        out.append(idx)
    return out


def limb_profile(chain: list[np.ndarray], radius: float, skin: np.ndarray, inside: np.ndarray, *,
                 bins: int = STRIP_BINS) -> tuple[np.ndarray, list[np.ndarray]]:
    """Skin share per bin along a keypoint chain, and each bin's pixels (see :func:`_strip_pixels`).

    Returns ``(len(chain) - 1) * bins`` shares (NaN: a bin unseen) and the bins' pixels.

    Args:
        chain: keypoints ``(2,)`` x, y in pixels (e.g. shoulder, elbow, wrist).
        radius: the strip's half-width as a fraction of each segment's length.
        skin: ``(H, W) bool`` skin pixels.
        inside: ``(H, W) bool`` the person mask, eroded.
    """
    shares, pixels = [], []
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        length = float(np.linalg.norm(b - a))
        for idx in _strip_pixels(a, b, max(1.0, radius * length), bins, inside):
            pixels.append(idx)
            shares.append(skin[idx[:, 0], idx[:, 1]].mean() if len(idx) >= MIN_BIN_PIXELS else np.nan)
    return np.asarray(shares, dtype=np.float64), pixels


def _cover(shares: np.ndarray) -> float:
    """Where cloth ends along a profile, chain units: the step (cloth before, skin after) that fits the bins best."""
    seen = np.isfinite(shares)
    if seen.sum() < 3:
        return float("nan")
    s = np.where(seen, shares >= BIN_SKIN_SHARE, 0.0)  # a bin is skin or cloth: shade leaves skin partly unseen
    # cost of a break before bin k: skin seen before it (cloth expected) + cloth seen after it (skin expected)
    before = np.concatenate([[0.0], np.cumsum(s * seen)])
    after_cloth = np.concatenate([np.cumsum(((1 - s) * seen)[::-1])[::-1], [0.0]])
    cost = before + after_cloth
    k = int(np.argmin(cost))
    return k / STRIP_BINS


def _hand_region(kp: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``(H, W) bool``: the hands, capsules beyond each seen wrist along the forearm, inside the person."""
    region = np.zeros(inside.shape, bool)
    for _, elbow, wrist in _ARMS.values():
        e, w = _KP[elbow], _KP[wrist]
        if min(kp[e, 2], kp[w, 2]) < KEYPOINT_MIN_CONFIDENCE:
            continue
        a, d = kp[w, :2], kp[w, :2] - kp[e, :2]
        length = float(np.linalg.norm(d))
        for idx in _strip_pixels(a, a + HAND_REACH * d, max(1.0, HAND_RADIUS * length), 1, inside):
            region[idx[:, 0], idx[:, 1]] = True
    return region


def _on_chain(chain: list[np.ndarray], level: float) -> np.ndarray:
    """The point at ``level`` (chain units) along a keypoint chain."""
    k = int(min(max(np.floor(level), 0), len(chain) - 2))
    return chain[k] + (level - k) * (chain[k + 1] - chain[k])


def _gap_cloth(level: float, point: dict, cloth: np.ndarray) -> float:
    """Share of cloth on the middle third of the line between the legs' axes at ``level`` (NaN: off the photo)."""
    right = _on_chain([point[n] for n in _LEGS["right"]], level)
    left = _on_chain([point[n] for n in _LEGS["left"]], level)
    span = float(np.linalg.norm(left - right))
    u = np.linspace(1 / 3, 2 / 3, 24)
    xy = right[None] + u[:, None] * (left - right)[None]
    rows = np.concatenate([np.round(xy[:, 1] + dy - 0.5) for dy in np.linspace(-0.05, 0.05, 5) * span]).astype(int)
    cols = np.tile(np.round(xy[:, 0] - 0.5).astype(int), 5)
    ok = (rows >= 0) & (rows < cloth.shape[0]) & (cols >= 0) & (cols < cloth.shape[1])
    return float(cloth[rows[ok], cols[ok]].mean()) if ok.any() else float("nan")


def _robust_lab(lab: np.ndarray) -> np.ndarray | None:
    """Median CIELAB of ``lab (N, 3)`` after dropping lightness outliers (None: too few pixels)."""
    if len(lab) < MIN_COLOUR_PIXELS:
        return None
    med = np.median(lab[:, 0])
    sigma = max(1.0, 1.4826 * float(np.median(np.abs(lab[:, 0] - med))))
    kept = lab[np.abs(lab[:, 0] - med) <= COLOUR_TRIM_SIGMA * sigma]
    return np.median(kept if len(kept) >= MIN_COLOUR_PIXELS else lab, axis=0)


def _colour_break(labs: list[np.ndarray | None]) -> tuple[float, float]:
    """The break between two colours along bins of CIELAB medians: (position in bins, ΔE2000 between the sides)."""
    seen = [i for i, c in enumerate(labs) if c is not None]
    if len(seen) < 4:
        return float("nan"), float("nan")
    best = (np.inf, float("nan"), float("nan"))
    for k in range(1, len(seen)):
        top, low = np.array([labs[i] for i in seen[:k]]), np.array([labs[i] for i in seen[k:]])
        ca, cb = np.median(top, axis=0), np.median(low, axis=0)
        cost = float(delta_e2000(top, ca).sum() + delta_e2000(low, cb).sum())
        if cost < best[0]:
            best = (cost, float(seen[k]), float(delta_e2000(ca, cb)))
    return best[1], best[2]


# ------------------------------------------------------------------------------------------ the reading
def _check(photo, keypoints, person_mask, face_landmarks):
    photo = np.asarray(photo, dtype=np.float32)
    if photo.ndim != 3 or photo.shape[2] != 3:
        raise ShapeError(f"photo must have shape (H, W, 3), got {photo.shape}")
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.shape != (25, 3):
        raise ShapeError(f"keypoints must have shape (25, 3) (BODY_25), got {kp.shape}")
    mask = np.asarray(person_mask, dtype=bool)
    if mask.shape != photo.shape[:2]:
        raise ShapeError(f"person_mask has shape {mask.shape} but the photo is {photo.shape[:2]}: give the mask "
                         "of this photo (the same height and width)")
    face = None
    if face_landmarks is not None:
        face = np.asarray(face_landmarks, dtype=np.float64)
        if face.ndim != 2 or face.shape[0] < 468 or face.shape[1] < 2:
            raise ShapeError(f"face_landmarks must have shape (478, 3) or (468, 2+), got {face.shape}")
    needed = ["neck", "right_shoulder", "left_shoulder", "mid_hip", "right_hip", "left_hip"]
    unseen = [n for n in needed if kp[_KP[n], 2] < KEYPOINT_MIN_CONFIDENCE]
    if not mask.any() or unseen:
        raise NoPersonError("no person to read an outfit from: " + (
            "the person mask is empty" if not mask.any() else f"keypoints not seen: {', '.join(unseen)}"))
    return photo, kp, mask, face


def read_outfit(photo: np.ndarray, garments, *, keypoints: np.ndarray, person_mask: np.ndarray,
                face_landmarks: np.ndarray | None = None, gain=None) -> OutfitReading:
    """Read the outfit in ``photo`` and choose, per slot, the nearest catalogue garment (see the module docstring).

    Args:
        photo: ``(H, W, 3) float32`` sRGB in [0, 1].
        garments: the catalogue's :class:`~fiton_usd.usd.garment.GarmentInfo` (any iterable of objects
            with ``id``, ``slot`` and ``category``).
        keypoints: ``(25, 3)`` BODY_25 x, y (pixels), confidence.
        person_mask: ``(H, W) bool`` the person, at the photo's size.
        face_landmarks: ``(478, 3)`` face-mesh landmarks (pixels); None: skin from the locus alone.
        gain: ``(3,)`` linear de-lighting gain (the skin estimate's ``photo_gain_linear``); None:
            :func:`~fiton_usd.assemble.skin.scene_gain` over the backdrop.

    Returns:
        An :class:`OutfitReading`.

    Raises:
        ShapeError: arrays of the wrong shape; a mask of another size than the photo.
        NoPersonError: an empty mask, or the neck, shoulders or hips unseen.
    """
    from scipy import ndimage

    photo, kp, mask, face = _check(photo, keypoints, person_mask, face_landmarks)
    warnings: list[str] = []
    linear = srgb_to_linear(np.clip(photo, 0.0, 1.0)).astype(np.float64)
    if gain is None:
        gain, _ = scene_gain(linear, mask)
    lab = linear_to_lab(linear * np.asarray(gain, dtype=np.float64))
    inside = ndimage.binary_erosion(mask, iterations=MASK_MARGIN_PX)
    # the person's own skin: the face's regions, classified by the locus
    reference = None
    if face is not None:
        area = np.zeros(mask.shape, bool)
        for name, region in face_region_masks(face, mask.shape).items():
            if name in SKIN_REFERENCE_REGIONS:
                area |= region
        candidates = lab[area & mask]
        in_locus = skin_mask(candidates, None)
        # the regions are skin by construction (brows, eyes and lips left out): the locus only drops stray
        # hair, unless a light or a white balance put the whole face outside it
        if in_locus.sum() >= MIN_COLOUR_PIXELS:
            reference = candidates[in_locus]
        elif len(candidates) >= MIN_COLOUR_PIXELS:
            reference = candidates
    if reference is None:
        warnings.append("no face skin to compare with: skin is told from cloth by the skin locus alone")
    skin = skin_mask(lab, reference) & mask
    # the hands: a second reference (a body's skin differs from its face's), those of their pixels the face's
    # skin takes with a looser tolerance (not a sleeve or a glove)
    hands = lab[_hand_region(kp, inside)]
    if reference is not None and len(hands):
        hands = hands[skin_mask(hands, reference, tolerance=HAND_TOLERANCE)]
        if len(hands) >= MIN_COLOUR_PIXELS:
            skin |= skin_mask(lab, hands, sigma=0.0) & mask  # a hand's crop mixes in its surround
    cloth = mask & ~skin
    point = {n: kp[i, :2] for n, i in _KP.items()}
    seen = {n: kp[i, 2] >= KEYPOINT_MIN_CONFIDENCE for n, i in _KP.items()}

    def covers(chains: dict, radius: float) -> tuple[dict, list]:
        out, strips = {}, []
        for side, names in chains.items():
            if not all(seen[n] for n in names):
                warnings.append(f"{side} {'arm' if 'shoulder' in names[0] else 'leg'} not seen")
                continue
            # a leg goes on to its toes when they are seen: the detector puts the ankles of a long dress at its
            # hem, and trousers cover the heel
            chain = [point[n] for n in names]
            if names[0].endswith("hip"):
                # a leg goes on to its toes when they are seen: the detector puts the ankles of a long dress at
                # its hem, and trousers cover the heel
                toe = names[0].replace("hip", "big_toe")
                chain += [point[toe]] if seen[toe] else []
            else:  # an arm goes on over the hand: a jacket's sleeves reach further than a long-sleeve top's
                chain.append(chain[2] + HAND_REACH * (chain[2] - chain[1]))
            shares, pixels = limb_profile(chain, radius, skin, inside)
            out[side] = _cover(shares)
            if len(chain) == 3 and names[0].endswith("hip") and out[side] >= 2.0:
                out[side] = 3.0  # no toes seen: cloth to the ankle counts as cloth over the foot
            strips.append((out[side], pixels))
        return out, strips

    arm, _ = covers(_ARMS, ARM_RADIUS)
    leg, leg_strips = covers(_LEGS, LEG_RADIUS)
    arm_cover = float(np.nanmedian(list(arm.values()))) if arm and np.isfinite(list(arm.values())).any() \
        else float("nan")
    leg_cover = float(np.nanmedian(list(leg.values()))) if leg and np.isfinite(list(leg.values())).any() \
        else float("nan")

    # the gap between the legs: its cloth share at levels down the covered part of the legs; the least is kept
    # (trousers and shorts leave an opening somewhere, a skirt or a dress spans it down to its hem)
    gaps = []
    if all(seen[n] for n in _LEGS["right"] + _LEGS["left"]) and np.isfinite(leg_cover):
        for level in GAP_LEVELS:
            if level > leg_cover - GAP_ABOVE_HEM:
                break
            gaps.append(_gap_cloth(level, point, cloth))
    gap = float(np.nanmin(gaps)) if gaps and np.isfinite(gaps).any() else float("nan")

    # the torso: its box, its neckline, and the colour break from the torso's garment to the legs'
    shoulder_w = float(np.linalg.norm(point["left_shoulder"] - point["right_shoulder"]))
    neck, hip = point["neck"], point["mid_hip"]
    torso_len = float(np.linalg.norm(hip - neck))
    down = (hip - neck) / max(torso_len, 1e-9)
    side = np.array([-down[1], down[0]])
    yy, xx = np.mgrid[0:mask.shape[0], 0:mask.shape[1]]
    rel = np.stack([xx + 0.5 - neck[0], yy + 0.5 - neck[1]], -1)
    along, across = rel @ down / max(torso_len, 1e-9), rel @ side / max(shoulder_w, 1e-9)
    box = mask & (along >= 0.2) & (along <= 0.8) & (np.abs(across) <= 0.3)
    torso_box = cloth & box
    torso_cloth = float(torso_box.sum() / box.sum()) if box.any() else float("nan")
    neckline = cloth & (along >= 0.0) & (along <= 0.1) & (np.abs(across) <= 0.12)
    torso_lab = _robust_lab(lab[torso_box])
    neck_lab = _robust_lab(lab[neckline])
    breaks = []
    for s_name, h_name, k_name in (("right_shoulder", "right_hip", "right_knee"),
                                   ("left_shoulder", "left_hip", "left_knee")):
        if not (seen[h_name] and seen[k_name]):
            continue
        start = 0.5 * (neck + point[s_name])
        _, pixels = limb_profile([start, point[h_name], point[k_name]], HEM_RADIUS, skin, inside, bins=HEM_BINS)
        labs = []
        for idx in pixels:
            kept = idx[cloth[idx[:, 0], idx[:, 1]]] if len(idx) else idx
            labs.append(np.median(lab[kept[:, 0], kept[:, 1]], axis=0) if len(kept) >= MIN_BIN_PIXELS else None)
        at, contrast = _colour_break(labs)
        if np.isfinite(at):
            breaks.append((at / HEM_BINS, contrast))
    torso_hem = float(np.median([b[0] for b in breaks])) if breaks else float("nan")
    hem_contrast = float(np.median([b[1] for b in breaks])) if breaks else float("nan")

    # the bottom's colour: the leg strips from below the crotch to above the hem (at most the ankles)
    bottom_px = []
    for cover, pixels in leg_strips:
        if not np.isfinite(cover):
            continue
        hi = int(max(1, np.floor(min(cover, 2.0) * STRIP_BINS) - 1))
        lo = min(2, hi - 1) if hi > 2 else 0
        for idx in pixels[lo:hi]:
            if len(idx):
                bottom_px.append(idx[cloth[idx[:, 0], idx[:, 1]]])
    bottom_idx = np.concatenate(bottom_px) if bottom_px else np.zeros((0, 2), int)
    bottom_lab = _robust_lab(lab[bottom_idx[:, 0], bottom_idx[:, 1]]) if len(bottom_idx) else None

    def de(c1, c2) -> float:
        return float("nan") if c1 is None or c2 is None else float(delta_e2000(np.asarray(c1), np.asarray(c2)))

    neckline_de = de(neck_lab, torso_lab)
    rules, confidence = {}, {}
    # legs
    if np.isfinite(leg_cover) and leg_cover < BARE_COVER:
        lower = None
        rules["bottom"] = f"bare legs: leg cover {leg_cover:.2f} < {BARE_COVER}"
    elif np.isfinite(leg_cover) and leg_cover >= TROUSERS_HEM:
        lower = "trousers"
        rules["bottom"] = f"leg cover {leg_cover:.2f} >= {TROUSERS_HEM} (over the heels)"
        confidence["bottom"] = min(1.0, (leg_cover - TROUSERS_HEM) / 0.3)
    elif np.isfinite(gap) and gap >= GAP_FILLED:
        lower = "skirt"
        rules["bottom"] = f"leg cover {leg_cover:.2f} < {TROUSERS_HEM}, gap between the legs filled ({gap:.2f})"
        confidence["bottom"] = min(1.0, (gap - GAP_FILLED) / 0.3, (TROUSERS_HEM - leg_cover) / 0.3)
    elif np.isfinite(leg_cover):
        lower = "shorts"
        rules["bottom"] = f"leg cover {leg_cover:.2f} < {TROUSERS_HEM}, gap between the legs open ({gap:.2f})"
        confidence["bottom"] = min(1.0, (TROUSERS_HEM - leg_cover) / 0.3,
                                   1.0 if not np.isfinite(gap) else (GAP_FILLED - gap) / 0.3)
    else:
        lower = None
        rules["bottom"] = "legs not seen"
    # outer
    long_arms = np.isfinite(arm_cover) and arm_cover >= LONG_SLEEVE_COVER
    jacket = False
    if long_arms and np.isfinite(torso_hem) and torso_hem >= JACKET_HEM and hem_contrast >= DRESS_DELTA_E:
        jacket = True
        rules["outer"] = f"the torso's garment ends at {torso_hem:.2f} >= {JACKET_HEM} (below the hips), sleeves long"
    elif np.isfinite(arm_cover) and arm_cover >= JACKET_SLEEVE:
        jacket = True
        rules["outer"] = f"sleeves over the hands: arm cover {arm_cover:.2f} >= {JACKET_SLEEVE}"
    elif long_arms and np.isfinite(neckline_de) and neckline_de > LAYER_DELTA_E:
        jacket = True
        rules["outer"] = f"another colour at the neckline (ΔE {neckline_de:.1f} > {LAYER_DELTA_E}), sleeves long"
    else:
        rules["outer"] = "one layer over the torso"
    # the margin of the nearest jacket rule to its threshold (a fifth of a segment is full confidence)
    margins = [m for m in ((torso_hem - JACKET_HEM) / 0.2 if hem_contrast >= DRESS_DELTA_E else np.nan,
                           (arm_cover - JACKET_SLEEVE) / 0.2) if np.isfinite(m)]
    if margins:
        confidence["outer"] = float(np.clip(max(margins) if jacket else -max(margins), 0.0, 1.0))
    # dress or top + skirt
    full = None
    upper = None
    layer_seen = np.isfinite(neckline_de) and neckline_de > LAYER_DELTA_E
    if lower == "skirt":
        # under a jacket the chest is seen only at the neckline, and only when the collar shows a layer
        inner = (neck_lab if layer_seen else None) if jacket else torso_lab
        dress_de = de(inner, bottom_lab)
        if not np.isfinite(dress_de) or dress_de <= DRESS_DELTA_E:
            full, lower = "dress", None
            rules["full"] = (f"one colour from the chest to the hem (ΔE {dress_de:.1f} <= {DRESS_DELTA_E})"
                             if np.isfinite(dress_de) else "a skirt part under a closed jacket: a dress")
        else:
            rules["full"] = f"two colours, the top's and the skirt's (ΔE {dress_de:.1f} > {DRESS_DELTA_E})"
        if np.isfinite(dress_de):
            confidence["full"] = float(np.clip(abs(dress_de - DRESS_DELTA_E) / DRESS_DELTA_E, 0.0, 1.0))
    else:
        dress_de = float("nan")
        rules["full"] = "no skirt part"
    if full is None and not jacket and np.isfinite(torso_cloth) and torso_cloth < BARE_TORSO:
        rules["top"] = f"a bare torso: {torso_cloth:.2f} of the chest is cloth (< {BARE_TORSO})"
    elif full is None:
        if jacket:
            upper = "tshirt"
            rules["top"] = "hidden under the jacket: the t-shirt"
        elif long_arms:
            upper = "longsleeve"
            rules["top"] = f"arm cover {arm_cover:.2f} >= {LONG_SLEEVE_COVER} (sleeves to the forearm)"
        else:
            upper = "tshirt"
            rules["top"] = (f"arm cover {arm_cover:.2f} < {LONG_SLEEVE_COVER}" if np.isfinite(arm_cover)
                            else "arms not seen: the t-shirt")
        if np.isfinite(arm_cover):
            confidence["top"] = min(1.0, abs(arm_cover - LONG_SLEEVE_COVER) / 0.4)
    else:
        rules["top"] = "the dress fills it"

    # the catalogue's garment per category
    by_category: dict[str, str] = {}
    for g in garments:
        by_category.setdefault(g.category, g.id)
    wanted = {"top": upper, "bottom": lower, "full": full, "outer": "jacket" if jacket else None, "feet": None}
    choice = {}
    for slot in SLOTS:
        rule = wanted[slot]
        gid = None if rule is None else by_category.get(_CATEGORIES[rule])
        if rule is not None and gid is None:
            warnings.append(f"{slot}: the photo shows a {rule} but the catalogue has no {_CATEGORIES[rule]}")
        choice[slot] = gid
    # colours per slot
    colour = {"top": None, "bottom": None, "full": None, "outer": None, "feet": None}
    if jacket:
        colour["outer"] = torso_lab
        colour["full" if full else "top"] = neck_lab if layer_seen else None
        if full and colour["full"] is None:
            colour["full"] = bottom_lab
    elif full:
        colour["full"] = torso_lab
    else:
        colour["top"] = torso_lab
    if lower is not None:
        colour["bottom"] = bottom_lab
    tints = {}
    for slot, gid in choice.items():
        c = colour.get(slot)
        if gid is not None and c is not None:
            tints[gid] = tuple(float(v) for v in srgb_to_linear(lab_to_srgb(np.asarray(c))))
    evidence = {"arm_cover": {**arm, "median": arm_cover}, "leg_cover": {**leg, "median": leg_cover},
                "leg_gap_cloth": gap, "torso_cloth": torso_cloth, "torso_hem": torso_hem,
                "torso_hem_delta_e": hem_contrast,
                "neckline_delta_e": neckline_de, "dress_delta_e": dress_de,
                "skin_reference": "face" if reference is not None else "locus",
                "skin_pixels": int(skin.sum()), "cloth_pixels": int(cloth.sum()), "rules": rules,
                "gain_linear": [float(g) for g in np.asarray(gain)]}
    for w in warnings:
        log.info("outfit: %s", w)
    return OutfitReading(choice=choice, evidence=evidence,
                         colour_lab={k: None if v is None else [float(x) for x in v] for k, v in colour.items()},
                         tint_linear=tints, confidence=confidence, warnings=warnings)
