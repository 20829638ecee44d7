"""Import a garment mesh made elsewhere (CLO, Marvelous Designer, GarmentCode) as a catalogue :class:`Garment`.

The steps, each a small function over arrays:

1. **read** the file by its extension (a plain dict of readers, as trimesh's loaders):
   OBJ and glTF/GLB through trimesh (a scene's geometries are concatenated with their
   node transforms), USD (``.usd .usda .usdc .usdz``) by ``fiton_usd.usd.meshes``: every
   ``UsdGeom.Mesh`` prim that is not a guide and not invisible, with its world transform;
   polygons are fan-triangulated.
2. **up axis**: ``up`` if given, else the stage's ``upAxis`` (USD), else Y (glTF says so;
   an OBJ has no convention) unless the bounding box is clearly Z-up (the z extent is the
   largest and more than twice the y extent). Z-up is turned into Y-up by
   ``(x, y, z) → (x, z, -y)`` (−90° about x; Blender's own Y-up export), so −y forward
   becomes +z forward.
3. **units**: ``units`` if given, else the stage's authored ``metersPerUnit``, else the
   candidate (m, cm, mm, in) that makes the garment's largest extent a plausible garment
   (0.2–2 m); several plausible candidates are told apart by which one puts the garment on
   the template body (garments exported from CLO or MD sit around their avatar).
   Ambiguity or implausibility is refused with the measured extent and the candidates.
4. **repair**: coincident vertices are merged, degenerate and duplicate triangles dropped,
   the winding made consistent (:func:`consistent_winding`) and each connected piece
   turned so its normals point away from the body. A garment is an open surface — hems and
   cuffs are boundaries — but an edge shared by more than two triangles (non-manifold) or a
   non-orientable piece is refused, naming the count and where one is.
5. **registration** on the body (default: ``open-body``, shape zero, rest pose): the
   garment's top edge is brought into the height band its slot expects (unmoved if already
   inside) and its x/z centre onto the body's torso centre at the garment's height. Moves
   larger than :data:`MAX_REGISTRATION_OFFSET` are refused (the garment is not on a
   standard body, or its units / up axis are wrong); a garment far too small or large for
   the body's torso is refused with the measured scale.
6. **conversion** to :class:`ClothMesh`: one panel ``imported``, no seams.

**Rest geometry and UVs.** ``ClothMesh.rest_xy`` is both the simulator's rest geometry and
the UVs. An imported mesh has no flat pattern, so each triangle is laid flat isometrically
(corner 0 at the origin, corner 1 on +x, corner 2 above the x axis): rest lengths and
areas equal the imported shape. The file's own texture coordinates, if any, are therefore
*replaced*; the report says so (``report["uv"]``).

The input file is only read, never written.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, ShapeError
from ..names import is_prim_name
from ._types import CATEGORIES, SLOTS, BodySurface, ClothMesh, Fabric, Garment, GarmentInfo
from .body import template_body

log = logging.getLogger(__name__)

__all__ = ["SUPPORTED_EXTENSIONS", "UNITS", "import_garment", "isometric_rest_xy", "clean_mesh",
           "consistent_winding", "orient_outward", "non_manifold_edges", "registration_offset", "z_up_to_y_up"]

#: Unit names accepted by ``units`` → metres per unit.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}

#: Up axes accepted by ``up``.
UP_AXES = ("y", "z")

#: Largest extent of a plausible garment on an adult, metres: a bra or a cap is ~0.2 m,
#: a floor-length dress with A-pose sleeves under 2 m.
GARMENT_EXTENT_RANGE = (0.2, 2.0)

#: Registration moves larger than this (metres) are refused: CLO / MD exports sit on their
#: avatar within a few centimetres of ours; a bigger gap means a wrong placement, unit or up axis.
MAX_REGISTRATION_OFFSET = 0.3

#: Garment depth over the body's depth (torso strip, same height band) outside this range is
#: refused as a scale mismatch: a tight top is ~1.0, a padded coat ~1.8, a wrong unit 2.54× or more.
GARMENT_SCALE_RANGE = (0.5, 2.5)

#: Half width (metres) of the central strip |x| < this that measures torso depth and centre:
#: the A-pose arms start at |x| ≈ 0.17 (upperarm joints of open-body) at chest height.
TORSO_HALF_WIDTH = 0.12

#: Vertices closer than this (metres) are one vertex: CLO/MD write panel seams as coincident
#: copies and OBJ splits vertices at UV seams; 1 µm is far below any garment feature.
MERGE_TOLERANCE = 1e-6

#: Triangles with less area than this (m²) are degenerate (1 µm × 1 µm): their flat rest
#: layout would be undefined.
MIN_TRIANGLE_AREA = 1e-12

#: Height band (fractions of the body height, soles at 0) where a garment's top edge is
#: expected, by slot. From open-body's rest joints (height 1.729 m): spine_03 at 0.669 H
#: (under the bust: a strapless top), thigh joints at 0.526 H (hip-huggers sit 0.06 H below),
#: spine_02 at 0.622 H (a high waist sits 0.06 H above); +0.06 H above the head for a hood.
SLOT_TOP_EDGE_BAND = {
    "top": (0.669, 1.06),
    "outer": (0.669, 1.06),
    "full": (0.669, 1.06),
    "bottom": (0.468, 0.68),
}

#: Most points, face counts or face indices read per mesh: a simulation-ready garment has
#: 10^4-10^6 vertices; a count beyond this is a damaged array size in the file.
MAX_MESH_ELEMENTS = 50_000_000

#: File extensions → reader name (see ``_READERS``).
SUPPORTED_EXTENSIONS = (".obj", ".glb", ".gltf", ".usd", ".usda", ".usdc", ".usdz")


@dataclass
class _RawMesh:
    """What a reader found, in file units and the file's own axes."""

    points: np.ndarray  # (V, 3) float64, file units
    triangles: np.ndarray  # (F, 3) int64
    metres_per_unit: float | None = None  # authored by the file (USD metersPerUnit), else None
    up_axis: str | None = None  # authored by the file (USD upAxis, glTF: always y), else None
    parts: list[str] = field(default_factory=list)  # meshes read: prim paths or geometry names
    polygons_triangulated: int = 0
    has_uv: bool = False


# ---------------------------------------------------------------- public API


def import_garment(path, *, garment_id: str, category: str, slot: str, layer: int = 0,
                   units: str | float | None = None, up: str | None = None, name: str | None = None,
                   size: str = "M", colour=None, fabric: Fabric | None = None,
                   body: BodySurface | None = None) -> tuple[Garment, dict]:
    """Read a garment mesh file, repair it, register it on the template body, return a :class:`Garment`.

    Args:
        path: ``.obj``, ``.glb``/``.gltf`` or ``.usd``/``.usda``/``.usdc``/``.usdz`` file; only read.
        garment_id: asset id, a valid USD identifier (``tshirt``).
        category: one of :data:`~fiton_usd.garments.CATEGORIES`.
        slot: one of :data:`~fiton_usd.garments.SLOTS`.
        layer: stacking order, 0 next to the skin.
        units: ``"m"``, ``"cm"``, ``"mm"``, ``"in"`` or metres per file unit (a positive number,
            or a string of one); ``None`` uses the file's ``metersPerUnit`` or detects.
        up: ``"y"`` or ``"z"``, the file's up axis; ``None`` uses the file's ``upAxis`` or detects.
        name: display name (default: ``garment_id``).
        size: size label.
        colour: linear RGB in [0, 1] (default: :class:`GarmentInfo`'s grey).
        fabric: default :class:`Fabric` ().
        body: the body to register on; default :func:`template_body` (open-body, shape zero,
            rest pose). Its frame: metres, Y up, +Z forward, soles at y = 0.

    Returns:
        ``(garment, report)``. ``garment.mesh.points`` are ``(V, 3) float64`` metres on the body,
        ``rest_xy`` the isometric per-triangle layout (see the module docstring). ``report`` is
        JSON-ready: ``file``, ``format``, ``parts``, ``units`` / ``metres_per_unit`` /
        ``units_source``, ``up_axis`` / ``up_source``, ``extent_m``, ``scale_ratio``,
        ``registration_offset_m``, ``merged_vertices``, ``dropped_degenerate_triangles``,
        ``dropped_duplicate_triangles``, ``dropped_unreferenced_vertices``,
        ``polygons_triangulated``, ``flipped_triangles``, ``vertices``, ``triangles``,
        ``boundary_edges``, ``uv``.

    Raises:
        InputError: unsupported extension, unreadable or empty file, no mesh, bad ``units`` /
            ``up`` / metadata, ambiguous or implausible units, garment far from the body or
            of the wrong scale, non-manifold or non-orientable surface.
    """
    path = Path(path)
    info = _garment_info(garment_id=garment_id, category=category, slot=slot, layer=layer, name=name,
                         size=size, colour=colour)
    given_mpu = _parse_units(units)
    given_up = _parse_up(up)
    ext = path.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise InputError(f"{str(path)!r}: unsupported garment file type {ext or '(none)'!r}; "
                         f"supported: {', '.join(SUPPORTED_EXTENSIONS)}")
    if not path.is_file():
        raise InputError(f"{str(path)!r}: no such file; give the path of an exported garment mesh")
    if path.stat().st_size == 0:
        raise InputError(f"{str(path)!r}: the file is empty (0 bytes); export the garment again")
    if body is None:
        body = template_body()
    if ext not in _READERS:
        raise InputError(f"{str(path)!r}: reading {ext} garments needs OpenUSD: import fiton_usd.usd first "
                         "(the fiton command does)")
    raw = _READERS[ext](path)
    _check_raw(path, raw)
    if len(raw.triangles) == 0:
        raise InputError(f"{str(path)!r}: no mesh (no triangles or polygons) in the file; "
                         "export the garment as a polygon mesh")
    report: dict = {"file": str(path), "format": ext.lstrip("."), "parts": raw.parts,
                    "polygons_triangulated": raw.polygons_triangulated}

    # 1. up axis, then turn Z-up into Y-up
    up_axis, up_source = _choose_up(raw, given_up)
    points = raw.points.astype(np.float64)
    if up_axis == "z":
        points = z_up_to_y_up(points)
    report.update(up_axis=up_axis, up_source=up_source)

    # 2. units → metres
    mpu, unit_label, units_source = _choose_units(path, points, raw.metres_per_unit, given_mpu, body)
    points = points * mpu
    report.update(units=unit_label, metres_per_unit=mpu, units_source=units_source)

    # 3. repair: merge, drop degenerate / duplicate triangles, refuse non-manifold edges
    points, triangles, repairs = clean_mesh(points, raw.triangles)
    report.update(repairs)
    if len(triangles) == 0:
        raise InputError(f"{str(path)!r}: every triangle is degenerate (zero area) after merging "
                         f"vertices closer than {MERGE_TOLERANCE} m; check the export's units")
    _refuse_non_manifold(path, points, triangles, mpu, up_axis)

    # 4. registration on the body (translation only), scale check
    offset, scale_ratio = registration_offset(points, body, slot=slot)
    report["extent_m"] = [round(float(e), 4) for e in np.ptp(points, axis=0)]
    report["scale_ratio"] = round(scale_ratio, 3)
    lo, hi = GARMENT_SCALE_RANGE
    if not lo <= scale_ratio <= hi:
        raise InputError(f"{str(path)!r}: garment is {scale_ratio:.2f}× the body's depth at its height "
                         f"(expected {lo}–{hi}×) with {unit_label} ({mpu:g} m per unit); "
                         f"pass the right --units (one of {', '.join(UNITS)}) or --up, or rescale the garment")
    if np.linalg.norm(offset) > MAX_REGISTRATION_OFFSET:
        dx, dy, dz = offset
        raise InputError(f"{str(path)!r}: garment far from the body: offset ({dx:+.3f}, {dy:+.3f}, {dz:+.3f}) m "
                         f"(limit {MAX_REGISTRATION_OFFSET} m) with units {unit_label} and up axis {up_axis}; "
                         "place it on a standard body or pass --units/--up")
    points = points + offset
    report["registration_offset_m"] = [round(float(o), 4) + 0.0 for o in offset]  # + 0.0: no "-0.0"

    # 5. consistent winding, normals away from the body
    triangles, flipped = orient_outward(points, triangles, body.points)
    report["flipped_triangles"] = flipped
    bad = _inconsistent_edges(triangles)
    if len(bad):
        p = points[bad[0]].mean(axis=0)
        raise InputError(f"{str(path)!r}: surface is not orientable: {len(bad)} edges join triangles of "
                         f"opposite winding after repair, e.g. at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m "
                         "on the body; fix the mesh (a Möbius-like fold or a flipped panel) and export again")

    # 6. the shared types
    rest_xy = isometric_rest_xy(points, triangles)
    report.update(vertices=len(points), triangles=len(triangles), boundary_edges=_boundary_edge_count(triangles),
                  uv="replaced by the isometric per-triangle rest layout" if raw.has_uv else "none in the file")
    mesh = ClothMesh(points=points, triangles=triangles, rest_xy=rest_xy,
                     face_panel=np.zeros(len(triangles), dtype=np.int64), panel_names=("imported",),
                     seams=np.zeros((0, 2), dtype=np.int64))
    garment = Garment(info=info, fabric=fabric or Fabric(), mesh=mesh, template=body.model, pattern=None)
    log.info("imported %s: %d vertices, %d triangles, %s, up %s, offset %s m", path, len(points), len(triangles),
             unit_label, up_axis, report["registration_offset_m"])
    return garment, report


def z_up_to_y_up(points: np.ndarray) -> np.ndarray:
    """``(V, 3)`` Z-up points → Y-up: ``(x, y, z) → (x, z, -y)`` (−90° about x, −y forward → +z forward)."""
    points = np.asarray(points, dtype=np.float64)
    return np.stack([points[:, 0], points[:, 2], -points[:, 1]], axis=1)


def isometric_rest_xy(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Each triangle laid flat with its own edge lengths: corner 0 at the origin, corner 1 on +x.

    Args:
        points: ``(V, 3) float64`` metres.
        triangles: ``(F, 3) int64``, no degenerate triangles.

    Returns:
        ``(F, 3, 2) float64`` metres; corner 2 has y > 0, so the layout is counter-clockwise
        as the triangle is seen from the side its normal points to.
    """
    tri = np.asarray(points, dtype=np.float64)[np.asarray(triangles)]
    e01 = tri[:, 1] - tri[:, 0]
    e02 = tri[:, 2] - tri[:, 0]
    l01 = np.linalg.norm(e01, axis=1)
    x_axis = e01 / l01[:, None]
    out = np.zeros((len(tri), 3, 2))
    out[:, 1, 0] = l01
    out[:, 2, 0] = np.einsum("fi,fi->f", e02, x_axis)
    out[:, 2, 1] = np.linalg.norm(np.cross(x_axis, e02), axis=1)
    return out


def clean_mesh(points: np.ndarray, triangles: np.ndarray, *, tolerance: float = MERGE_TOLERANCE
               ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Merge coincident vertices, drop degenerate and duplicate triangles and unused vertices.

    Args:
        points: ``(V, 3) float64`` metres.
        triangles: ``(F, 3)`` vertex ids.
        tolerance: vertices closer than this (metres) are merged (the first one's position is kept).

    Returns:
        ``(points (V', 3) float64, triangles (F', 3) int64, counts)``; ``counts`` has
        ``merged_vertices``, ``dropped_degenerate_triangles``, ``dropped_duplicate_triangles``,
        ``dropped_unreferenced_vertices``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    if points.ndim != 2 or points.shape[1] != 3 or triangles.ndim != 2 or triangles.shape[1] != 3:
        raise ShapeError(f"points must be (V, 3) and triangles (F, 3), got {points.shape} and {triangles.shape}")
    n = len(points)
    # groups of vertices within tolerance (transitively), each represented by its first vertex
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, group = connected_components(graph, directed=False)
    _, first = np.unique(group, return_index=True)  # first vertex of each group, group order
    representative = first[group]
    tris = representative[triangles]
    # degenerate: a repeated corner or (almost) no area
    tri_p = points[tris]
    area = 0.5 * np.linalg.norm(np.cross(tri_p[:, 1] - tri_p[:, 0], tri_p[:, 2] - tri_p[:, 0]), axis=1)
    repeated = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
    degenerate = repeated | (area < MIN_TRIANGLE_AREA)
    tris = tris[~degenerate]
    # duplicates: the same three vertices in any order or winding; the first is kept
    _, keep = np.unique(np.sort(tris, axis=1), axis=0, return_index=True)
    duplicates = len(tris) - len(keep)
    tris = tris[np.sort(keep)]
    # renumber the vertices still used
    used = np.unique(tris)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    counts = {"merged_vertices": int(n - len(first)), "dropped_degenerate_triangles": int(degenerate.sum()),
              "dropped_duplicate_triangles": int(duplicates),
              "dropped_unreferenced_vertices": int(len(first) - len(used))}
    log.debug("clean_mesh: %s", counts)
    return points[used], remap[tris], counts


def non_manifold_edges(triangles: np.ndarray) -> np.ndarray:
    """``(E, 2) int64`` vertex pairs of the edges shared by more than two triangles."""
    edges, counts = _edge_counts(triangles)
    return edges[counts > 2]


def consistent_winding(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip triangles so neighbours traverse their shared edge in opposite directions.

    A breadth-first walk over each connected piece (triangles joined by an edge) from its
    first triangle: a neighbour is flipped when it traverses the shared edge the same way as
    the triangle it was reached from (trimesh's ``fix_winding`` does the same but needs
    networkx). A non-orientable piece keeps some inconsistent edges (see the caller).

    Args:
        triangles: ``(F, 3) int64``, manifold (no edge of more than two triangles).

    Returns:
        ``(triangles (F, 3) int64, piece (F,) int64)``: the piece label of each triangle.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    triangles = np.asarray(triangles, dtype=np.int64)
    n = len(triangles)
    # the two triangles of each interior edge, and whether they traverse it the same way
    directed = triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    face = np.repeat(np.arange(n), 3)
    key = np.sort(directed, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, directed, face = key[order], directed[order], face[order]
    pair = np.flatnonzero(np.all(key[1:] == key[:-1], axis=1))  # rows pair and pair + 1 share an edge
    same = np.all(directed[pair] == directed[pair + 1], axis=1)
    f, g = np.minimum(face[pair], face[pair + 1]), np.maximum(face[pair], face[pair + 1])
    _, once = np.unique(f * n + g, return_index=True)  # two triangles sharing two edges: one link
    f, g, same = f[once], g[once], same[once]
    graph = coo_matrix((np.where(same, 2, 1), (f, g)), shape=(n, n)).tocsr()
    graph = (graph + graph.T).tocsr()  # 1: consistent neighbours, 2: one of them must flip
    pieces, piece = connected_components(graph, directed=False)
    flip = np.zeros(n, dtype=bool)
    for label in range(pieces):
        root = int(np.flatnonzero(piece == label)[0])
        visit, parent = breadth_first_order(graph, root, directed=False, return_predecessors=True)
        child = visit[1:]
        if len(child) == 0:  # a piece of one triangle: nothing to agree with
            continue
        must_flip = np.asarray(graph[parent[child], child]).ravel() == 2
        # in walk order, so each parent is settled before its children
        for c, p, m in zip(child, parent[child], must_flip, strict=True):
            flip[c] = flip[p] ^ m
    out = triangles.copy()
    out[flip] = out[flip][:, ::-1]
    return out, piece.astype(np.int64)


def orient_outward(points: np.ndarray, triangles: np.ndarray, body_points: np.ndarray
                   ) -> tuple[np.ndarray, int]:
    """Consistent winding per connected piece, each piece turned so its normals point away from the body.

    :func:`consistent_winding` makes neighbouring triangles agree; a piece is then flipped
    when its area-weighted normals point, on the whole, towards the nearest body vertices.

    Args:
        points: ``(V, 3) float64`` metres, registered on the body.
        triangles: ``(F, 3) int64``, manifold.
        body_points: ``(B, 3) float64`` metres.

    Returns:
        ``(triangles (F, 3) int64, number of triangles whose winding changed)``.
    """
    from scipy.spatial import cKDTree

    triangles = np.asarray(triangles, dtype=np.int64)
    out, piece = consistent_winding(triangles)
    # each connected piece: vote of area × cos(normal, direction away from the nearest body vertex)
    tri = points[out]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # |cross| = 2 × area
    centroid = tri.mean(axis=1)
    _, nearest = cKDTree(body_points).query(centroid)
    away = centroid - body_points[nearest]
    away /= np.maximum(np.linalg.norm(away, axis=1, keepdims=True), 1e-12)
    vote = np.einsum("fi,fi->f", cross, away)
    piece_vote = np.bincount(piece, weights=vote)
    flip = piece_vote[piece] < 0
    out[flip] = out[flip][:, ::-1]
    changed = int(np.any(out != triangles, axis=1).sum())
    return out, changed


def registration_offset(points: np.ndarray, body: BodySurface, *, slot: str) -> tuple[np.ndarray, float]:
    """The translation that puts a garment on the body, and the garment's scale relative to the body.

    Vertical: the garment's top edge (highest point) is moved into the slot's band
    (:data:`SLOT_TOP_EDGE_BAND`, fractions of the body height), not moved if already inside.
    Horizontal: the garment's x centre (bounding box) and z centre (bounding box of its
    central strip ``|x - cx| < TORSO_HALF_WIDTH``, which leaves the sleeves out) go onto the
    same centres of the body's central strip over the garment's height range.

    Args:
        points: ``(V, 3) float64`` metres, Y up.
        body: the body, soles at y = 0.
        slot: one of :data:`SLOTS`.

    Returns:
        ``(offset (3,) float64 metres, scale_ratio)``: ``scale_ratio`` is the garment's depth
        (z extent of its central strip) over the body's (same strip, same heights).
    """
    body_points = np.asarray(body.points, dtype=np.float64)
    floor = body_points[:, 1].min()
    height = np.ptp(body_points[:, 1])
    low, high = SLOT_TOP_EDGE_BAND[slot]
    top = points[:, 1].max()
    dy = float(np.clip(top, floor + low * height, floor + high * height) - top)
    y0, y1 = points[:, 1].min() + dy, top + dy
    # the body's central strip over the garment's (shifted) heights, or the whole strip if none there
    strip = np.abs(body_points[:, 0] - np.median(body_points[:, 0])) < TORSO_HALF_WIDTH
    band = strip & (body_points[:, 1] >= y0) & (body_points[:, 1] <= y1)
    if not band.any():
        band = strip
    bx, bz = body_points[band][:, 0], body_points[band][:, 2]
    gx = 0.5 * (points[:, 0].min() + points[:, 0].max())
    central = points[np.abs(points[:, 0] - gx) < TORSO_HALF_WIDTH]
    if len(central) == 0:
        central = points
    gz = 0.5 * (central[:, 2].min() + central[:, 2].max())
    offset = np.array([0.5 * (bx.min() + bx.max()) - gx, dy, 0.5 * (bz.min() + bz.max()) - gz])
    scale_ratio = float(np.ptp(central[:, 2]) / max(np.ptp(bz), 1e-9))
    return offset, scale_ratio


# ---------------------------------------------------------------- checks of the arguments


def _garment_info(*, garment_id, category, slot, layer, name, size, colour) -> GarmentInfo:
    if not isinstance(garment_id, str) or not is_prim_name(garment_id):
        raise InputError(f"garment id {garment_id!r} is not a valid USD identifier; "
                         "use letters, digits and underscores, not starting with a digit (e.g. 'tshirt')")
    if category not in CATEGORIES:
        raise InputError(f"unknown garment category {category!r}; choose one of: {', '.join(CATEGORIES)}")
    if slot not in SLOTS:
        raise InputError(f"unknown garment slot {slot!r}; choose one of: {', '.join(SLOTS)}")
    if isinstance(layer, bool) or not isinstance(layer, (int, np.integer)) or layer < 0:
        raise InputError(f"garment layer {layer!r} must be an integer >= 0 (0 next to the skin)")
    extra = {}
    if colour is not None:
        try:
            rgb = tuple(float(c) for c in colour)
        except (TypeError, ValueError) as exc:
            raise InputError(f"colour {colour!r} must be three numbers in [0, 1] (linear RGB)") from exc
        if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
            raise InputError(f"colour {colour!r} must be three numbers in [0, 1] (linear RGB)")
        extra["colour"] = rgb
    return GarmentInfo(id=garment_id, name=name or garment_id, category=category, slot=slot, layer=int(layer),
                       size=str(size), **extra)


def _parse_units(units) -> float | None:
    """``None``, a unit name of :data:`UNITS`, or a positive number (or its string) → metres per unit."""
    if units is None:
        return None
    if isinstance(units, str):
        key = units.strip().lower()
        if key in UNITS:
            return UNITS[key]
        try:
            value = float(key)
        except ValueError:
            raise InputError(f"unknown units {units!r}; use one of {', '.join(UNITS)} "
                             "or a number of metres per file unit (0.01 for cm)") from None
    elif isinstance(units, (int, float, np.floating, np.integer)) and not isinstance(units, bool):
        value = float(units)
    else:
        raise InputError(f"units {units!r} must be one of {', '.join(UNITS)} or a number of metres per unit")
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"units {units!r}: metres per unit must be a positive number (0.01 for cm)")
    return value


def _parse_up(up) -> str | None:
    if up is None:
        return None
    key = str(up).strip().lower().lstrip("+")
    if key not in UP_AXES:
        raise InputError(f"unknown up axis {up!r}; use one of {', '.join(UP_AXES)}")
    return key


def _unit_label(mpu: float) -> str:
    for label, value in UNITS.items():
        if math.isclose(mpu, value, rel_tol=1e-9):
            return label
    return f"{mpu:g} m"


def _choose_up(raw: _RawMesh, given: str | None) -> tuple[str, str]:
    """``(axis, source)``: given, the file's, or detected from the bounding box (conservative: Y unless clear)."""
    if given is not None:
        return given, "given"
    if raw.up_axis is not None:
        return raw.up_axis, "file"
    ext_x, ext_y, ext_z = np.ptp(raw.points, axis=0)
    if ext_z >= ext_x and ext_z > 2.0 * ext_y:
        return "z", "detected"
    return "y", "default"


def _choose_units(path: Path, points: np.ndarray, file_mpu: float | None, given: float | None,
                  body: BodySurface) -> tuple[float, str, str]:
    """``(metres per unit, label, source)``; ``points`` are Y-up, in file units."""
    if given is not None:
        if file_mpu is not None and not math.isclose(given, file_mpu, rel_tol=1e-6):
            log.warning("%s: file says %g m per unit; using the given %g", path, file_mpu, given)
        return given, _unit_label(given), "given"
    if file_mpu is not None:
        return file_mpu, _unit_label(file_mpu), "file"
    extent = float(np.ptp(points, axis=0).max())
    lo, hi = GARMENT_EXTENT_RANGE
    plausible = [u for u, mpu in UNITS.items() if lo <= extent * mpu <= hi]
    if len(plausible) == 1:
        return UNITS[plausible[0]], plausible[0], "detected"
    measured = ", ".join(f"{u}: {extent * mpu:.3g} m" for u, mpu in UNITS.items())
    if not plausible:
        raise InputError(f"{str(path)!r}: cannot tell the units: the largest extent is {extent:.4g} file units, "
                         f"which is no plausible garment ({lo}–{hi} m) in any of {measured}; pass --units")
    # several plausible sizes: keep those that put the garment's centre on the body
    body_lo = body.points.min(axis=0) - MAX_REGISTRATION_OFFSET
    body_hi = body.points.max(axis=0) + MAX_REGISTRATION_OFFSET
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    on_body = [u for u in plausible if np.all((centre * UNITS[u] >= body_lo) & (centre * UNITS[u] <= body_hi))]
    if len(on_body) == 1:
        return UNITS[on_body[0]], on_body[0], "detected"
    candidates = ", ".join(f"{u} ({extent * UNITS[u]:.3g} m)" for u in (on_body or plausible))
    raise InputError(f"{str(path)!r}: ambiguous units: the largest extent is {extent:.4g} file units, a plausible "
                     f"garment as {candidates}; pass --units (one of {', '.join(UNITS)})")


def _refuse_non_manifold(path: Path, points: np.ndarray, triangles: np.ndarray, mpu: float, up_axis: str) -> None:
    bad = non_manifold_edges(triangles)
    if len(bad) == 0:
        return
    mid = points[bad[0]].mean(axis=0) / mpu
    if up_axis == "z":  # back to the file's own axes: (x, y, z)_Y-up = (x, z, -y)_Z-up
        mid = np.array([mid[0], -mid[2], mid[1]])
    raise InputError(f"{str(path)!r}: {len(bad)} non-manifold edge(s) (shared by more than two triangles) remain "
                     f"after merging vertices and dropping duplicate triangles, e.g. the edge at "
                     f"({mid[0]:.4g}, {mid[1]:.4g}, {mid[2]:.4g}) in file units; a garment must be a surface where "
                     "each edge joins at most two triangles: remove the extra (internal or fin) faces and export again")


# ---------------------------------------------------------------- edges


def _edge_counts(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    edges = np.sort(np.asarray(triangles)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return np.unique(edges, axis=0, return_counts=True)


def _boundary_edge_count(triangles: np.ndarray) -> int:
    _, counts = _edge_counts(triangles)
    return int((counts == 1).sum())


def _inconsistent_edges(triangles: np.ndarray) -> np.ndarray:
    """``(E, 2)`` interior edges that both their triangles traverse in the same direction."""
    directed = np.asarray(triangles)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    unique, counts = np.unique(directed, axis=0, return_counts=True)
    return unique[counts > 1]


# ---------------------------------------------------------------- readers


def _fan(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons given as ``counts (P,)`` and flat ``indices``; polygons of < 3 are skipped."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    tris = []
    for k in range(3, int(counts.max(initial=0)) + 1):
        sel = starts[counts == k]
        if len(sel) == 0:
            continue
        for j in range(1, k - 1):
            tris.append(np.stack([indices[sel], indices[sel + j], indices[sel + j + 1]], axis=1))
    return np.concatenate(tris).astype(np.int64) if tris else np.zeros((0, 3), dtype=np.int64)


def _obj_polygon_count(path: Path) -> int:
    """Faces of more than three corners in an OBJ (trimesh triangulates them silently)."""
    n = 0
    with open(path, "rb") as f:
        for line in f:
            if line.startswith(b"f ") and len(line.split()) > 4:
                n += 1
    return n


def _read_trimesh(path: Path) -> _RawMesh:
    """OBJ / glTF / GLB through trimesh; scene geometries are concatenated with their node transforms."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types for malformed files
        raise InputError(f"{str(path)!r}: unreadable {path.suffix} file ({type(exc).__name__}: {exc}); "
                         "re-export it from the garment tool") from exc
    pieces, parts, has_uv = [], [], False
    if isinstance(loaded, trimesh.Scene):
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
                vertices = np.asarray(geom.vertices, dtype=np.float64)
                if vertices.ndim != 2 or vertices.shape[1] != 3:
                    raise InputError(f"{str(path)!r}: geometry {geom_name!r} has vertices of shape {vertices.shape}, "
                                     "not 3-D points; export the garment again")
                pieces.append((vertices @ transform[:3, :3].T + transform[:3, 3],
                               np.asarray(geom.faces, dtype=np.int64)))
                parts.append(str(node))
                has_uv |= getattr(geom.visual, "uv", None) is not None
    elif isinstance(loaded, trimesh.Trimesh) and len(loaded.faces):
        pieces.append((np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces, dtype=np.int64)))
        parts.append(path.name)
        has_uv = getattr(loaded.visual, "uv", None) is not None
    if not pieces:
        raise InputError(f"{str(path)!r}: no mesh in the file (nothing with triangles or polygons was read); "
                         "export the garment as a polygon mesh in OBJ, GLB or USD")
    points, triangles = _concatenate(pieces)
    ext = path.suffix.lower()
    return _RawMesh(points=points, triangles=triangles, up_axis="y" if ext in (".glb", ".gltf") else None,
                    parts=parts, has_uv=has_uv,
                    polygons_triangulated=_obj_polygon_count(path) if ext == ".obj" else 0)


def _check_raw(path: Path, raw: _RawMesh) -> None:
    """Refuse what a reader returned from a damaged file: 2-D or non-finite points, bad triangle indices."""
    points, triangles = raw.points, raw.triangles
    if points.ndim != 2 or points.shape[1] != 3 or triangles.ndim != 2 or triangles.shape[1] != 3:
        raise InputError(f"{str(path)!r}: the mesh has points of shape {points.shape} and faces of shape "
                         f"{triangles.shape}; expected 3-D points (x y z) and polygons: export the garment again")
    if not np.isfinite(points).all():
        raise InputError(f"{str(path)!r}: {int((~np.isfinite(points)).any(axis=1).sum())} vertices have NaN or "
                         "infinite coordinates; fix or export the garment again")
    if triangles.size and (triangles.min() < 0 or triangles.max() >= len(points)):
        raise InputError(f"{str(path)!r}: faces index vertices outside 0..{len(points) - 1}; "
                         "the file is damaged: export the garment again")


def _concatenate(pieces) -> tuple[np.ndarray, np.ndarray]:
    points, triangles, base = [], [], 0
    for p, t in pieces:
        points.append(p)
        triangles.append(t + base)
        base += len(p)
    return np.concatenate(points), np.concatenate(triangles)


#: Extension → reader, as trimesh dispatches its loaders. USD's reader lives with the other USD
#: code (``fiton_usd.usd.meshes``), which adds it with :func:`register_reader` when imported.
_READERS: dict = {".obj": _read_trimesh, ".glb": _read_trimesh, ".gltf": _read_trimesh}

#: Extensions USD reads.
USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")


def register_reader(extensions, reader) -> None:
    """Read files of ``extensions`` with ``reader(path) -> (pieces, info)``.

    ``pieces`` is a list of ``(points (V, 3) float64, counts (P,) int64, indices (N,) int64,
    name)`` in file units, world transforms applied; ``info`` may hold ``metres_per_unit``,
    ``up_axis`` and ``has_uv``. Polygons are fan-triangulated here.
    """
    for ext in extensions:
        _READERS[ext] = functools.partial(_read_polygons, reader=reader)


def _read_polygons(path: Path, *, reader) -> _RawMesh:
    """A :class:`_RawMesh` from a registered polygon reader's pieces."""
    pieces, info = reader(path)
    triangulated, parts, polygons = [], [], 0
    for points, counts, indices, name in pieces:
        if max(len(points), len(counts), len(indices)) > MAX_MESH_ELEMENTS:  # a damaged array size
            raise InputError(f"{str(path)!r}: mesh <{name}> declares more than {MAX_MESH_ELEMENTS} points or face "
                             "entries; the file is damaged: export it again")
        if counts.sum() != len(indices) or counts.min() < 0 or indices.min() < 0 or indices.max() >= len(points):
            raise InputError(f"{str(path)!r}: mesh <{name}> has faceVertexCounts summing to {counts.sum()} "
                             f"for {len(indices)} faceVertexIndices into {len(points)} points; fix the export")
        tris = _fan(counts, indices)
        triangulated.append((points, tris[:, ::-1] if info.get("left_handed", {}).get(name) else tris))
        parts.append(name)
        polygons += int((counts > 3).sum())
    if not triangulated:
        raise InputError(f"{str(path)!r}: no mesh in the stage (no visible UsdGeom.Mesh prim with faces); "
                         "export the garment as a polygon mesh")
    points, triangles = _concatenate(triangulated)
    return _RawMesh(points=points, triangles=triangles, metres_per_unit=info.get("metres_per_unit"),
                    up_axis=info.get("up_axis"), parts=parts, polygons_triangulated=polygons,
                    has_uv=bool(info.get("has_uv")))
