"""The model API: :class:`BodyModel` and :class:`HeadModel` over the maths of ``_core``.

Every model, open or official (SMPL family, FLAME), is a template with linear
shape (and expression) offsets, a joint regressor, a kinematic tree and skin
weights; this module holds that data, checks the arguments of ``forward`` and
hands them to :func:`~fiton_usd.models._core.lbs`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, ModelError, ShapeError
from . import _core
from ._topology import quads_to_triangles

log = logging.getLogger(__name__)

__all__ = ["ModelOutput", "ModelData", "ParametricModel", "BodyModel", "HeadModel"]


@dataclass(frozen=True)
class ModelOutput:
    """What ``forward`` returns.

    Attributes:
        vertices: ``(..., V, 3)`` posed mesh vertices, metres.
        joints: ``(..., J, 3)`` posed joint positions, metres.
        eye_vertices: ``(..., E, 3)`` posed eye-mesh vertices (open models), else None.
    """

    vertices: np.ndarray
    joints: np.ndarray
    eye_vertices: np.ndarray | None = None


@dataclass
class ModelData:
    """Arrays of a model as loaded from its file (see ``_io``); units are metres.

    ``template`` holds ``num_vertices`` mesh vertices followed by helper points
    (eye meshes, joint cubes) that move with the shape but are not mesh vertices.
    """

    name: str
    family: str  # "open-body", "open-head", "smpl", "smplh", "smplx", "flame"
    licence: str
    source: str
    template: np.ndarray  # (P, 3)
    num_vertices: int
    faces: np.ndarray  # (F, 3) or (F, 4) int
    shapedirs: np.ndarray  # (P, 3, K)
    joint_names: tuple[str, ...]
    parents: np.ndarray  # (J,) int
    joint_regressor: sp.csr_matrix  # (J, P)
    skin_weights: sp.csr_matrix  # (V + E, J), rows sum to 1
    expression_dirs: np.ndarray | None = None  # (P, 3, E)
    expression_names: tuple[str, ...] = ()
    posedirs: np.ndarray | None = None  # (9 (J - 1), V * 3)
    uv: np.ndarray | None = None  # (T, 2)
    face_uv_indices: np.ndarray | None = None  # like faces, into uv
    eye_range: tuple[int, int] | None = None  # helper points that are the eye meshes
    eye_faces: np.ndarray | None = None  # (Fe, k) into the eye points
    eye_face_uv_indices: np.ndarray | None = None
    mirror: np.ndarray | None = None  # (V,) int
    neck_loop: np.ndarray | None = None  # (n,) int, ordered vertex ring
    extras: dict = field(default_factory=dict)


class ParametricModel:
    """A parametric mesh model: ``forward(shape, pose, translation, expression)``.

    Attributes read by every stage: ``faces`` (triangles, for maths),
    ``polygons`` (quads where the model has them, for USD), ``template``,
    ``joint_names``, ``parents``, ``skin_weights``, ``num_shape``,
    ``num_expression``.
    """

    kind = "model"

    def __init__(self, data: ModelData) -> None:
        self.data = data
        d = data
        self.name = d.name
        self.family = d.family
        self.licence = d.licence
        self.source = d.source
        self._num_points = d.template.shape[0]
        dirs = [d.shapedirs] + ([d.expression_dirs] if d.expression_dirs is not None else [])
        stacked = np.concatenate(dirs, axis=2)  # (P, 3, K + E)
        basis = np.concatenate([d.template.reshape(-1, 1), stacked.reshape(self._num_points * 3, -1)], axis=1)
        self._basis = {t: np.ascontiguousarray(basis, dtype=t) for t in (np.float32, np.float64)}
        self._template = {
            np.float32: d.template.astype(np.float32),
            np.float64: d.template.astype(np.float64),
        }
        reg = d.joint_regressor
        joint_template = np.asarray(reg @ d.template.astype(np.float64))
        joint_dirs = np.stack([np.asarray(reg @ stacked[:, :, k]) for k in range(stacked.shape[2])])
        self._joint_template = {t: joint_template.astype(t) for t in (np.float32, np.float64)}
        self._joint_dirs = {
            t: joint_dirs.reshape(stacked.shape[2], -1).astype(t) for t in (np.float32, np.float64)
        }
        self._skin = {t: d.skin_weights.astype(t).tocsr() for t in (np.float32, np.float64)}
        self._skin_dense: dict = {}
        self._posedirs = (
            None if d.posedirs is None
            else {t: np.ascontiguousarray(d.posedirs.T, dtype=t) for t in (np.float32, np.float64)}
        )

    # ------------------------------------------------------------------ properties
    @property
    def num_vertices(self) -> int:
        return self.data.num_vertices

    @property
    def num_joints(self) -> int:
        return len(self.data.joint_names)

    @property
    def num_shape(self) -> int:
        return self.data.shapedirs.shape[2]

    @property
    def num_expression(self) -> int:
        return 0 if self.data.expression_dirs is None else self.data.expression_dirs.shape[2]

    @property
    def expression_names(self) -> tuple[str, ...]:
        return self.data.expression_names

    @property
    def template(self) -> np.ndarray:
        """``(V, 3) float32`` rest-pose mesh vertices for zero shape, metres."""
        return self._template[np.float32][: self.num_vertices]

    @property
    def joint_template(self) -> np.ndarray:
        """``(J, 3) float64`` rest joints of the template, metres."""
        return self._joint_template[np.float64]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.data.joint_names

    @property
    def parents(self) -> np.ndarray:
        """``(J,) int32`` parent joint index, -1 for the root."""
        return self.data.parents

    @cached_property
    def faces(self) -> np.ndarray:
        """``(F, 3) int32`` triangles (quads split along their 0–2 diagonal)."""
        f = self.data.faces
        return (quads_to_triangles(f) if f.shape[1] == 4 else f).astype(np.int32)

    @property
    def polygons(self) -> np.ndarray:
        """``(F, k) int32`` faces as authored: quads for the open models, else triangles."""
        return self.data.faces.astype(np.int32)

    @cached_property
    def skin_weights(self) -> np.ndarray:
        """``(V, J) float32`` skin weights of the mesh vertices; rows sum to 1."""
        return self._skin[np.float32][: self.num_vertices].toarray()

    def skin_influences(self, max_influences: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-vertex ``(indices (V, k) int32, weights (V, k) float32)``, as UsdSkel stores them.

        ``k`` is the largest influence count of any vertex (or ``max_influences``,
        renormalising); unused slots have index 0 and weight 0.
        """
        w = self._skin[np.float32][: self.num_vertices]
        counts = np.diff(w.indptr)
        k = int(counts.max()) if max_influences is None else int(max_influences)
        dense = w.toarray()
        idx = np.argsort(-dense, axis=1, kind="stable")[:, :k]
        weights = np.take_along_axis(dense, idx, axis=1)
        weights /= weights.sum(axis=1, keepdims=True)
        idx = np.where(weights > 0, idx, 0)
        return idx.astype(np.int32), weights.astype(np.float32)

    @property
    def uv(self) -> np.ndarray | None:
        """``(T, 2) float32`` texture coordinates indexed by ``face_uv_indices`` (USD ``st``)."""
        return self.data.uv

    @property
    def face_uv_indices(self) -> np.ndarray | None:
        return self.data.face_uv_indices

    @property
    def mirror(self) -> np.ndarray | None:
        """``(V,) int32``: vertex ``i`` mirrors to ``mirror[i]`` across x = 0."""
        return self.data.mirror

    @property
    def neck_loop(self) -> np.ndarray | None:
        """``(n,) int32`` ordered vertex ring around the neck, front midline first, towards +x."""
        return self.data.neck_loop

    @property
    def has_eyes(self) -> bool:
        return self.data.eye_range is not None

    @property
    def eye_faces(self) -> np.ndarray | None:
        """``(Fe, k) int32`` faces of the eye meshes, indexing ``ModelOutput.eye_vertices``."""
        return self.data.eye_faces

    @property
    def eye_template(self) -> np.ndarray | None:
        if self.data.eye_range is None:
            return None
        a, b = self.data.eye_range
        return self._template[np.float32][a:b]

    def summary(self) -> dict:
        """Counts and licence, as ``fiton models`` prints them."""
        return {
            "name": self.name,
            "kind": self.kind,
            "family": self.family,
            "vertices": self.num_vertices,
            "faces": int(self.polygons.shape[0]),
            "triangles": int(self.faces.shape[0]),
            "joints": self.num_joints,
            "shape": self.num_shape,
            "expression": self.num_expression,
            "eyes": self.has_eyes,
            "licence": self.licence,
            "source": self.source,
        }

    # ------------------------------------------------------------------ forward
    def forward(
        self,
        shape: np.ndarray | None = None,
        pose: np.ndarray | None = None,
        translation: np.ndarray | None = None,
        expression: np.ndarray | None = None,
        *,
        dtype: type = np.float32,
    ) -> ModelOutput:
        """Posed vertices and joints.

        Args:
            shape: ``(..., k)`` shape coefficients, ``k <= num_shape`` (missing
                trailing ones are zero, as with SMPL's 10 of 300 betas).
            pose: ``(..., J, 3)`` (or ``(..., 3J)``) axis-angle per joint, radians,
                relative to the parent; row 0 turns the whole model about its root.
            translation: ``(..., 3)`` metres, added last.
            expression: ``(..., e)`` expression coefficients, ``e <= num_expression``.
            dtype: ``np.float32`` (default, fast) or ``np.float64``.

        Leading batch axes of the arguments broadcast against each other; a
        missing argument is zero.

        Returns:
            :class:`ModelOutput` with ``vertices (..., V, 3)`` and ``joints (..., J, 3)``.

        Raises:
            ShapeError: an argument of the wrong shape (the message quotes the
                expected and the given shape).
        """
        if dtype not in (np.float32, np.float64):
            raise ModelError(f"dtype must be numpy.float32 or numpy.float64, got {dtype!r}")
        j = self.num_joints
        shape = self._vector("shape", shape, self.num_shape)
        expression = self._vector("expression", expression, self.num_expression)
        translation = self._vector("translation", translation, 3, exact=True)
        if pose is not None:
            pose = np.asarray(pose, dtype=np.float64)
            if pose.ndim >= 1 and pose.shape[-1] == 3 * j and (pose.ndim == 1 or pose.shape[-2:] != (j, 3)):
                pose = pose.reshape(*pose.shape[:-1], j, 3)
            if pose.ndim < 2 or pose.shape[-2:] != (j, 3):
                raise ShapeError(
                    f"pose must have shape (..., {j}, 3) or (..., {3 * j}) for {self.name}, "
                    f"got {pose.shape}"
                )
        batch_shape = np.broadcast_shapes(
            *(a.shape[:-1] for a in (shape, expression, translation) if a is not None),
            *((pose.shape[:-2],) if pose is not None else ()),
        )
        b = int(np.prod(batch_shape, dtype=np.int64))
        coeffs = np.zeros((b, self.num_shape + self.num_expression), dtype=dtype)
        if shape is not None:
            k = shape.shape[-1]
            coeffs[:, :k] = np.broadcast_to(shape, (*batch_shape, k)).reshape(b, -1)
        if expression is not None:
            k = self.num_shape
            coeffs[:, k: k + expression.shape[-1]] = np.broadcast_to(
                expression, (*batch_shape, expression.shape[-1])
            ).reshape(b, -1)
        rot = np.zeros((b, j, 3), dtype=dtype) if pose is None else (
            np.broadcast_to(pose, (*batch_shape, j, 3)).reshape(b, j, 3).astype(dtype)
        )
        trans = None if translation is None else (
            np.broadcast_to(translation, (*batch_shape, 3)).reshape(b, 3).astype(dtype)
        )
        num_skinned = self._skin[dtype].shape[0]
        vertices, joints = _core.lbs(
            coeffs,
            rot,
            basis=self._basis[dtype],
            joint_template=self._joint_template[dtype],
            joint_shapedirs=self._joint_dirs[dtype],
            parents=self.data.parents,
            skin_weights=self._skin_matrix(dtype, b),
            num_skinned=num_skinned,
            posedirs=None if self._posedirs is None else self._posedirs[dtype],
            translation=trans,
        )
        v = self.num_vertices
        eyes = None
        if self.data.eye_range is not None:
            eyes = vertices[:, v:num_skinned].reshape(*batch_shape, num_skinned - v, 3)
        return ModelOutput(
            vertices=vertices[:, :v].reshape(*batch_shape, v, 3),
            joints=joints.reshape(*batch_shape, j, 3),
            eye_vertices=eyes,
        )

    def _skin_matrix(self, dtype: type, batch: int):
        # Sparse wins for a few bodies; from about 8 the dense product in BLAS does.
        if batch < 8:
            return self._skin[dtype]
        if dtype not in self._skin_dense:
            self._skin_dense[dtype] = self._skin[dtype].toarray()
        return self._skin_dense[dtype]

    def full_shape(self, shape=None) -> np.ndarray:
        """``(num_shape,) float64`` shape coefficients: ``shape (k,)`` with the missing trailing ones zero.

        Raises:
            InputError: more coefficients than the model has (the message quotes both counts).
        """
        beta = np.zeros(self.num_shape)
        if shape is not None:
            shape = np.asarray(shape, dtype=np.float64).ravel()
            if len(shape) > self.num_shape:
                raise InputError(f"shape has {len(shape)} coefficients; {self.name} has {self.num_shape}")
            beta[: len(shape)] = shape
        return beta

    def _vector(self, label: str, value, size: int, *, exact: bool = False) -> np.ndarray | None:
        if value is None:
            return None
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim == 0 or (exact and arr.shape[-1] != size) or arr.shape[-1] > size:
            want = f"(..., {size})" if exact else f"(..., k) with k <= {size}"
            if size == 0:
                raise ShapeError(f"{self.name} has no {label} space; leave {label} out")
            raise ShapeError(f"{label} must have shape {want} for {self.name}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ShapeError(f"{label} holds non-finite values")
        return arr

    def shape_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The trained range of each shape coefficient: ``(low, high)``, each ``(num_shape,) float64``, σ.

        Coefficients are whitened (standard deviations of the training bodies);
        without a closed training set the range is ±:data:`~fiton_usd.constants.SHAPE_SIGMA_LIMIT`.
        """
        from ..constants import SHAPE_SIGMA_LIMIT

        return np.full(self.num_shape, -SHAPE_SIGMA_LIMIT), np.full(self.num_shape, SHAPE_SIGMA_LIMIT)

    def expression_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The trained range of each expression coefficient: ``(low, high)``, each ``(num_expression,)``.

        ARKit-named units (open-head) are blend-shape weights authored for
        [0, 1]; PCA expressions (FLAME) are in σ, ±:data:`~fiton_usd.constants.SHAPE_SIGMA_LIMIT`.
        """
        from ..constants import ARKIT_WEIGHT_RANGE, SHAPE_SIGMA_LIMIT

        lo, hi = ARKIT_WEIGHT_RANGE if self.expression_names else (-SHAPE_SIGMA_LIMIT, SHAPE_SIGMA_LIMIT)
        return np.full(self.num_expression, lo), np.full(self.num_expression, hi)

    def __repr__(self) -> str:
        return (f"<{type(self).__name__} {self.name}: {self.num_vertices} vertices, "
                f"{self.num_joints} joints, {self.num_shape} shape, {self.num_expression} expression>")


class BodyModel(ParametricModel):
    """A body model (open-body, SMPL, SMPL-H, SMPL-X).

    The open body adds MakeHuman's named phenotype parameters: see
    :meth:`phenotype_to_shape` and :meth:`evaluate_phenotype`.
    """

    kind = "body"

    def __init__(self, data: ModelData, phenotype_loader: Callable[[], Mapping] | None = None) -> None:
        super().__init__(data)
        self._phenotype_loader = phenotype_loader

    @property
    def has_phenotype(self) -> bool:
        return "phenotype_projection" in self.data.extras

    def _require_phenotype(self) -> None:
        if not self.has_phenotype:
            raise ModelError(
                f"{self.name} has no phenotype space; only the open body model (open-body) has one"
            )

    @staticmethod
    def _phenotype_array(phenotype) -> tuple[np.ndarray, bool]:
        from .phenotype import PHENOTYPE_NAMES, phenotype_vector

        if isinstance(phenotype, Mapping):
            return phenotype_vector(phenotype)[None], True
        arr = np.asarray(phenotype, dtype=np.float64)
        single = arr.ndim == 1
        arr = np.atleast_2d(arr)
        if arr.ndim != 2 or arr.shape[1] != len(PHENOTYPE_NAMES):
            raise ShapeError(
                f"phenotype must be a mapping of names or have shape (B, {len(PHENOTYPE_NAMES)}) "
                f"in the order {PHENOTYPE_NAMES}, got {np.shape(phenotype)}"
            )
        return arr, single

    def phenotype_to_shape(self, phenotype) -> np.ndarray:
        """Shape coefficients of MakeHuman phenotype values.

        Exact projection of the macro-target evaluation onto the PCA basis: the
        per-target projections are stored, so no vertices are evaluated.

        Args:
            phenotype: a mapping ``{"gender": 0.3, "height": 0.8, …}`` (missing
                names take MakeHuman's defaults) or an array ``(B, 9)`` / ``(9,)``
                in the order of :data:`~fiton_usd.models.phenotype.PHENOTYPE_NAMES`.

        Returns:
            ``(num_shape,)`` or ``(B, num_shape)`` float64.
        """
        from .phenotype import target_weights

        self._require_phenotype()
        arr, single = self._phenotype_array(phenotype)
        ex = self.data.extras
        w = target_weights(arr, list(ex["phenotype_targets"]))
        beta = ex["phenotype_projection_offset"] + w @ ex["phenotype_projection"]
        return beta[0] if single else beta

    def evaluate_phenotype(self, phenotype, *, include_helpers: bool = False) -> np.ndarray:
        """Rest-pose vertices of phenotype values by direct macro-target interpolation.

        This is MakeHuman's own evaluation (base mesh plus weighted targets),
        without the PCA; it loads the targets file on first use.

        Returns:
            ``(V, 3)`` or ``(B, V, 3)`` float64 metres (``(P, 3)`` points with
            ``include_helpers``).
        """
        from .phenotype import target_weights

        self._require_phenotype()
        arr, single = self._phenotype_array(phenotype)
        data = self._phenotype_targets
        w = target_weights(arr, list(data["target_names"]))
        scaled = w * data["target_scale"][None]
        offsets = (scaled @ data["targets"].reshape(len(data["target_names"]), -1)).reshape(len(arr), -1, 3)
        points = data["base"][None].astype(np.float64) + offsets
        if not include_helpers:
            points = points[:, : self.num_vertices]
        return points[0] if single else points

    def phenotype_for_height(self, height_m: float, phenotype: Mapping[str, float] | None = None,
                             *, tolerance_m: float = 5e-4) -> dict[str, float]:
        """``phenotype`` with its ``height`` value chosen so the body is ``height_m`` tall.

        Body height (rest pose, soles to crown) grows monotonically with the
        phenotype's height value, so bisection finds it.

        Raises:
            InputError: the height is outside what the other phenotype values allow.
        """
        from ..errors import InputError

        self._require_phenotype()
        base = dict(phenotype or {})

        def tall(h: float) -> float:
            beta = self.phenotype_to_shape({**base, "height": h})
            return float(np.ptp(self.forward(shape=beta).vertices[:, 1]))

        lo, hi = 0.0, 1.0
        h_lo, h_hi = self.height_range(base)
        if not h_lo - tolerance_m <= height_m <= h_hi + tolerance_m:
            raise InputError(
                f"height {height_m:.3f} m is outside {h_lo:.2f}-{h_hi:.2f} m, the range this "
                f"phenotype allows; give a height in that range"
            )
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if tall(mid) < height_m:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-6:
                break
        return {**base, "height": 0.5 * (lo + hi)}

    def height_range(self, phenotype: Mapping[str, float] | None = None) -> tuple[float, float]:
        """Shortest and tallest rest-pose body this model makes, metres (soles to crown).

        With ``phenotype`` (a phenotype model only): over its ``height`` value from
        0 to 1 with the other values kept, what :meth:`phenotype_for_height` can
        reach. Without: over the shape space's training bodies (for open-body the
        adult phenotype box; otherwise ±:data:`~fiton_usd.constants.SHAPE_SIGMA_LIMIT`
        σ along the direction that changes the height).
        """
        if phenotype is not None:
            self._require_phenotype()
            base = dict(phenotype)
            beta = np.stack([self.phenotype_to_shape({**base, "height": h}) for h in (0.0, 1.0)])
            statures = self._statures(beta)
            return float(statures[0]), float(statures[1])
        return self._training_height_range

    def shape_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The trained range of each shape coefficient: ``(low, high)``, each ``(num_shape,) float64``, σ.

        For a phenotype model (open-body) the exact range of its training bodies
        (the coefficients are multilinear in the phenotype, so their extremes lie
        on :func:`~fiton_usd.models.phenotype.adult_phenotype_corners`).
        """
        if not self.has_phenotype:
            return super().shape_range()
        beta = self._corner_shapes
        return beta.min(axis=0), beta.max(axis=0)

    @cached_property
    def _corner_shapes(self) -> np.ndarray:
        from .phenotype import adult_phenotype_corners

        return self.phenotype_to_shape(adult_phenotype_corners())

    def _statures(self, beta: np.ndarray) -> np.ndarray:
        """Rest-pose heights ``(B,)`` of shape coefficients ``(B, num_shape)``, metres (body vertices only)."""
        v = self.num_vertices
        y = self.data.template[None, :v, 1].astype(np.float64) + beta @ self.data.shapedirs[:v, 1, :].T
        return np.ptp(y, axis=1)

    @cached_property
    def _training_height_range(self) -> tuple[float, float]:
        from ..constants import SHAPE_SIGMA_LIMIT

        if self.has_phenotype:
            statures = self._statures(self._corner_shapes)
            return float(statures.min()), float(statures.max())
        # the height is nearly linear in the shape: crown minus sole vertex, as the body fit models it
        y = self.data.template[: self.num_vertices, 1]
        crown, sole = int(np.argmax(y)), int(np.argmin(y))
        gradient = self.data.shapedirs[crown, 1, :] - self.data.shapedirs[sole, 1, :]
        rest, spread = float(y[crown] - y[sole]), SHAPE_SIGMA_LIMIT * float(np.linalg.norm(gradient))
        return rest - spread, rest + spread

    @cached_property
    def _phenotype_targets(self) -> Mapping:
        if self._phenotype_loader is None:
            raise ModelError(f"{self.name} was loaded without its phenotype targets")
        return self._phenotype_loader()


class HeadModel(ParametricModel):
    """A head model (open-head, FLAME): identity (``shape``), expression, jaw/eye joints.

    ``body_vertex_ids`` maps head vertices to the body mesh they were cut from
    (open-head: the open body); ``neck_loop`` is the ordered boundary at the neck.
    """

    kind = "head"

    @property
    def num_identity(self) -> int:
        return self.num_shape

    @property
    def body_vertex_ids(self) -> np.ndarray | None:
        return self.data.extras.get("body_vertex_ids")
