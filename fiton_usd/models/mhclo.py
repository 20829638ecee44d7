"""MakeHuman proxy files (``.mhclo``): how a proxy mesh (hair, shoes, clothes) follows the hm08 base mesh.

A ``.mhclo`` has header lines (``name``, ``obj_file``, ``x_scale A B S``, …), a
``verts 0`` block with one line per proxy vertex, ``i0 i1 i2  w0 w1 w2  d0 d1 d2``
(or a single index: copy that vertex), and optionally a ``delete_verts`` block of
base-mesh vertex ids and ranges (``a - b``) the proxy hides. A proxy vertex is

    w0·v[i0] + w1·v[i1] + w2·v[i2] + (d0·sx, d1·sy, d2·sz)

with ``v`` the hm08 vertices of the current body (decimetres, helpers included)
and each scale ``|v[A] − v[B]| / S`` along its axis. :func:`place_proxy` returns
the placed vertices in our frame: metres, soles of the hm08 rest body at y = 0.
Used by ``tools/derive_hair.py`` and ``tools/derive_shoes.py``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..constants import MAKEHUMAN_GROUND_Y, MAKEHUMAN_UNIT_IN_METRES
from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["Mhclo", "parse_mhclo", "read_mhclo", "place_proxy", "read_obj_faces"]

#: Header keys MakeHuman writes inside the ``verts`` block of some files (bob01 has its ``material`` there).
_HEADER_KEYS = frozenset({"name", "uuid", "basemesh", "tag", "obj_file", "material", "z_depth", "x_scale",
                          "y_scale", "z_scale", "vertexboneweights_file", "max_pole", "special_suffix", "author",
                          "license", "homepage", "description", "version"})


@dataclass(frozen=True)
class Mhclo:
    """A parsed ``.mhclo``.

    Attributes:
        name: the proxy's ``name``.
        vertex_ids: ``(N, 3) int64`` hm08 vertices of each proxy vertex.
        weights: ``(N, 3) float64`` their weights (``(1, 0, 0)`` for a copied vertex).
        offsets: ``(N, 3) float64`` decimetres on the reference body, scaled per axis.
        scales: axis (``"x"``, ``"y"``, ``"z"``) → ``(A, B, S)``: hm08 vertex ids and reference distance, dm.
        delete_verts: ``(D,) int64`` hm08 vertices the proxy hides (covers).
        header: the other header lines, key → rest of the line (``obj_file``, ``material``, …).
    """

    name: str
    vertex_ids: np.ndarray
    weights: np.ndarray
    offsets: np.ndarray
    scales: dict
    delete_verts: np.ndarray
    header: dict


def _ranges(parts: list[str]) -> list[int]:
    """``4793 - 4846 4899`` → every id, ranges inclusive."""
    out, k = [], 0
    while k < len(parts):
        if k + 2 < len(parts) and parts[k + 1] == "-":
            out.extend(range(int(parts[k]), int(parts[k + 2]) + 1))
            k += 3
        else:
            out.append(int(parts[k]))
            k += 1
    return out


def parse_mhclo(text: str, *, source: str = "<mhclo>") -> Mhclo:
    """Parse the text of a ``.mhclo`` file.

    Raises:
        InputError: no ``verts`` block, a vertex line that is not 1 or 9 numbers, a missing axis scale
            (the message quotes ``source`` and the line).
    """
    ids, weights, offsets, scales, header, deleted = [], [], [], {}, {}, []
    block = None
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        key = parts[0]
        try:
            if key in ("x_scale", "y_scale", "z_scale"):
                scales[key[0]] = (int(parts[1]), int(parts[2]), float(parts[3]))
            elif key == "verts":
                block = "verts"
            elif key == "delete_verts":
                block = "delete"
            elif key in _HEADER_KEYS or not key.lstrip("-").replace(".", "", 1).isdigit():
                header.setdefault(key, " ".join(parts[1:]))
            elif block == "delete":
                deleted.extend(_ranges(parts))
            elif block == "verts" and len(parts) == 9:
                ids.append([int(p) for p in parts[:3]])
                weights.append([float(p) for p in parts[3:6]])
                offsets.append([float(p) for p in parts[6:9]])
            elif block == "verts" and len(parts) == 1:
                ids.append([int(parts[0])] * 3)
                weights.append([1.0, 0.0, 0.0])
                offsets.append([0.0, 0.0, 0.0])
            else:
                raise InputError(f"{source}, line {number}: {line.strip()!r} is not a proxy vertex "
                                 "(1 or 9 numbers in the verts block)")
        except (IndexError, ValueError) as exc:
            raise InputError(f"{source}, line {number}: cannot read {line.strip()!r} ({exc})") from exc
    if not ids:
        raise InputError(f"{source}: no proxy vertices (no 'verts' block); is it a MakeHuman .mhclo file?")
    missing = [a for a in "xyz" if a not in scales]
    if missing:
        raise InputError(f"{source}: no {', '.join(a + '_scale' for a in missing)} line; every .mhclo needs all three")
    return Mhclo(name=header.get("name", Path(source).stem), vertex_ids=np.array(ids, dtype=np.int64),
                 weights=np.array(weights, dtype=np.float64), offsets=np.array(offsets, dtype=np.float64),
                 scales=scales, delete_verts=np.array(sorted(set(deleted)), dtype=np.int64), header=header)


def read_mhclo(path: str | Path) -> Mhclo:
    """Read and parse ``path`` (:func:`parse_mhclo`).

    Raises:
        InputError: an unreadable file or a malformed one.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{str(path)!r}: cannot read the .mhclo ({exc})") from exc
    return parse_mhclo(text, source=str(path))


def place_proxy(mhclo: Mhclo, base_dm: np.ndarray) -> np.ndarray:
    """Proxy vertices ``(N, 3) float64`` metres (soles at y = 0) on the hm08 mesh ``base_dm (19158, 3)`` decimetres.

    As MakeHuman places them: weighted base-mesh vertices plus the offsets scaled by the
    body's ``x/y/z_scale`` distances over their reference ones.

    Raises:
        InputError: ``base_dm`` has fewer vertices than the proxy refers to.
    """
    base_dm = np.asarray(base_dm, dtype=np.float64)
    if base_dm.ndim != 2 or base_dm.shape[1] != 3 or len(base_dm) <= int(mhclo.vertex_ids.max()):
        raise InputError(f"proxy {mhclo.name!r} refers to hm08 vertex {int(mhclo.vertex_ids.max())}; the base mesh "
                         f"given has shape {base_dm.shape}: pass the whole hm08 mesh, helpers included")
    scale = np.array([np.linalg.norm(base_dm[a] - base_dm[b]) / ref
                      for a, b, ref in (mhclo.scales[axis] for axis in "xyz")])
    placed = np.einsum("nk,nkd->nd", mhclo.weights, base_dm[mhclo.vertex_ids]) + mhclo.offsets * scale
    out = placed * MAKEHUMAN_UNIT_IN_METRES
    out[:, 1] -= MAKEHUMAN_GROUND_Y * MAKEHUMAN_UNIT_IN_METRES
    return out


def read_obj_faces(path: str | Path) -> list[list[int]]:
    """The polygons of an OBJ file as 0-based vertex ids (texture and normal ids dropped), in file order.

    Raises:
        InputError: an unreadable file.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{str(path)!r}: cannot read the OBJ ({exc})") from exc
    return [[int(c.split("/")[0]) - 1 for c in line.split()[1:]] for line in lines if line.startswith("f ")]
