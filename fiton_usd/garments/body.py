"""The bodies garments are draped on: the template body and bodies of given shape, as ``BodySurface``."""

from __future__ import annotations

import functools
import logging

import numpy as np

from ..errors import InputError
from ..models import BodyModel, load
from ._types import BodySurface

log = logging.getLogger(__name__)

__all__ = ["TEMPLATE_MODEL", "template_body", "body_of_shape", "model_body"]

#: The body every catalogue garment is draped on: open-body, shape zero, rest (A) pose.
TEMPLATE_MODEL = "open-body"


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
