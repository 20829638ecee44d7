"""Parametric body and head models: the open defaults, SMPL family and FLAME, one API.

``load(spec)`` takes ``"open-body"``, ``"open-head"`` or the path of an official
SMPL / SMPL-H / SMPL-X (``.pkl``/``.npz``) or FLAME (``.pkl``) file and returns a
:class:`BodyModel` or :class:`HeadModel`; both have ``faces``, ``template``,
``joint_names``, ``parents``, ``skin_weights``, ``num_shape``,
``num_expression`` and ``forward(shape, pose, translation, expression)``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path

from ..errors import ModelError
from ._core import lbs, lbs_reference, rodrigues
from ._io import load_official, load_open_body, load_open_head
from ._model import BodyModel, HeadModel, ModelData, ModelOutput, ParametricModel

log = logging.getLogger(__name__)

__all__ = [
    "load",
    "available_models",
    "BodyModel",
    "HeadModel",
    "ModelData",
    "ModelOutput",
    "ParametricModel",
    "lbs",
    "lbs_reference",
    "rodrigues",
]

_OPEN_MODELS: dict[str, Callable[[], ParametricModel]] = {
    "open-body": load_open_body,
    "open-head": load_open_head,
}


def available_models() -> list[str]:
    """Names accepted by :func:`load` besides file paths."""
    return sorted(_OPEN_MODELS)


def load(spec: str | os.PathLike) -> BodyModel | HeadModel:
    """Load a model by name or path.

    Args:
        spec: ``"open-body"``, ``"open-head"``, or a path to an official model file.

    Raises:
        ModelError: an unknown name (the message lists the available ones) or a
            missing file.
        ModelFormatError: a file that is not a model (the message names the
            missing keys) or has arrays of the wrong shapes.
        UnsafePickleError: a pickle that asks for anything but model data.
    """
    if isinstance(spec, str) and spec in _OPEN_MODELS:
        return _OPEN_MODELS[spec]()
    path = Path(spec)
    if path.suffix.lower() in (".pkl", ".npz") or path.exists():
        return load_official(path)
    raise ModelError(
        f"unknown model {str(spec)!r}; available: {', '.join(available_models())}, "
        "or the path of an SMPL/SMPL-H/SMPL-X (.pkl/.npz) or FLAME (.pkl) file"
    )
