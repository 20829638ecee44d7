"""Sewing patterns: the JSON file format, its dataclasses, loading and validation.

A pattern file (``catalog/<id>/<id>.pattern.json``) describes a garment as flat panels
cut from a fabric, the seams that sew their edges together and where each panel starts
around the body before a cloth simulator sews and drapes it. Lengths are in **cm**.
``docs/patterns.md`` documents the same format with a full example.

::

    {
      "format": "fiton-pattern/1",
      "info": {"id": "tshirt", "name": "T-shirt", "category": "short_sleeve_top", "slot": "top",
               "layer": 0, "size": "M", "colour": [0.8, 0.1, 0.1], "texture": null},
      "fabric": {"name": "cotton jersey", "stretch": 2000, "shear": 200, "bend": 2e-6,
                 "density": 0.18, "thickness": 0.001, "friction": 0.4},
      "resolution_cm": 1.5,
      "panels": [
        {"name": "front",
         "vertices": [[-26, -30], [26, -30], [26, 8], ...],        # cm, closed outline
         "edges": [{}, {"curve": [[28, 0], [27, 5]]}, ...],       # optional; one per vertex
         "placement": {"anchor": "chest_front", "offset_cm": [0, 0, 20],
                       "rotation_deg": [0, 0, 0], "wrap_radius_cm": 20}}
      ],
      "stitches": [{"a": ["front", 1], "b": ["back", 5], "reverse": true}],
      "attachments": {"collar": [["front", 4], ["back", 4]]}
    }

Conventions:

* A panel's ``vertices`` are its corners, counter-clockwise **seen from outside the body**
  (x to the viewer's right, y up), so the panel's normal ``+z`` points away from the body.
  Edge ``i`` runs from vertex ``i`` to vertex ``i + 1`` (the last one closes the outline).
* ``edges[i]`` is ``{}`` (a straight edge) or ``{"curve": [[cx1, cy1], [cx2, cy2]]}``: a
  cubic Bézier with those two control points (cm). ``edges`` may be left out: all straight.
* A stitch sews edge ``a = [panel, edge index]`` to edge ``b``; ``reverse`` says that ``b``
  runs opposite to ``a`` (the usual case for two panels seen from outside, e.g. a side seam).
  The two edges must have the same length within :data:`STITCH_LENGTH_RTOL` /
  :data:`STITCH_LENGTH_ATOL_CM`, and an edge is sewn at most once.
* ``placement``: the panel's 2-D point ``(x, y)`` becomes ``(x, y, 0)`` cm in a local frame
  whose ``z`` is the panel's outward normal; with ``wrap_radius_cm`` it is first rolled
  onto a cylinder around the local ``y`` axis (axis at ``z = -radius``, ``x`` an arc length)
  whose radius may change along ``y`` by ``wrap_taper`` (cm of radius per cm of ``y``, a
  cone: trouser legs); then it is turned by ``rotation_deg`` (x, y, z Euler angles, applied
  in that order) and moved by ``offset_cm``, both in the frame of the named ``anchor``
  (see :data:`fiton_usd.garments.placement.ANCHORS`).
* ``attachments``: name (``collar``, ``waist``) → edges held near where sewing left them
  while the garment settles (a ``waist`` holds throughout: see ``build.HELD_ATTACHMENTS``).

Validation raises :class:`~fiton_usd.errors.InputError` naming the file, the JSON path of
the field (``panels[2].edges[1].curve``) and the fix.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._types import CATEGORIES, SLOTS, Fabric, GarmentInfo

log = logging.getLogger(__name__)

__all__ = [
    "FORMAT", "STITCH_LENGTH_RTOL", "STITCH_LENGTH_ATOL_CM", "MIN_EDGE_CM", "CURVE_SAMPLES",
    "Edge", "Placement", "Panel", "Stitch", "Pattern",
    "load_pattern", "parse_pattern", "edge_polyline", "edge_length", "panel_outline", "panel_area_cm2",
]

#: The value of a pattern file's ``format`` field.
FORMAT = "fiton-pattern/1"

#: Two sewn edges may differ in length by this fraction of the longer one (5 %: a little
#: ease, as a sleeve cap has over its armhole, is sewn in; more is a drafting error)...
STITCH_LENGTH_RTOL = 0.05
#: ...or by this many cm, whichever is larger (1 cm matters on short edges such as a neckband).
STITCH_LENGTH_ATOL_CM = 1.0

#: Edges shorter than this (cm) are degenerate: below a mesh resolution of ~1 cm they vanish.
MIN_EDGE_CM = 0.5

#: Largest magnitude of any number in a pattern: no length (cm), angle (degrees), stiffness
#: or density comes near it, and geometry of larger values overflows float64 to inf.
MAX_NUMBER = 1e9

#: Points per Bézier edge for lengths, areas and intersection tests (sub-millimetre error at
#: the curvatures of garment patterns).
CURVE_SAMPLES = 64


@dataclass(frozen=True)
class Edge:
    """One edge of a panel outline, from vertex ``i`` to vertex ``i + 1``.

    Attributes:
        curve: ``(2, 2) float64`` cm, the two control points of a cubic Bézier, or ``None``
            for a straight edge.
    """

    curve: tuple[tuple[float, float], tuple[float, float]] | None = None


@dataclass(frozen=True)
class Placement:
    """Where a panel starts around the body (see the module docstring).

    Attributes:
        anchor: a name of :data:`fiton_usd.garments.placement.ANCHORS`.
        offset_cm: ``(3,)`` translation in the anchor frame, cm.
        rotation_deg: ``(3,)`` x, y, z Euler angles in degrees, applied in that order.
        wrap_radius_cm: radius of the cylinder the panel is rolled onto at ``y = 0``, or ``None`` (flat).
        wrap_taper: change of that radius per cm of panel ``y`` (0: a cylinder).
    """

    anchor: str
    offset_cm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wrap_radius_cm: float | None = None
    wrap_taper: float = 0.0


@dataclass(frozen=True)
class Panel:
    """A flat piece of fabric.

    Attributes:
        name: unique within the pattern.
        vertices_cm: ``(n, 2) float64`` cm, corners counter-clockwise seen from outside.
        edges: ``n`` edges; edge ``i`` runs from corner ``i`` to corner ``(i + 1) % n``.
        placement: where the panel starts around the body.
    """

    name: str
    vertices_cm: np.ndarray
    edges: tuple[Edge, ...]
    placement: Placement


@dataclass(frozen=True)
class Stitch:
    """A seam: edge ``a = (panel name, edge index)`` sewn to edge ``b``; ``reverse``: ``b`` runs opposite to ``a``."""

    a: tuple[str, int]
    b: tuple[str, int]
    reverse: bool = True


@dataclass(frozen=True)
class Pattern:
    """A garment's sewing pattern.

    Attributes:
        info / fabric: catalogue metadata and fabric (see ``_types``).
        panels: in file order.
        stitches: seams.
        attachments: name → ``((panel name, edge index), ...)`` held while settling.
        resolution_cm: default mesh edge length, cm.
        source: the file it was read from (for messages).
    """

    info: GarmentInfo
    fabric: Fabric
    panels: tuple[Panel, ...]
    stitches: tuple[Stitch, ...]
    attachments: dict[str, tuple[tuple[str, int], ...]]
    resolution_cm: float
    source: str = "<memory>"

    def panel(self, name: str) -> Panel:
        """The panel called ``name``."""
        for p in self.panels:
            if p.name == name:
                return p
        raise InputError(f"{self.source}: no panel {name!r}; panels are {[p.name for p in self.panels]}")

    def panel_index(self, name: str) -> int:
        """Index in :attr:`panels` of the panel called ``name``."""
        return [p.name for p in self.panels].index(self.panel(name).name)


# --------------------------------------------------------------------------- geometry


def edge_polyline(panel: Panel, i: int, samples: int = CURVE_SAMPLES) -> np.ndarray:
    """``(samples + 1, 2) float64`` cm: points along edge ``i`` evenly in the curve parameter, both ends included."""
    v = panel.vertices_cm
    p0, p3 = v[i], v[(i + 1) % len(v)]
    t = np.linspace(0.0, 1.0, samples + 1)[:, None]
    curve = panel.edges[i].curve
    if curve is None:
        return p0 + t * (p3 - p0)
    p1, p2 = np.asarray(curve[0], dtype=np.float64), np.asarray(curve[1], dtype=np.float64)
    return ((1 - t) ** 3) * p0 + 3 * ((1 - t) ** 2) * t * p1 + 3 * (1 - t) * t * t * p2 + (t ** 3) * p3


def edge_length(panel: Panel, i: int) -> float:
    """Arc length of edge ``i``, cm."""
    pts = edge_polyline(panel, i)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def panel_outline(panel: Panel, samples: int = CURVE_SAMPLES) -> np.ndarray:
    """``(N, 2) float64`` cm: the closed outline as a polyline (each edge without its end point)."""
    return np.concatenate([edge_polyline(panel, i, samples)[:-1] for i in range(len(panel.edges))])


def panel_area_cm2(panel: Panel) -> float:
    """Signed area enclosed by the outline, cm² (positive when counter-clockwise)."""
    p = panel_outline(panel, 256)
    q = np.roll(p, -1, axis=0)
    return float(0.5 * (p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]).sum())


def _self_intersection(panel: Panel) -> tuple[int, int] | None:
    """The first pair of edges of ``panel`` whose polylines cross or touch (not at a shared corner), or ``None``."""
    polys = [edge_polyline(panel, i)[:-1] for i in range(len(panel.edges))]
    owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(polys)])
    a0 = np.concatenate(polys)
    a1 = np.roll(a0, -1, axis=0)
    n = len(a0)

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    P0, P1, Q0, Q1 = a0[:, None], a1[:, None], a0[None], a1[None]
    d1, d2, d3, d4 = orient(P0, P1, Q0), orient(P0, P1, Q1), orient(Q0, Q1, P0), orient(Q0, Q1, P1)
    collinear = (d1 == 0) & (d2 == 0)
    hit = (d1 * d2 <= 0) & (d3 * d4 <= 0) & ~collinear
    k = np.arange(n)
    gap = np.abs(k[:, None] - k[None])
    hit &= (gap > 1) & (gap < n - 1)  # neighbouring segments share an end point
    hit = np.triu(hit)
    if not hit.any():
        return None
    i, j = np.argwhere(hit)[0]
    return int(owner[i]), int(owner[j])


# --------------------------------------------------------------------------- parsing


class _Reader:
    """Checks fields of the JSON document and raises errors naming file, JSON path and fix."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, message: str) -> InputError:
        return InputError(f"{self.source}: {path}: {message}")

    def obj(self, value, path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path, f"expected an object, got {value!r}")
        allowed = required + optional
        for key in value:
            if key not in allowed:
                raise self.fail(f"{path}.{key}" if path else key,
                                f"unknown field {key!r}; the fields here are {list(allowed)}: remove or rename it")
        for key in required:
            if key not in value:
                raise self.fail(f"{path}.{key}" if path else key, f"missing required field {key!r}: add it")
        return value

    def number(self, value, path: str, *, positive: bool = False, non_negative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or (
                isinstance(value, float) and not math.isfinite(value)):
            raise self.fail(path, f"expected a number, got {value!r}")
        if abs(value) > MAX_NUMBER:  # (an int of any size compares exactly; float() could overflow)
            raise self.fail(path, f"{value!r} is out of range (|x| <= {MAX_NUMBER:g}); "
                                  "give a value in the field's units")
        if positive and value <= 0:
            raise self.fail(path, f"must be positive, got {value!r}")
        if non_negative and value < 0:
            raise self.fail(path, f"must not be negative, got {value!r}")
        return float(value)

    def integer(self, value, path: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"expected an integer, got {value!r}")
        return value

    def string(self, value, path: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"expected a non-empty string, got {value!r}")
        return value

    def vector(self, value, path: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(path, f"expected a list of {n} numbers, got {value!r}")
        return tuple(self.number(x, f"{path}[{k}]") for k, x in enumerate(value))

    def choice(self, value, path: str, choices) -> str:
        value = self.string(value, path)
        if value not in choices:
            raise self.fail(path, f"unknown value {value!r}; use one of {list(choices)}")
        return value

    def edge_ref(self, value, path: str, panels: dict[str, Panel]) -> tuple[str, int]:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(path, f"expected [panel name, edge index], got {value!r}")
        name = self.string(value[0], f"{path}[0]")
        if name not in panels:
            raise self.fail(f"{path}[0]", f"no panel {name!r}; panels are {list(panels)}")
        index = self.integer(value[1], f"{path}[1]")
        n = len(panels[name].edges)
        if not 0 <= index < n:
            raise self.fail(f"{path}[1]", f"panel {name!r} has edges 0..{n - 1}, got {index!r}")
        return name, index


def load_pattern(path: str | Path) -> Pattern:
    """Read and validate a pattern file.

    Raises:
        InputError: unreadable file, invalid JSON or an invalid pattern (the message names
            the file, the JSON path of the field and the fix).
    """
    from ..jsonfile import read_json

    path = Path(path)
    data = read_json(path, "pattern file", f"write the pattern as {FORMAT!r} JSON (see the catalogue's patterns)")
    return parse_pattern(data, str(path))


def parse_pattern(data: dict, source: str = "<memory>") -> Pattern:
    """Validate a pattern document (the parsed JSON) and build a :class:`Pattern`.

    Args:
        data: the document.
        source: what to call it in messages (the file path).

    Raises:
        InputError: see :func:`load_pattern`.
    """
    from .placement import ANCHORS

    r = _Reader(source)
    r.obj(data, "", ("format", "info", "fabric", "panels", "stitches"), ("resolution_cm", "attachments"))
    if data["format"] != FORMAT:
        raise r.fail("format", f"unknown format {data['format']!r}; this reader reads {FORMAT!r}")

    info = _parse_info(r, data["info"])
    fabric = _parse_fabric(r, data["fabric"])
    resolution = r.number(data.get("resolution_cm", 1.5), "resolution_cm", positive=True)

    if not isinstance(data["panels"], list) or not data["panels"]:
        raise r.fail("panels", f"expected a non-empty list of panels, got {data['panels']!r}")
    panels: dict[str, Panel] = {}
    for k, item in enumerate(data["panels"]):
        panel = _parse_panel(r, item, f"panels[{k}]", ANCHORS)
        if panel.name in panels:
            raise r.fail(f"panels[{k}].name", f"panel name {panel.name!r} is used twice: rename one")
        panels[panel.name] = panel

    if not isinstance(data["stitches"], list):
        raise r.fail("stitches", f"expected a list of stitches, got {data['stitches']!r}")
    stitches = []
    sewn: dict[tuple[str, int], str] = {}
    for k, item in enumerate(data["stitches"]):
        path = f"stitches[{k}]"
        r.obj(item, path, ("a", "b"), ("reverse",))
        a, b = r.edge_ref(item["a"], f"{path}.a", panels), r.edge_ref(item["b"], f"{path}.b", panels)
        reverse = item.get("reverse", True)
        if not isinstance(reverse, bool):
            raise r.fail(f"{path}.reverse", f"expected true or false, got {reverse!r}")
        if a == b:
            raise r.fail(path, f"edge {a[1]} of panel {a[0]!r} is sewn to itself: pick two different edges")
        for side, ref in (("a", a), ("b", b)):
            if ref in sewn:
                raise r.fail(f"{path}.{side}", f"edge {ref[1]} of panel {ref[0]!r} is already sewn by {sewn[ref]}; "
                                               "an edge is sewn once: split the edge or remove one stitch")
            sewn[ref] = path
        la, lb = edge_length(panels[a[0]], a[1]), edge_length(panels[b[0]], b[1])
        tol = max(STITCH_LENGTH_RTOL * max(la, lb), STITCH_LENGTH_ATOL_CM)
        if abs(la - lb) > tol:
            raise r.fail(path, f"edge {a[1]} of panel {a[0]!r} is {la:.2f} cm long but edge {b[1]} of panel {b[0]!r} "
                               f"is {lb:.2f} cm; sewn edges must match within {tol:.2f} cm: redraw one of them")
        stitches.append(Stitch(a, b, reverse))

    attachments: dict[str, tuple[tuple[str, int], ...]] = {}
    raw = data.get("attachments", {})
    if not isinstance(raw, dict):
        raise r.fail("attachments", f"expected an object of name → edges, got {raw!r}")
    for name, refs in raw.items():
        path = f"attachments.{name}"
        if not isinstance(refs, list) or not refs:
            raise r.fail(path, f"expected a non-empty list of [panel, edge], got {refs!r}")
        attachments[name] = tuple(r.edge_ref(ref, f"{path}[{k}]", panels) for k, ref in enumerate(refs))

    log.debug("%s: %d panels, %d stitches", source, len(panels), len(stitches))
    return Pattern(info, fabric, tuple(panels.values()), tuple(stitches), attachments, resolution, source)


def _parse_info(r: _Reader, d) -> GarmentInfo:
    r.obj(d, "info", ("id", "name", "category", "slot"), ("layer", "size", "colour", "texture"))
    ident = r.string(d["id"], "info.id")
    if not ident.isidentifier():
        raise r.fail("info.id", f"{ident!r} is not a valid USD identifier: use letters, digits and _")
    colour = r.vector(d.get("colour", [0.5, 0.5, 0.5]), "info.colour", 3)
    if not all(0.0 <= c <= 1.0 for c in colour):
        raise r.fail("info.colour", f"linear RGB in [0, 1] expected, got {list(colour)!r}")
    texture = d.get("texture")
    if texture is not None:
        texture = r.string(texture, "info.texture")
    return GarmentInfo(
        id=ident, name=r.string(d["name"], "info.name"),
        category=r.choice(d["category"], "info.category", CATEGORIES),
        slot=r.choice(d["slot"], "info.slot", SLOTS),
        layer=r.integer(d.get("layer", 0), "info.layer"), size=r.string(d.get("size", "M"), "info.size"),
        colour=colour, texture=texture)


def _parse_fabric(r: _Reader, d) -> Fabric:
    fields = ("name", "stretch", "shear", "bend", "density", "thickness", "friction")
    r.obj(d, "fabric", fields)
    values = {"name": r.string(d["name"], "fabric.name")}
    for key in fields[1:]:
        # friction 0 is a frictionless fabric; every stiffness, density and thickness must be > 0
        values[key] = r.number(d[key], f"fabric.{key}", positive=key != "friction", non_negative=key == "friction")
    return Fabric(**values)


def _parse_panel(r: _Reader, d, path: str, anchors) -> Panel:
    r.obj(d, path, ("name", "vertices", "placement"), ("edges",))
    name = r.string(d["name"], f"{path}.name")
    raw = d["vertices"]
    if not isinstance(raw, list) or len(raw) < 3:
        raise r.fail(f"{path}.vertices", f"expected at least 3 [x, y] corners (cm), got {raw!r}")
    vertices = np.array([r.vector(v, f"{path}.vertices[{k}]", 2) for k, v in enumerate(raw)], dtype=np.float64)
    n = len(vertices)
    raw_edges = d.get("edges", [{}] * n)
    if not isinstance(raw_edges, list) or len(raw_edges) != n:
        raise r.fail(f"{path}.edges", f"expected one edge per corner ({n}), got {raw_edges!r}")
    edges = []
    for k, e in enumerate(raw_edges):
        r.obj(e, f"{path}.edges[{k}]", (), ("curve",))
        curve = None
        if "curve" in e:
            c = e["curve"]
            if not isinstance(c, list) or len(c) != 2:
                raise r.fail(f"{path}.edges[{k}].curve",
                             f"expected two control points [[x, y], [x, y]] (cm), got {c!r}")
            curve = tuple(r.vector(p, f"{path}.edges[{k}].curve[{j}]", 2) for j, p in enumerate(c))
        edges.append(Edge(curve))
    placement = _parse_placement(r, d["placement"], f"{path}.placement", anchors)
    panel = Panel(name, vertices, tuple(edges), placement)

    for k in range(n):
        length = edge_length(panel, k)
        if length < MIN_EDGE_CM:
            raise r.fail(f"{path}.edges[{k}]", f"edge {k} of panel {name!r} is {length:.3f} cm long (degenerate, "
                                              f"< {MIN_EDGE_CM} cm): merge corners {k} and {(k + 1) % n}")
    crossing = _self_intersection(panel)
    if crossing is not None:
        i, j = crossing
        what = f"edge {i} crosses itself" if i == j else f"edges {i} and {j} cross"
        raise r.fail(f"{path}.vertices", f"the outline of panel {name!r} self-intersects ({what}): "
                                         "move the corners or control points so the outline is a simple loop")
    if panel_area_cm2(panel) <= 0:
        raise r.fail(f"{path}.vertices", f"the outline of panel {name!r} is clockwise; list the corners "
                                         "counter-clockwise as seen from outside the body")
    return panel


def _parse_placement(r: _Reader, d, path: str, anchors) -> Placement:
    r.obj(d, path, ("anchor",), ("offset_cm", "rotation_deg", "wrap_radius_cm", "wrap_taper"))
    anchor = r.choice(d["anchor"], f"{path}.anchor", tuple(anchors))
    wrap = d.get("wrap_radius_cm")
    if wrap is not None:
        wrap = r.number(wrap, f"{path}.wrap_radius_cm", positive=True)
    return Placement(
        anchor=anchor,
        offset_cm=r.vector(d.get("offset_cm", [0, 0, 0]), f"{path}.offset_cm", 3),
        rotation_deg=r.vector(d.get("rotation_deg", [0, 0, 0]), f"{path}.rotation_deg", 3),
        wrap_radius_cm=wrap, wrap_taper=r.number(d.get("wrap_taper", 0.0), f"{path}.wrap_taper"))
