"""MakeHuman's macro phenotype parameters and their target interpolation (pure numpy).

MakeHuman describes a body by macro parameters in [0, 1] (gender, age, muscle,
weight, height, proportions and three ethnic weights). Each macro *target* is a
vertex offset authored for one combination of anchor values, e.g.
``universal-female-young-averagemuscle-maxweight``; a body is the base mesh plus
every target times the product of its factors' interpolation weights
(``macrodetails/macro.json``). This module computes those weights; the offsets
themselves live in the model files.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence

import numpy as np

from ..constants import ADULT_AGE_YEARS, MAKEHUMAN_AGE_ANCHORS
from ..errors import InputError, ShapeError

log = logging.getLogger(__name__)

__all__ = [
    "PHENOTYPE_NAMES",
    "DEFAULT_PHENOTYPE",
    "PHENOTYPE_RANGES",
    "RACES",
    "phenotype_vector",
    "factor_weights",
    "target_weights",
    "age_from_years",
    "years_from_age",
    "age_range_years",
    "sample_adult_phenotypes",
    "adult_phenotype_corners",
]

#: Order of the columns of a phenotype array.
PHENOTYPE_NAMES = (
    "gender", "age", "muscle", "weight", "height", "proportions",
    "african", "asian", "caucasian",
)
RACES = ("african", "asian", "caucasian")

#: MakeHuman's default human: every macro at 0.5, the three ethnic weights equal.
DEFAULT_PHENOTYPE: Mapping[str, float] = {
    "gender": 0.5, "age": 0.5, "muscle": 0.5, "weight": 0.5, "height": 0.5,
    "proportions": 0.5, "african": 1 / 3, "asian": 1 / 3, "caucasian": 1 / 3,
}

#: Valid value range per parameter. Age starts at MakeHuman's "child" anchor
#: (0.1875, 11 years): the baby targets are not shipped with the open model.
PHENOTYPE_RANGES: Mapping[str, tuple[float, float]] = {
    name: ((0.1875, 1.0) if name == "age" else (0.0, 1.0)) for name in PHENOTYPE_NAMES
}

_AGE_VALUES = np.array([a for a, _ in MAKEHUMAN_AGE_ANCHORS])
_AGE_YEARS = np.array([y for _, y in MAKEHUMAN_AGE_ANCHORS])


def age_from_years(years: float | np.ndarray) -> np.ndarray:
    """MakeHuman age value in [0, 1] for an age in years (1 to 90, piecewise linear)."""
    years = np.asarray(years, dtype=np.float64)
    if np.any((years < _AGE_YEARS[0]) | (years > _AGE_YEARS[-1])):
        raise InputError(f"age {years!r} years is outside 1..90 years, MakeHuman's range")
    return np.interp(years, _AGE_YEARS, _AGE_VALUES)


def years_from_age(age: float | np.ndarray) -> np.ndarray:
    """Age in years for a MakeHuman age value in [0, 1]."""
    return np.interp(np.asarray(age, dtype=np.float64), _AGE_VALUES, _AGE_YEARS)


def age_range_years() -> tuple[float, float]:
    """Youngest and oldest age in years a phenotype may have (:data:`PHENOTYPE_RANGES` ``age``)."""
    lo, hi = PHENOTYPE_RANGES["age"]
    return float(years_from_age(lo)), float(years_from_age(hi))


def phenotype_vector(values: Mapping[str, float] | None = None) -> np.ndarray:
    """A ``(9,) float64`` phenotype array from named values; missing names take the default.

    Raises:
        InputError: an unknown name (the message lists the valid ones) or a value
            outside its range.
    """
    values = dict(values or {})
    unknown = sorted(set(values) - set(PHENOTYPE_NAMES))
    if unknown:
        raise InputError(
            f"unknown phenotype parameter(s) {unknown}; valid: {', '.join(PHENOTYPE_NAMES)}"
        )
    out = np.array([float(values.get(n, DEFAULT_PHENOTYPE[n])) for n in PHENOTYPE_NAMES])
    _check_ranges(out[None])
    return out


def _check_ranges(phenotype: np.ndarray) -> None:
    for i, name in enumerate(PHENOTYPE_NAMES):
        lo, hi = PHENOTYPE_RANGES[name]
        col = phenotype[:, i]
        bad = (col < lo - 1e-9) | (col > hi + 1e-9) | ~np.isfinite(col)
        if np.any(bad):
            raise InputError(
                f"phenotype {name}={float(col[bad][0])!r} is outside [{lo}, {hi}]"
                + (" (the open model starts at MakeHuman's child anchor, 11 years)"
                   if name == "age" else "")
            )


def _piecewise(value: np.ndarray, anchors: Sequence[float], labels: Sequence[str]) -> dict:
    """Hat-function weights of ``value`` over increasing ``anchors`` (macro.json parts)."""
    out = {}
    for i, label in enumerate(labels):
        hat = np.zeros_like(value)
        if i > 0:
            lo, mid = anchors[i - 1], anchors[i]
            rising = (value >= lo) & (value <= mid)
            hat = np.where(rising, (value - lo) / (mid - lo), hat)
        if i < len(anchors) - 1:
            mid, hi = anchors[i], anchors[i + 1]
            falling = (value >= mid) & (value <= hi)
            hat = np.where(falling, (hi - value) / (hi - mid), hat)
        out[label] = hat
    return out


def factor_weights(phenotype: np.ndarray) -> dict[str, np.ndarray]:
    """Interpolation weight of every macro factor label.

    Args:
        phenotype: ``(B, 9) float`` in the order of :data:`PHENOTYPE_NAMES`.

    Returns:
        ``label -> (B,) float``, for the labels used in target names (``female``,
        ``young``, ``maxweight``, ``idealproportions``, ``asian``, ``universal`` …).
        Height and proportions have no average target: at 0.5 both of their
        weights are 0, as in MakeHuman.
    """
    phenotype = np.asarray(phenotype, dtype=np.float64)
    if phenotype.ndim != 2 or phenotype.shape[1] != len(PHENOTYPE_NAMES):
        raise ShapeError(
            f"phenotype must have shape (B, {len(PHENOTYPE_NAMES)}), got {phenotype.shape}"
        )
    _check_ranges(phenotype)
    g, age, muscle, weight, height, prop = (phenotype[:, i] for i in range(6))
    w = {"universal": np.ones_like(g), "female": 1.0 - g, "male": g}
    w |= _piecewise(age, _AGE_VALUES, ("baby", "child", "young", "old"))
    w |= _piecewise(muscle, (0.0, 0.5, 1.0), ("minmuscle", "averagemuscle", "maxmuscle"))
    w |= _piecewise(weight, (0.0, 0.5, 1.0), ("minweight", "averageweight", "maxweight"))
    w["minheight"] = np.clip(1.0 - 2.0 * height, 0.0, 1.0)
    w["maxheight"] = np.clip(2.0 * height - 1.0, 0.0, 1.0)
    w["uncommonproportions"] = np.clip(1.0 - 2.0 * prop, 0.0, 1.0)
    w["idealproportions"] = np.clip(2.0 * prop - 1.0, 0.0, 1.0)
    races = phenotype[:, 6:9]
    total = races.sum(axis=1, keepdims=True)
    races = np.where(total > 0, races / np.where(total > 0, total, 1.0), 1.0 / 3.0)
    for i, race in enumerate(RACES):
        w[race] = races[:, i]
    return w


def target_weights(phenotype: np.ndarray, targets: Sequence[str]) -> np.ndarray:
    """Weights ``(B, T) float64`` of macro targets named like ``universal-female-young-…``.

    A target's weight is the product of the weights of the factors in its name.
    """
    factors = factor_weights(phenotype)
    out = np.empty((phenotype.shape[0], len(targets)))
    for t, name in enumerate(targets):
        col = np.ones(phenotype.shape[0])
        for label in name.split("-"):
            col = col * factors[label]
        out[:, t] = col
    return out


def sample_adult_phenotypes(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 9)`` adult phenotypes: macros uniform over MakeHuman's range, age 18–80 years.

    The ethnic weights are Dirichlet(1, 1, 1). This is the distribution the open
    body's PCA shape space is learned from.
    """
    ph = np.empty((n, len(PHENOTYPE_NAMES)))
    ph[:, 0] = rng.uniform(0.0, 1.0, n)
    ph[:, 1] = age_from_years(rng.uniform(*ADULT_AGE_YEARS, n))
    ph[:, 2:6] = rng.uniform(0.0, 1.0, (n, 4))
    ph[:, 6:9] = rng.dirichlet((1.0, 1.0, 1.0), n)
    return ph


def adult_phenotype_corners() -> np.ndarray:
    """``(N, 9)`` corners of the box :func:`sample_adult_phenotypes` draws from.

    Every macro at its anchors inside the box (age: 18 years, MakeHuman's young
    anchor, 80 years), one ethnic weight at 1. Within a box cell a body's vertices
    (and shape coefficients) are multilinear in the phenotype, so each extreme of
    the training bodies lies on one of these corners.
    """
    ages = [float(age_from_years(ADULT_AGE_YEARS[0])), 0.5, float(age_from_years(ADULT_AGE_YEARS[1]))]
    thirds = (0.0, 0.5, 1.0)
    grid = np.array(np.meshgrid((0.0, 1.0), ages, thirds, thirds, thirds, thirds, indexing="ij"))
    macros = grid.reshape(6, -1).T
    races = np.eye(len(RACES))
    return np.concatenate([np.repeat(macros, len(races), axis=0), np.tile(races, (len(macros), 1))], axis=1)
