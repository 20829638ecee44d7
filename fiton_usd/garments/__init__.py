"""Garments: block patterns, meshing, XPBD cloth draping, fitting to avatars, skin weights, import.

The stages and the data between them (``_types``)::

    Pattern (pattern.load_pattern) ─ mesher.mesh_pattern ─ placement.place ─ sim.simulate
      ─ mesher.weld ─▶ Garment (build.build_garment; usd.write_garment writes the asset)
    Garment ─ fit.fit_garment (surface | regression | drape; skinning.transfer_weights) ─▶ FittedGarment
"""

from ._types import (
    CATEGORIES,
    SLOTS,
    BodySurface,
    ClothMesh,
    DrapeCorrection,
    Fabric,
    FittedGarment,
    Garment,
    GarmentInfo,
)
from .body import body_of_shape, template_body
from .build import build_garment, drape_pattern
from .collision import BodyCollider
from .fit import METHODS, fit_garment
from .importer import import_garment
from .mesher import mesh_pattern, weld
from .pattern import Pattern, load_pattern, parse_pattern
from .placement import ANCHORS, place
from .sim import SimSettings, relax, simulate
from .skinning import transfer_weights

__all__ = [
    "CATEGORIES", "SLOTS", "METHODS", "ANCHORS",
    "BodySurface", "ClothMesh", "DrapeCorrection",
    "Fabric", "FittedGarment", "Garment", "GarmentInfo", "Pattern", "SimSettings",
    "BodyCollider",
    "load_pattern", "parse_pattern", "mesh_pattern", "weld", "place", "simulate", "relax",
    "build_garment", "drape_pattern", "fit_garment", "transfer_weights", "import_garment",
    "body_of_shape", "template_body",
]
