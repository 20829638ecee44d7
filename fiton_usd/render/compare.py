"""Side-by-side comparison with a PIFu-style reconstruction, as the paper makes it.

The other mesh (OBJ/PLY, vertex colours kept) is in PIFu's frame: x, y in
[−1, 1] span the 512-pixel square input (y up) and z has x's scale, +z towards
the camera. It is placed in the avatar's world through the photo's frame: its
pixels are those of the photo, and its depth is laid about the avatar's
pelvis depth with the scale a pixel has there. Both are rendered by the same
camera, lights and turntable; each gets figures: silhouette IoU against the
photo's mask, connected components, holes, non-manifold edges.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["load_other_mesh", "pifu_to_world", "mesh_figures", "MESH_FILE_TYPES"]

#: File types :func:`load_other_mesh` reads (trimesh's mesh loaders without extras); PIFu writes OBJ or PLY.
MESH_FILE_TYPES = ("obj", "ply", "stl", "off", "glb", "gltf")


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
