"""Fitting models to observations: the SMPLify-style body fit (later: silhouette refinement, face fit)."""

from __future__ import annotations

from .body import BodyFit, default_focal, fit_body_keypoints

__all__ = ["BodyFit", "default_focal", "fit_body_keypoints"]
