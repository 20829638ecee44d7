"""Fitting models to observations.

``body``: the SMPLify-style body fit to keypoints (camera and global orientation,
then pose and shape, then the silhouette refinement against the person mask);
``face``: head identity, expression and head pose fitted to face-mesh landmarks
through the committed landmark correspondence; ``correspondence``: where each
BODY_25 keypoint sits on a body model; ``_solve``: the projection and damping
both fits share.
"""

from __future__ import annotations

from .body import BodyFit, default_focal, fit_body_keypoints
from .face import FaceFit, fit_face

__all__ = ["BodyFit", "FaceFit", "default_focal", "fit_body_keypoints", "fit_face"]
