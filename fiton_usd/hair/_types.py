"""The hair's data: catalogue styles, strands grown for one body, a colour — plain arrays and dataclasses.

``hair.catalog`` knows the styles, ``hair.strands`` grows a style's strands on a
body, ``hair.photo`` reads the style and colour from a photo; ``usd.hair``
authors them and ``render`` draws them. Nothing here imports pxr or mitsuba.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["HairStyle", "HairColour", "HairStrands", "HairCap", "LENGTH_CLASSES", "VOLUME_CLASSES"]

#: How far a style reaches, shortest first: cropped (scalp), short (above the ears), ears, chin, shoulders, long.
LENGTH_CLASSES = ("cropped", "short", "ears", "chin", "shoulders", "long")
#: How far a style stands off the skull: flat, full, big (an afro).
VOLUME_CLASSES = ("flat", "full", "big")


@dataclass(frozen=True)
class HairStyle:
    """A catalogue hairstyle (or brows, lashes).

    Attributes:
        id: the catalogue id, a USD prim name (``bob01``).
        kind: ``hair``, ``eyebrows`` or ``eyelashes``.
        length: one of :data:`LENGTH_CLASSES`; volume: one of :data:`VOLUME_CLASSES`.
        tied: a ponytail, braid or bun (the hair gathered away from the face).
        coverage: share of the scalp the style covers, 0-1.
        source: where the shell comes from (the MakeHuman proxy's name and licence).
    """

    id: str
    kind: str = "hair"
    length: str = "short"
    volume: str = "flat"
    tied: bool = False
    coverage: float = 1.0
    source: str = ""


@dataclass(frozen=True)
class HairColour:
    """A hair colour: what the renderer's hair BSDF takes and what a viewer shows.

    Attributes:
        display_srgb: ``(3,)`` sRGB in [0, 1] (the de-lit colour, for USD's displayColor and viewers).
        eumelanin, pheomelanin: melanin concentrations of Mitsuba's ``hair`` BSDF (Chiang et al. 2016).
        roughness: longitudinal roughness of the BSDF.
    """

    display_srgb: tuple[float, float, float] = (0.09, 0.06, 0.04)
    eumelanin: float = 1.3
    pheomelanin: float = 0.2
    roughness: float = 0.3


@dataclass
class HairCap:
    """A scalp cap (:mod:`fiton_usd.hair.cap`): the skin under the roots, lifted; in the skin's rest pose.

    Attributes:
        points: ``(M, 3) float32`` metres; triangles: ``(F, 3) int32``.
        joint_indices, joint_weights: ``(M, K)`` the skin's weights at those vertices.
        skin_vertices: ``(M,) int64`` which skin vertex each cap point lifts.
        normals: ``(M, 3) float32`` unit normals (the skin's vertex normals there).
    """

    points: np.ndarray
    triangles: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    skin_vertices: np.ndarray
    normals: np.ndarray


@dataclass
class HairStrands:
    """A style's strands grown on one body, in its rest pose, skinned to its skeleton.

    Attributes:
        style: the :class:`HairStyle`.
        points: ``(N, 3) float32`` metres: every strand's control points, root first, strand after strand.
        counts: ``(S,) int32`` control points per strand (``curveVertexCounts``); ``counts.sum() == N``.
        widths: ``(N,) float32`` metres, per control point (thinner towards the tip).
        colours: ``(N, 3) float32`` sRGB per control point (root to tip gradient).
        guides: ``(S,) bool``: the guide strands (the rest are interpolated children).
        joint_indices: ``(N, K) int32`` joints (indices into the body's joint names) per point.
        joint_weights: ``(N, K) float32`` skin weights per point (rows sum to 1).
        basis: ``linear`` or ``bspline`` (how the control points are read: USD basis and Mitsuba's curve type).
        colour: the :class:`HairColour`.
        cap: the :class:`HairCap` under the roots (head hair on an avatar), or None.
    """

    style: HairStyle
    points: np.ndarray
    counts: np.ndarray
    widths: np.ndarray
    colours: np.ndarray
    guides: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    basis: str = "bspline"
    colour: HairColour = field(default_factory=HairColour)
    cap: HairCap | None = None

    @property
    def num_strands(self) -> int:
        return int(len(self.counts))

    @property
    def roots(self) -> np.ndarray:
        """``(S, 3)`` the first control point of every strand."""
        starts = np.concatenate([[0], np.cumsum(self.counts)[:-1]])
        return self.points[starts]
