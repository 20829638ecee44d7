"""Garments: block patterns, meshing, XPBD cloth draping, fitting to avatars, skinning.

See ``_types`` for the data passed between the stages.
"""

from ._types import CATEGORIES, SLOTS, BodySurface, ClothMesh, Fabric, FittedGarment, Garment, GarmentInfo

__all__ = ["CATEGORIES", "SLOTS", "BodySurface", "ClothMesh", "Fabric", "FittedGarment", "Garment", "GarmentInfo"]
