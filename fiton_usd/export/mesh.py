"""Write a polygon mesh as Wavefront OBJ (quads and face-varying UVs kept) or binary PLY.

Writers are picked by file extension from :data:`MESH_WRITERS`; every file is
written atomically.
"""

from __future__ import annotations

import io
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._atomic import atomic_write_bytes
from ..errors import InputError, ShapeError

log = logging.getLogger(__name__)

__all__ = ["write_obj", "write_ply", "write_mesh", "MESH_WRITERS"]


def _check(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ShapeError(f"vertices must have shape (V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] < 3:
        raise ShapeError(f"faces must have shape (F, k) with k >= 3, got {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise InputError(f"faces index vertices outside 0..{len(vertices) - 1}")
    return vertices, faces


def write_obj(
    path: str | Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    uv: np.ndarray | None = None,
    face_uv_indices: np.ndarray | None = None,
    comment: str = "",
) -> None:
    """Write ``vertices (V, 3)`` (metres) and ``faces (F, k)`` as OBJ.

    ``uv (T, 2)`` with ``face_uv_indices (F, k)`` become ``vt`` lines and
    ``f v/vt`` corners, so face-varying texture coordinates survive.
    """
    vertices, faces = _check(vertices, faces)
    buf = io.StringIO()
    for line in comment.splitlines():
        buf.write(f"# {line}\n")
    np.savetxt(buf, vertices, fmt="v %.6f %.6f %.6f")
    k = faces.shape[1]
    if uv is not None and face_uv_indices is not None:
        np.savetxt(buf, uv, fmt="vt %.6f %.6f")
        corners = np.stack([faces + 1, np.asarray(face_uv_indices) + 1], axis=-1).reshape(len(faces), -1)
        np.savetxt(buf, corners, fmt="f " + " ".join(["%d/%d"] * k))
    else:
        np.savetxt(buf, faces + 1, fmt="f " + " ".join(["%d"] * k))
    atomic_write_bytes(path, buf.getvalue().encode())


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *,
              vertex_normals: np.ndarray | None = None, vertex_uv: np.ndarray | None = None,
              **_: object) -> None:
    """Write ``vertices (V, 3)`` and ``faces (F, k)`` as binary little-endian PLY.

    Optional ``vertex_normals (V, 3)`` and ``vertex_uv (V, 2)`` (USD convention, v
    up) become ``nx ny nz`` and ``u v`` properties (face-varying ``uv`` of OBJ
    writers is ignored: PLY has no face-varying attributes).
    """
    vertices, faces = _check(vertices, faces)
    k = faces.shape[1]
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    columns = [vertices]
    if vertex_normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
        columns.append(np.asarray(vertex_normals))
    if vertex_uv is not None:
        fields += [("u", "<f4"), ("v", "<f4")]
        columns.append(np.asarray(vertex_uv))
    data = np.concatenate(columns, axis=1).astype("<f4")
    if data.shape[0] != len(vertices):
        raise ShapeError("normals and uv must have one row per vertex")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(vertices)}\n"
        + "".join(f"property float {name}\n" for name, _ in fields)
        + f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    face_dtype = np.dtype([("n", "u1"), ("idx", "<i4", (k,))])
    packed = np.empty(len(faces), dtype=face_dtype)
    packed["n"] = k
    packed["idx"] = faces
    atomic_write_bytes(path, header.encode() + data.tobytes() + packed.tobytes())


MESH_WRITERS: dict[str, Callable[..., None]] = {".obj": write_obj, ".ply": write_ply}


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray, **kwargs) -> None:
    """Write a mesh, choosing the format by the extension of ``path``.

    Raises:
        InputError: an extension with no writer (the message lists the valid ones).
    """
    suffix = Path(path).suffix.lower()
    writer = MESH_WRITERS.get(suffix)
    if writer is None:
        raise InputError(
            f"cannot write mesh {str(path)!r}: unknown extension {suffix!r}; "
            f"valid: {', '.join(sorted(MESH_WRITERS))}"
        )
    writer(path, vertices, faces, **kwargs)
    log.info("wrote %s (%d vertices, %d faces)", path, len(vertices), len(faces))
