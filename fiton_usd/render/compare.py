"""Side-by-side comparison with a PIFu-style reconstruction, as the paper makes it.

The other mesh (OBJ/PLY, vertex colours kept) is in PIFu's frame: x, y in
[−1, 1] span the 512-pixel square input (y up) and z has x's scale, +z towards
the camera. It is placed in the avatar's world through the photo's frame: its
pixels are those of the photo, and its depth is laid about the avatar's
pelvis depth with the scale a pixel has there. Both are rendered by the same
camera, lights and turntable; each gets figures: silhouette IoU against the
photo's mask, connected components, holes, non-manifold edges.

In the photo's own camera each is also compared with the photo by region
(:func:`photo_regions`: hair, face, top, bottom, each within the person mask):
:func:`region_delta_e` is the CIEDE2000 difference between the region's median
CIELAB colour in the photo and in the render, over the region's pixels the
render's figure covers.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["load_other_mesh", "pifu_to_world", "mesh_figures", "photo_regions", "region_delta_e", "resample_mask",
           "MESH_FILE_TYPES", "REGIONS", "MIN_REGION_PX"]

#: File types :func:`load_other_mesh` reads (trimesh's mesh loaders without extras); PIFu writes OBJ or PLY.
MESH_FILE_TYPES = ("obj", "ply", "stl", "off", "glb", "gltf")
#: The photo's regions :func:`photo_regions` cuts, in the order figures list them.
REGIONS = ("hair", "face", "top", "bottom")
#: A region (or the part of it a render covers) with fewer pixels than this gets no colour figure: at the
#: comparison's 512-pixel side a 4x4-pixel patch is a few shading samples, not a colour.
MIN_REGION_PX = 16
#: BODY_25 keypoints of the regions: shoulders (right, left), hips (right, left), knees and ankles.
_SHOULDERS, _HIPS, _KNEES, _ANKLES = (2, 5), (9, 12), (10, 13), (11, 14)
#: A keypoint at least this confident places a region's corner (OpenPose's own display threshold).
_KEYPOINT_MIN_CONFIDENCE = 0.3


def load_other_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Vertices ``(V, 3)``, triangles ``(F, 3)`` and vertex colours ``(V, 3)`` sRGB (or None) of a mesh file.

    The mesh reads the same whatever the file type: vertices are welded by
    position (:func:`~fiton_usd.geometry.weld_by_position`, within
    ``WELD_TOLERANCE``), undoing the OBJ reader's split at UV seams; a welded
    vertex's colour is the mean of its copies' colours (texture coordinates are
    not read: the mesh is drawn with its vertex colours). Triangles whose
    corners merged are dropped.

    Raises:
        InputError: the file is missing, not of a type in :data:`MESH_FILE_TYPES`, unreadable
            or has no faces.
    """
    import trimesh

    from ..geometry import weld_by_position

    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh {str(path)!r} does not exist")
    file_type = path.suffix.lower().lstrip(".")
    if file_type not in MESH_FILE_TYPES:
        types = ", ".join(t.upper() for t in MESH_FILE_TYPES[:-1]) + f" or {MESH_FILE_TYPES[-1].upper()}"
        raise InputError(f"mesh {str(path)!r}: {'.' + file_type if file_type else 'a file without an ending'} "
                         f"is not a mesh type fiton reads; give an {types} file (PIFu writes OBJ or PLY)")
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh raises many kinds for a bad file
        raise InputError(f"cannot read mesh {str(path)!r}: {exc}") from exc
    if not len(mesh.vertices) or not len(mesh.faces):
        raise InputError(f"mesh {str(path)!r} has no faces")
    colors = None
    vc = getattr(mesh.visual, "vertex_colors", None)
    if getattr(mesh.visual, "kind", None) == "vertex" and vc is not None and len(vc) == len(mesh.vertices):
        colors = np.asarray(vc, dtype=np.float64)[:, :3] / 255.0
    vertices, faces, index_of = weld_by_position(np.asarray(mesh.vertices, np.float64),
                                                 np.asarray(mesh.faces, np.int64))
    if colors is not None:
        sums = np.zeros((len(vertices), 3))
        np.add.at(sums, index_of, colors)
        colors = sums / np.bincount(index_of, minlength=len(vertices))[:, None]
    collapsed = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    if collapsed.any():
        log.info("%s: %d triangles collapsed when welding; dropped", path, int(collapsed.sum()))
        faces = faces[~collapsed]
        if not len(faces):
            raise InputError(f"mesh {str(path)!r} has no faces once its vertices are welded")
    log.info("%s: %d vertices welded to %d", path, len(mesh.vertices), len(vertices))
    return vertices, faces, colors


def pifu_to_world(vertices: np.ndarray, camera: dict, depth: float) -> np.ndarray:
    """PIFu-frame vertices → the avatar's world, through the photo's camera (see the module docstring)."""
    k, r, t = (np.asarray(camera[key], dtype=np.float64) for key in ("K", "R", "t"))
    w, h = camera["width"], camera["height"]
    f, cx, cy = k[0, 0], k[0, 2], k[1, 2]
    u = (vertices[:, 0] + 1) / 2 * w
    v = (1 - vertices[:, 1]) / 2 * h
    metres_per_unit = depth * (w / 2) / f
    z = depth - vertices[:, 2] * metres_per_unit
    cam = np.stack([(u - cx) * z / f, (v - cy) * z / f, z], axis=1)
    return (cam - t) @ r  # R is a rotation: inverse is its transpose


def mesh_figures(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Connected components, holes (boundary loops) and non-manifold edges of a triangle mesh."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from ..models._topology import boundary_loops

    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    n = len(vertices)
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    components, labels = connected_components(graph, directed=False)
    used = np.unique(faces)
    try:
        holes = len(boundary_loops(faces))
    except InputError:  # non-manifold boundaries: count boundary edges instead
        holes = int((counts == 1).sum())
    return {"components": int(len(np.unique(labels[used]))), "holes": int(holes),
            "non_manifold_edges": int((counts > 2).sum()), "vertices": int(n), "faces": int(len(faces))}


def resample_mask(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``mask (H, W) bool`` at ``shape`` ``(h, w)``, each pixel taken from the source pixel under its centre."""
    mask = np.asarray(mask, dtype=bool)
    h, w = shape
    rows = np.minimum(((np.arange(h) + 0.5) * mask.shape[0] / h).astype(np.int64), mask.shape[0] - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * mask.shape[1] / w).astype(np.int64), mask.shape[1] - 1)
    return mask[rows][:, cols]


def _hull(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``(H, W) bool``: the pixel centres inside the convex hull of ``points (N, 2)`` (x, y pixels)."""
    from scipy.spatial import Delaunay, QhullError

    inside = np.zeros(shape, dtype=bool)
    if len(points) < 3:
        return inside
    lo = np.maximum(np.floor(points.min(0)).astype(int), 0)
    hi = np.minimum(np.ceil(points.max(0)).astype(int) + 1, (shape[1], shape[0]))
    if np.any(hi <= lo):
        return inside
    try:
        hull = Delaunay(points)
    except QhullError:  # the points are on one line: no area
        return inside
    ys, xs = np.mgrid[lo[1]:hi[1], lo[0]:hi[0]]
    found = hull.find_simplex(np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], axis=1)) >= 0
    inside[lo[1]:hi[1], lo[0]:hi[0]] = found.reshape(xs.shape)
    return inside


def photo_regions(person_mask: np.ndarray, keypoints: np.ndarray | None, face: np.ndarray | None,
                  hair: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The photo's regions :data:`REGIONS`, each ``(H, W) bool`` within ``person_mask``; none overlap.

    - ``hair``: the hair reader's segment (``fiton_usd.hair.photo.read_hair``), when it found hair;
    - ``face``: the convex hull of the face-mesh landmarks, less the hair;
    - ``top``: the torso, the quadrilateral between the shoulder and hip keypoints, less face and hair;
    - ``bottom``: the hull of the hip, knee and ankle keypoints, less the others (hips to ankles).

    A region whose landmarks or keypoints were not found (confidence under 0.3) is empty.

    Args:
        person_mask: ``(H, W) bool`` the person in the photo.
        keypoints: ``(25, 3)`` BODY_25 ``x, y`` (photo pixels), confidence; or None.
        face: ``(N, 2+)`` face-mesh landmarks, ``x, y`` in photo pixels; or None.
        hair: ``(H, W) bool`` the hair's pixels; or None.
    """
    mask = np.asarray(person_mask, dtype=bool)
    shape = mask.shape
    empty = np.zeros(shape, dtype=bool)
    regions = {name: empty.copy() for name in REGIONS}
    if hair is not None:
        regions["hair"] = resample_mask(hair, shape) & mask
    if face is not None and len(face):
        regions["face"] = _hull(np.asarray(face, dtype=np.float64)[:, :2], shape) & mask & ~regions["hair"]
    if keypoints is None:
        return regions
    kp = np.asarray(keypoints, dtype=np.float64)

    def seen(indices) -> np.ndarray:
        return np.array([kp[i, :2] for i in indices if kp[i, 2] >= _KEYPOINT_MIN_CONFIDENCE]).reshape(-1, 2)

    taken = regions["hair"] | regions["face"]
    regions["top"] = _hull(seen(_SHOULDERS + _HIPS), shape) & mask & ~taken
    taken |= regions["top"]
    regions["bottom"] = _hull(seen(_HIPS + _KNEES + _ANKLES), shape) & mask & ~taken
    return regions


def region_delta_e(photo: np.ndarray, render: np.ndarray, figure: np.ndarray,
                   regions: dict[str, np.ndarray]) -> dict[str, float | None]:
    """Per region, ΔE2000 between the median CIELAB colour of ``photo`` and of ``render`` there.

    The photo's colour is taken over the whole region, the render's over the part of
    the region its ``figure`` covers; a region, or a covered part, of fewer than
    :data:`MIN_REGION_PX` pixels gets None.

    Args:
        photo: ``(H, W, 3)`` sRGB in [0, 1].
        render: ``(H, W, 3)`` sRGB in [0, 1], in the photo's camera at the same size.
        figure: ``(H, W) bool`` the render's figure (its alpha, without floor or backdrop).
        regions: name → ``(H, W) bool`` (:func:`photo_regions`).
    """
    from ..assemble.colour import delta_e2000, srgb_to_lab

    out: dict[str, float | None] = {}
    for name, region in regions.items():
        covered = region & figure
        if region.sum() < MIN_REGION_PX or covered.sum() < MIN_REGION_PX:
            out[name] = None
            continue
        theirs = np.median(srgb_to_lab(np.clip(photo[region], 0.0, 1.0)), axis=0)
        ours = np.median(srgb_to_lab(np.clip(render[covered], 0.0, 1.0)), axis=0)
        out[name] = round(float(delta_e2000(theirs, ours)), 2)
    return out
