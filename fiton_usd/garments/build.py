"""Catalogue garments from patterns: mesh, place around a body, sew and drape, weld.

``build_garment(pattern)`` drapes a pattern on the template body; the same
``drape_pattern`` drapes it on any body (the ``drape`` fitting method). The
result is deterministic: the same pattern and body give the same points.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from ._types import BodySurface, ClothMesh, Garment
from .body import TEMPLATE_MODEL, template_body

log = logging.getLogger(__name__)

__all__ = ["drape_pattern", "build_garment", "WELD_RELAX_STEPS"]

#: Steps that settle the welded garment after sewing (closes what is left of the seam gaps).
WELD_RELAX_STEPS = 20


def drape_pattern(pattern, body: BodySurface, *, resolution_cm: float | None = None, collider=None,
                  settings=None) -> tuple[ClothMesh, object]:
    """Drape ``pattern`` on ``body`` (rest pose): the welded mesh with its draped points and the sim result.

    Args:
        pattern: a :class:`~fiton_usd.garments.pattern.Pattern`.
        body: the body, whose rest joints place the panels (``placement.place``).
        resolution_cm: mesh edge length (default: the pattern's).
        collider: collision surface (default: the body alone).
        settings: :class:`~fiton_usd.garments.sim.SimSettings` (default settings).
    """
    from .collision import BodyCollider
    from .mesher import mesh_pattern, weld
    from .placement import place
    from .sim import SimSettings, relax, simulate

    started = time.perf_counter()
    flat = mesh_pattern(pattern, resolution_cm=resolution_cm)
    placed = place(flat, pattern, body.joint_names, body.rest_joints)
    if collider is None:
        collider = BodyCollider(body.points, body.triangles)
    result = simulate(placed, pattern.fabric, collider, settings or SimSettings())
    sewn = ClothMesh(points=result.points, triangles=placed.triangles, rest_xy=placed.rest_xy,
                     face_panel=placed.face_panel, panel_names=placed.panel_names, seams=placed.seams,
                     attachments=placed.attachments)
    welded, _ = weld(sewn)
    welded.points = relax(welded.points, welded, pattern.fabric, collider, steps=WELD_RELAX_STEPS).points
    log.info("draped %s: %d vertices, %d steps, %.1f s", pattern.info.id, len(welded.points), result.steps,
             time.perf_counter() - started)
    return welded, result


def build_garment(pattern_path: str | Path, *, resolution_cm: float | None = None) -> Garment:
    """The catalogue garment of the pattern file ``pattern_path``, draped on the template body.

    Raises:
        InputError: the pattern is invalid (the message names the field).
    """
    from .pattern import load_pattern

    pattern = load_pattern(pattern_path)
    mesh, _ = drape_pattern(pattern, template_body(), resolution_cm=resolution_cm)
    return Garment(info=pattern.info, fabric=pattern.fabric, mesh=mesh, template=TEMPLATE_MODEL,
                   pattern=str(pattern_path), regression=None)

