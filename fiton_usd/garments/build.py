"""Catalogue garments from patterns: mesh, place around a body, sew and drape, weld.

``build_garment(pattern)`` drapes a pattern on the template body; the same
``drape_pattern`` drapes it on any body (the ``drape`` fitting method). The
result is deterministic: the same pattern and body give the same points.

Draping runs in phases, each an XPBD simulation continuing the last:

1. **sew** — weightless, no attachments: the panels, placed around the body
   (``placement``), are pulled together along their seams, colliding with the
   body; it ends when every seam pair is closed or after ``sew_steps``;
2. **settle** — gravity on; every attachment (collar, waist) holds where it now
   is for ``hold_steps``, then the collar lets go while a waistband keeps
   holding (:data:`HELD_ATTACHMENTS`: a belt or elastic, without which heavy
   bottoms slide off the hips); it ends at rest (the stop rule) or after
   ``settle_steps``.

Then the seams are welded (each pair becomes one vertex) and a short relax
closes what is left of the gaps.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ._types import BodySurface, ClothMesh, Garment
from .body import TEMPLATE_MODEL, template_body

log = logging.getLogger(__name__)

#: Attachments that hold through the whole settling phase (the others let go after ``hold_steps``).
HELD_ATTACHMENTS = ("waist",)
#: m/s: seams that close as fast as the solver can pull them (stitches, not sewing).
UNCAPPED_SEAM_SPEED = 1e3
__all__ = ["DrapeSettings", "drape_pattern", "build_garment", "held_vertices", "HELD_ATTACHMENTS"]


@dataclass(frozen=True)
class DrapeSettings:
    """The phases of :func:`drape_pattern` (seconds of simulated time at 60 steps per second).

    Attributes:
        sew_steps: steps of the sewing phase at most (it ends early once every seam is closed).
        seam_closed: m; a seam pair this close counts as sewn.
        grow_steps: steps over which the body grows back.
        settle_steps: steps of the settling phase at most.
        hold_steps: steps the attachments hold during settling.
        damping: 1/s, all phases (quasi-static draping: the drape, not the motion, matters).
        stop_speed: m/s, the settling phase's stop rule.
        relax_steps: steps of the relax after welding.
    """

    sew_steps: int = 200
    seam_closed: float = 0.004
    grow_steps: int = 40
    settle_steps: int = 360
    hold_steps: int = 30
    damping: float = 6.0
    stop_speed: float = 0.03
    relax_steps: int = 20


def drape_pattern(pattern, body: BodySurface, *, resolution_cm: float | None = None, collider=None,
                  drape: DrapeSettings = DrapeSettings()) -> tuple[ClothMesh, object]:
    """Drape ``pattern`` on ``body`` (rest pose): the welded mesh with its draped points, and the last sim result.

    Args:
        pattern: a :class:`~fiton_usd.garments.pattern.Pattern`.
        body: the body, whose rest joints place the panels (``placement.place``).
        resolution_cm: mesh edge length (default: the pattern's).
        collider: what the garment settles on (default: the body alone; inner layers join it
            for an outer garment). Sewing and growing use the body alone.
        drape: the phases (see the module docstring).
    """
    from .collision import BodyCollider
    from .mesher import mesh_pattern, weld
    from .placement import place
    from .sim import ClothSystem, SimSettings, relax, simulate

    started = time.perf_counter()
    flat = mesh_pattern(pattern, resolution_cm=resolution_cm)
    placed = place(flat, pattern, body.joint_names, body.rest_joints)
    fabric = pattern.fabric
    base = SimSettings(damping=drape.damping, gravity_ramp_time=0.0, seam_ramp_time=0.0,
                       attachment_release_time=0.0, stop_speed=drape.stop_speed)
    system = ClothSystem(placed, fabric, self_distance=base.self_distance)
    seams = placed.seams

    # 1. sew weightless around the body; panels are placed so seams close outside it
    moving = BodyCollider(body.points, body.triangles)
    sew = replace(base, gravity=(0.0, 0.0, 0.0), max_steps=drape.sew_steps, stop_speed=0.0)  # ends when sewn

    def closed(_index, s):
        gap = np.linalg.norm(s.x[seams[:, 0]] - s.x[seams[:, 1]], axis=1).max() if len(seams) else 0.0
        if gap < drape.seam_closed:
            raise _Sewn(s)

    try:
        result = simulate(placed, fabric, moving, sew, system=system, callback=closed)
        x, v = result.points, result.velocities
    except _Sewn as done:
        x, v = done.state.x, done.state.v
    gaps = np.linalg.norm(x[seams[:, 0]] - x[seams[:, 1]], axis=1) if len(seams) else np.zeros(1)
    if gaps.max() > drape.seam_closed:
        log.info("%s: %d of %d seam pairs still open after sewing (widest %.0f mm); welding closes them",
                    pattern.info.id, int(np.sum(gaps > drape.seam_closed)), len(gaps), 1000 * gaps.max())
    sew_gap = float(gaps.max())

    # 3. settle under gravity: every attachment holds where it now is for a while; a waistband
    #    keeps holding (a belt or elastic: friction alone lets heavy bottoms slide off the hips)
    settle_on = collider if collider is not None else moving
    targets = {name: x[ids] for name, ids in placed.attachments.items()}
    settle = replace(base, max_steps=drape.hold_steps, seam_max_speed=UNCAPPED_SEAM_SPEED,
                     attachment_release_time=drape.settle_steps * base.dt, gravity_ramp_time=0.25, stop_speed=0.0)
    result = simulate(replace(placed, points=x), fabric, settle_on, settle, system=system, velocities=v,
                      targets=targets)
    belts = {name: ids for name, ids in placed.attachments.items() if name in HELD_ATTACHMENTS}
    held = replace(placed, points=result.points, attachments=belts)
    settle = replace(settle, max_steps=drape.settle_steps - drape.hold_steps, stop_speed=drape.stop_speed,
                     gravity_ramp_time=0.0)
    result = simulate(held, fabric, settle_on, settle, system=ClothSystem(held, fabric), velocities=result.velocities,
                      targets={name: targets[name] for name in belts})

    # weld the seams and close what is left of the gaps
    sewn = replace(placed, points=result.points)
    welded, _ = weld(sewn)
    welded.points = relax(welded.points, welded, fabric, settle_on, steps=drape.relax_steps,
                          pins=held_vertices(welded)).points
    log.info("draped %s: %d vertices, seams %.1f mm after sewing, %d settling steps (at rest: %s), %.1f s",
             pattern.info.id, len(welded.points), 1000 * sew_gap, result.steps, result.converged,
             time.perf_counter() - started)
    return welded, result


def held_vertices(cloth: ClothMesh) -> np.ndarray | None:
    """Vertex ids of the attachments in :data:`HELD_ATTACHMENTS` (a waistband), or ``None``."""
    ids = [np.asarray(v, dtype=np.int64) for k, v in cloth.attachments.items() if k in HELD_ATTACHMENTS]
    return np.unique(np.concatenate(ids)) if ids else None


class _Sewn(Exception):
    """Ends the sewing phase early (raised from the simulation's callback)."""

    def __init__(self, state):
        super().__init__("sewn")
        self.state = state


def build_garment(pattern_path: str | Path, *, resolution_cm: float | None = None) -> Garment:
    """The catalogue garment of the pattern file ``pattern_path``, draped on the template body.

    Raises:
        InputError: the pattern is invalid (the message names the field).
    """
    from .pattern import load_pattern

    pattern = load_pattern(pattern_path)
    mesh, _ = drape_pattern(pattern, template_body(), resolution_cm=resolution_cm)
    return Garment(info=pattern.info, fabric=pattern.fabric, mesh=mesh, template=TEMPLATE_MODEL,
                   pattern=str(pattern_path), regression=None,
                   resolution_cm=resolution_cm if resolution_cm is not None else pattern.resolution_cm)
