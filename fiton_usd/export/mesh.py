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

from .._atomic import atomic_write_bytes, check_output_file
from .._version import __version__
from ..errors import InputError, ShapeError

log = logging.getLogger(__name__)

__all__ = ["write_obj", "write_ply", "write_mesh", "mesh_kind", "MESH_WRITERS"]

#: The first comment of every mesh file fiton writes: how the output policy tells its own meshes.
MESH_TAG = f"fiton-usd {__version__}"

#: The header bytes :func:`mesh_kind` reads.
_HEADER_BYTES = 512


def mesh_kind(path: str | Path) -> str | None:
    """``"mesh"`` when ``path`` is an OBJ or PLY fiton wrote (by its header comment), else None."""
    with open(path, "rb") as f:
        head = f.read(_HEADER_BYTES)
    return "mesh" if head.startswith(b"# fiton-usd") or b"\ncomment fiton-usd" in head else None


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
    **policy,
) -> None:
    """Write ``vertices (V, 3)`` (metres) and ``faces (F, k)`` as OBJ.

    ``uv (T, 2)`` with ``face_uv_indices (F, k)`` become ``vt`` lines and
    ``f v/vt`` corners, so face-varying texture coordinates survive. The first
    line is the ``# fiton-usd VERSION`` tag, then ``comment``. ``policy``
    (``force``, ``flag``, ...) checks the output policy (kind ``"mesh"``).
    """
    vertices, faces = _check(vertices, faces)
    buf = io.StringIO()
    for line in [MESH_TAG, *comment.splitlines()]:
        buf.write(f"# {line}\n")
    np.savetxt(buf, vertices, fmt="v %.6f %.6f %.6f")
    k = faces.shape[1]
    if uv is not None and face_uv_indices is not None:
        np.savetxt(buf, uv, fmt="vt %.6f %.6f")
        corners = np.stack([faces + 1, np.asarray(face_uv_indices) + 1], axis=-1).reshape(len(faces), -1)
        np.savetxt(buf, corners, fmt="f " + " ".join(["%d/%d"] * k))
    else:
        np.savetxt(buf, faces + 1, fmt="f " + " ".join(["%d"] * k))
    atomic_write_bytes(path, buf.getvalue().encode(), **_policy(policy))


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *,
              vertex_normals: np.ndarray | None = None, vertex_uv: np.ndarray | None = None,
              comment: str = "", uv: object = None, face_uv_indices: object = None, **policy) -> None:
    """Write ``vertices (V, 3)`` and ``faces (F, k)`` as binary little-endian PLY.

    Optional ``vertex_normals (V, 3)`` and ``vertex_uv (V, 2)`` (USD convention, v
    up) become ``nx ny nz`` and ``u v`` properties (face-varying ``uv`` of OBJ
    writers is ignored: PLY has no face-varying attributes). The header's first
    comment is the ``fiton-usd VERSION`` tag, then ``comment``. ``policy``
    (``force``, ``flag``, ...) checks the output policy (kind ``"mesh"``).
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
        + "".join(f"comment {line}\n" for line in [MESH_TAG, *comment.splitlines()])
        + f"element vertex {len(vertices)}\n"
        + "".join(f"property float {name}\n" for name, _ in fields)
        + f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    face_dtype = np.dtype([("n", "u1"), ("idx", "<i4", (k,))])
    packed = np.empty(len(faces), dtype=face_dtype)
    packed["n"] = k
    packed["idx"] = faces
    atomic_write_bytes(path, header.encode() + data.tobytes() + packed.tobytes(), **_policy(policy))


def _policy(policy: dict) -> dict:
    """The keywords of :func:`~fiton_usd._atomic.atomic_path` for a mesh named by the user."""
    return {"kind": "mesh", "recognise": mesh_kind, **policy} if policy else {}


MESH_WRITERS: dict[str, Callable[..., None]] = {".obj": write_obj, ".ply": write_ply}


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray, **kwargs) -> None:
    """Write a mesh, choosing the format by the extension of ``path``.

    Raises:
        InputError: an extension with no writer (the message lists the valid ones).
    """
    policy = {k: kwargs[k] for k in ("force", "flag", "inputs") if k in kwargs}
    if policy:  # a folder where the file goes is named as such, before its extension
        check_output_file(path, "mesh", recognise=mesh_kind, **policy)
    suffix = Path(path).suffix.lower()
    writer = MESH_WRITERS.get(suffix)
    if writer is None:
        raise InputError(
            f"cannot write mesh {str(path)!r}: unknown extension {suffix!r}; "
            f"valid: {', '.join(sorted(MESH_WRITERS))}"
        )
    writer(path, vertices, faces, **kwargs)
    log.info("wrote %s (%d vertices, %d faces)", path, len(vertices), len(faces))
