"""Tolerances and fixed numbers, each with where it comes from (one place, as trimesh does)."""

from __future__ import annotations

#: MakeHuman/MPFB2 assets are authored in decimetres; fiton-usd works in metres.
MAKEHUMAN_UNIT_IN_METRES = 0.1

#: y of MakeHuman's ``joint-ground`` cube in ``base.obj`` (decimetres). The macro
#: targets keep the soles on it (within 1 mm), so subtracting it puts every
#: phenotype on y = 0.
MAKEHUMAN_GROUND_Y = -8.18305

#: Number of body vertices of the hm08 basemesh (the ``body`` group, quads).
HM08_BODY_VERTEX_COUNT = 13380

#: Maximum skin influences kept per vertex (UsdSkel and game engines handle 8).
MAX_SKIN_INFLUENCES = 8

#: Weights below this are dropped before normalising (MakeHuman writes 1e-4 noise).
MIN_SKIN_WEIGHT = 1e-4

#: Mirror symmetry of the derived templates, metres (issue 2 asks 1 mm).
SYMMETRY_TOLERANCE = 1e-3

#: Skin weights of a vertex sum to 1 within this.
WEIGHT_SUM_TOLERANCE = 1e-5

#: MakeHuman age anchors (macro.json): value -> years, piecewise linear.
MAKEHUMAN_AGE_ANCHORS = ((0.0, 1.0), (0.1875, 11.0), (0.5, 25.0), (1.0, 90.0))

#: Adults, for the shape space: the PCA is learned from phenotypes of this age range.
ADULT_AGE_YEARS = (18.0, 80.0)

#: Vertices closer than this are one vertex when a mesh file is read (file units, metres for
#: ours). OBJ stores positions as text with 6 decimals (fiton's writer, trimesh's and PIFu's
#: ``%f``), so copies of a vertex split at a UV seam agree within one unit of the 6th decimal;
#: the open body's and head's closest distinct vertices are 0.34 mm apart, 340 times more.
WELD_TOLERANCE = 1e-6
