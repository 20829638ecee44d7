"""The bodies garments are draped on: the template body and bodies of given shape, as ``BodySurface``."""

from __future__ import annotations

import functools
import logging

import numpy as np

from ..errors import InputError
from ..models import BodyModel, load
from ._types import BodySurface

log = logging.getLogger(__name__)

__all__ = ["TEMPLATE_MODEL", "STATURE_SIGMA", "SHAPE_LIMIT", "template_body", "body_of_shape", "model_body",
           "sample_wearer_shapes"]

#: The body every catalogue garment is draped on: open-body, shape zero, rest (A) pose.
TEMPLATE_MODEL = "open-body"
#: Spread of open-body's first shape coefficient (stature) among the wearers of one garment size.
#: open-body's β₀ is learned from MakeHuman's uniform height macro, 1.41–2.05 m at ±1σ (32 cm per σ);
#: adults' stature spreads about 10 cm (one SD, women and men together), so 0.3σ.
STATURE_SIGMA = 0.3
#: Sampled shape coefficients are clipped to ±this many σ.
SHAPE_LIMIT = 2.0


@functools.lru_cache(maxsize=4)
def _model(spec: str) -> BodyModel:
    model = load(spec)
    if not isinstance(model, BodyModel):
        raise InputError(f"{spec!r} is a head model; garments are fitted to body models")
    return model


def body_of_shape(shape: np.ndarray | None = None, *, model: str = TEMPLATE_MODEL) -> BodySurface:
    """The rest-pose body of ``model`` with shape coefficients ``shape`` ``(k,)`` (zeros: the template).

    Raises:
        InputError: more coefficients than the model has.
    """
    m = _model(model)
    beta = m.full_shape(shape)
    out = m.forward(shape=beta, dtype=np.float64)
    idx, w = m.skin_influences()
    return BodySurface(points=out.vertices, triangles=np.asarray(m.faces, dtype=np.int64),
                       joint_names=tuple(m.joint_names), parents=np.asarray(m.parents),
                       rest_joints=out.joints, joint_indices=idx, joint_weights=w, model=model, shape=beta)


@functools.lru_cache(maxsize=1)
def _template() -> BodySurface:
    body = body_of_shape(None)
    for array in (body.points, body.triangles, body.rest_joints, body.joint_indices, body.joint_weights, body.shape):
        array.setflags(write=False)  # shared by every caller
    return body


def template_body() -> BodySurface:
    """The template body of the catalogue (:data:`TEMPLATE_MODEL`, shape zero, rest pose); read-only arrays."""
    return _template()


def model_body(body: BodySurface) -> BodySurface | None:
    """The model body with ``body``'s shape and the template's topology, or ``None`` when not open-body.

    An avatar's own Skin may have another vertex order or topology (a stitched
    head, a cut neck); its shape coefficients still give the template-topology
    body the surface binding is carried on. Collisions use the avatar's own skin.
    """
    if body.model != TEMPLATE_MODEL:
        return None
    return body_of_shape(body.shape)


def sample_wearer_shapes(rng: np.random.Generator, count: int, dims: int = 10) -> np.ndarray:
    """``(count, dims)`` open-body shape coefficients of bodies that wear one garment size.

    Standard normal on every coefficient but stature (β₀), which spreads by
    :data:`STATURE_SIGMA`; all clipped to ±:data:`SHAPE_LIMIT`. The bodies garment
    fits are trained (``tools/train_garments.py``) and measured (``tools/eval_garments.py``) on.
    """
    shapes = rng.standard_normal((count, dims))
    shapes[:, 0] *= STATURE_SIGMA
    return np.clip(shapes, -SHAPE_LIMIT, SHAPE_LIMIT)
