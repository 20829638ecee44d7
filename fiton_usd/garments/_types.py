"""The plain data that passes between the garment stages (no ``pxr`` here).

::

    Pattern (pattern.py, JSON)  ──mesher.mesh_pattern──▶  ClothMesh (flat panels, seams to sew)
    ClothMesh ──placement.place──▶ ClothMesh placed around a body
              ──sim.simulate────▶ draped points ──mesher.weld──▶ Garment (catalogue asset)
    Garment ──fit.fit_garment (regression | surface | drape)──▶ FittedGarment (per avatar)

Units: metres, Y up, +Z forward (the body models' frame); pattern files are in cm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CATEGORIES", "SLOTS", "Fabric", "GarmentInfo", "ClothMesh", "DrapeCorrection", "Garment",
           "FittedGarment", "BodySurface"]

#: DeepFashion2's 13 clothing categories, and ``shoes`` (DeepFashion2 has no footwear).
CATEGORIES = (
    "short_sleeve_top", "long_sleeve_top", "short_sleeve_outwear", "long_sleeve_outwear", "vest", "sling",
    "shorts", "trousers", "skirt", "short_sleeve_dress", "long_sleeve_dress", "vest_dress", "sling_dress",
    "shoes",
)
#: Garment slots of a look, each a variant set; a ``full`` garment excludes ``top`` and ``bottom``;
#: ``feet`` holds shoes, whose soles stand the avatar on the floor.
SLOTS = ("top", "bottom", "full", "outer", "feet")


@dataclass(frozen=True)
class Fabric:
    """Mechanical and optical properties of a fabric (SI units).

    Attributes:
        name: a label (``cotton jersey``).
        stretch: in-plane stretch stiffness, N/m (Young's modulus × thickness).
        shear: in-plane shear stiffness, N/m.
        bend: bending stiffness, N·m.
        density: areal density, kg/m².
        thickness: m; the collision margin of the cloth against the body and itself.
        friction: Coulomb friction coefficient against the body.
    """

    name: str = "cotton"
    stretch: float = 2000.0
    shear: float = 200.0
    bend: float = 2e-6
    density: float = 0.18
    thickness: float = 0.001
    friction: float = 0.4


@dataclass(frozen=True)
class GarmentInfo:
    """Catalogue metadata of a garment (``FitOnGarmentAPI`` on the asset root).

    Attributes:
        id: asset id and prim name (``tshirt``), a valid USD identifier.
        name: display name.
        category: one of :data:`CATEGORIES`.
        slot: one of :data:`SLOTS`.
        layer: stacking order, 0 next to the skin; outer layers are fitted over lower ones.
        size: size label (``M``).
        colour: linear RGB base colour in [0, 1].
        texture: optional texture file (relative to the pattern) mapped by the pattern UVs.
    """

    id: str
    name: str
    category: str
    slot: str
    layer: int = 0
    size: str = "M"
    colour: tuple[float, float, float] = (0.5, 0.5, 0.5)
    texture: str | None = None


@dataclass
class ClothMesh:
    """A triangle mesh of cloth and the flat pattern it was cut from.

    Attributes:
        points: ``(V, 3) float64`` metres: current positions.
        triangles: ``(F, 3) int64`` vertex ids, counter-clockwise seen from outside the garment.
        rest_xy: ``(F, 3, 2) float64`` metres: each triangle corner's position in its flat
            panel. The rest geometry (edge lengths, areas) and the UVs both come from it;
            it is face-varying, so a welded mesh keeps each panel's own coordinates.
        face_panel: ``(F,) int64`` index into ``panel_names`` of each triangle.
        panel_names: panel names in pattern order.
        seams: ``(S, 2) int64`` vertex pairs to be sewn (zero rest length); empty once welded.
        attachments: name (``waist``, ``collar``) → vertex ids held near where they were
            placed while the garment settles, then released.
    """

    points: np.ndarray
    triangles: np.ndarray
    rest_xy: np.ndarray
    face_panel: np.ndarray
    panel_names: tuple[str, ...]
    seams: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    attachments: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class DrapeCorrection:
    """What a ``surface`` fit adds to its transfer: the drape's shape dependence, learned from drapes.

    For shape coefficients ``β (K,)`` (each clipped to ``±shape_limit[k]``, the range trained
    on) the correction of the garment's vertices is ``coef · features(β)``, the features
    ``[1, β₁..β_K]`` and, with ``stature_squared``, ``β₀²`` last (a per-vertex model, the
    low-frequency part of TailorNet's shape dependence; the square because a dress on a
    short body drops until something holds it: a threshold, not a slope). It is what the
    transfer (``fit.transfer_to_body``) misses: cut fabric hangs from where it is held
    and keeps its length, a bound vertex follows the skin.

    Attributes:
        coef: ``(F, G, 3) float32`` metres per unit feature, ``F = K + 1`` (``K + 2`` with
            ``stature_squared``).
        shape_limit: ``(K,)`` (or one number for all): β are clipped to ``±shape_limit`` before
            the model is applied (it is not extrapolated).
        stature_squared: the model has the ``β₀²`` term.
        bodies: drapes it was trained on.
        train_error_mm: median per-vertex error of the corrected transfer on those drapes.
        relax_steps: XPBD relax steps after the correction (chosen by cross-validation).
        validation_error_mm: the cross-validated median per-vertex error of the whole fit
            (correction and relax) against drapes it was not trained on.
        ridge: the ridge penalty it was fitted with (chosen by cross-validation).
    """

    coef: np.ndarray
    shape_limit: np.ndarray | float = 2.0
    stature_squared: bool = False
    bodies: int = 0
    train_error_mm: float = float("nan")
    relax_steps: int = 4
    validation_error_mm: float = float("nan")
    ridge: float = float("nan")

    @property
    def shape_dims(self) -> int:
        return int(self.coef.shape[0]) - 1 - int(self.stature_squared)

    def features(self, shape: np.ndarray) -> np.ndarray:
        """``(F,)``: the model's features of body ``shape (k,)`` (clipped; missing coefficients are zero)."""
        beta = np.zeros(self.shape_dims)
        shape = np.asarray(shape, dtype=np.float64).ravel()[: self.shape_dims]
        limit = np.broadcast_to(np.asarray(self.shape_limit, dtype=np.float64), (self.shape_dims,))[: len(shape)]
        beta[: len(shape)] = np.clip(shape, -limit, limit)
        return correction_features(beta[None], self.stature_squared)[0]

    def offset(self, shape: np.ndarray) -> np.ndarray:
        """``(G, 3) float64`` metres: the correction for body ``shape (k,)``."""
        return np.tensordot(self.features(shape), self.coef.astype(np.float64), axes=1)


def correction_features(shapes: np.ndarray, stature_squared: bool) -> np.ndarray:
    """``(N, F)`` features of a :class:`DrapeCorrection` for ``shapes (N, K)``: ``[1, β, (β₀²)]``."""
    shapes = np.asarray(shapes, dtype=np.float64)
    columns = [np.ones((len(shapes), 1)), shapes] + ([shapes[:, :1] ** 2] if stature_squared else [])
    return np.hstack(columns)


@dataclass
class Garment:
    """A catalogue garment: a welded cloth mesh draped on the template body, and what made it.

    Attributes:
        info: metadata.
        fabric: the fabric it is simulated with.
        mesh: the welded :class:`ClothMesh`; ``mesh.points`` is the drape on the template
            body in its rest pose.
        template: body the drape was made on (``open-body``: shape zero, rest pose).
        pattern: path of the pattern file, or ``None`` for an imported mesh.
        regression: ``regression`` fitting data (see ``fit``), or ``None`` before training.
        correction: the ``surface`` fit's learned :class:`DrapeCorrection`, or ``None`` (untrained
            or imported: the transfer and relax alone).
        resolution_cm: the mesh edge length the pattern was meshed at (the ``drape`` fit
            meshes it again at the same one, so the vertices correspond).
    """

    info: GarmentInfo
    fabric: Fabric
    mesh: ClothMesh
    template: str = "open-body"
    pattern: str | None = None
    regression: dict | None = None
    resolution_cm: float | None = None
    correction: DrapeCorrection | None = None

    @property
    def uv(self) -> np.ndarray:
        """``(F, 3, 2) float32`` face-varying texture coordinates: pattern metres (1 UV unit = 1 m)."""
        return self.mesh.rest_xy.astype(np.float32)


@dataclass
class FittedGarment:
    """A garment fitted to one avatar, in the avatar's rest (bind) pose.

    Attributes:
        garment: the catalogue garment (topology, UVs, material come from it).
        points: ``(V, 3) float32`` metres, skeleton space of the avatar.
        joint_indices / joint_weights: ``(V, n)`` skin influences into ``joint_names``
            (rows sum to 1).
        joint_names: the avatar's joint names the indices refer to.
        method: ``regression``, ``surface`` or ``drape``.
        figures: what the fit reports (seconds, vertices inside the body, …).
        correctives: pose corrective shapes (:class:`~fiton_usd.garments.correctives.PoseCorrective`),
            one per key pose of the avatar's clips, that keep the skinned garment outside the body
            and the layers beneath (empty: none were made).
    """

    garment: Garment
    points: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    joint_names: tuple[str, ...]
    method: str
    figures: dict = field(default_factory=dict)
    correctives: list = field(default_factory=list)


@dataclass
class BodySurface:
    """The body a garment is draped on or fitted to, in its rest (bind) pose.

    Attributes:
        points: ``(V, 3) float64`` metres.
        triangles: ``(F, 3) int64`` (quads split), counter-clockwise from outside.
        joint_names / parents: the skeleton; ``rest_joints (J, 3) float64`` world positions.
        joint_indices / joint_weights: ``(V, n)`` skin influences (rows sum to 1).
        model: ``open-body`` or the official model file it came from.
        shape: ``(k,) float64`` shape coefficients (β) of the body model.
    """

    points: np.ndarray
    triangles: np.ndarray
    joint_names: tuple[str, ...]
    parents: np.ndarray
    rest_joints: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    model: str = "open-body"
    shape: np.ndarray = field(default_factory=lambda: np.zeros(0))
