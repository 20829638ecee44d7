"""Polygon meshes of a USD file, for the garment importer (``garments.importer`` never imports pxr).

:func:`read_usd_polygons` returns every visible, non-guide ``UsdGeom.Mesh`` of the
stage with its world transform applied, in stage units; importing this module
registers it as the importer's reader of ``.usd .usda .usdc .usdz``.
"""

from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np
from pxr import Tf, Usd, UsdGeom

from ..errors import InputError
from ..garments import importer
from .crate import check_crate_file
from .probe import probe_stage_file

log = logging.getLogger(__name__)

__all__ = ["read_usd_polygons"]

#: OpenUSD's source locations in its error text: dropped, its own words kept.
_SOURCE_LOCATION = re.compile(r"Error in '[^']*' at line \d+ in file \S+ : ")


def _reason(exc: Tf.ErrorException, fallback: str) -> str:
    try:
        return " ".join(_SOURCE_LOCATION.sub("", str(exc)).split())
    except UnicodeDecodeError:  # OpenUSD quotes bytes of the damaged file that are not UTF-8
        return fallback


def read_usd_polygons(path: str | Path) -> tuple[list, dict]:
    """The meshes of the stage at ``path`` as polygons, for :func:`~fiton_usd.garments.importer.register_reader`.

    Returns:
        ``(pieces, info)``: pieces ``(points (V, 3) float64, counts (P,) int64, indices (N,) int64,
        prim path)`` in stage units with world transforms applied; info ``metres_per_unit`` and
        ``up_axis`` (as authored, else None), ``has_uv``, and ``left_handed`` (prim path → bool).

    Raises:
        InputError: the file does not open or holds damaged values (OpenUSD's words quoted).
    """
    path = Path(path)
    check_crate_file(path)
    probe_stage_file(path)
    try:
        return _read(path)
    except Tf.ErrorException as exc:  # OpenUSD posts errors for damaged values (xformOps, arrays) as it reads
        raise InputError(f"{str(path)!r}: unreadable USD content ({_reason(exc, 'a damaged value')}); check it "
                         "with usdchecker or export the garment again") from exc


def _read(path: Path) -> tuple[list, dict]:
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        raise InputError(f"{str(path)!r}: unreadable USD file ({_reason(exc, 'not a readable USD layer')}); "
                         "check it with usdchecker") from exc
    if stage is None:
        raise InputError(f"{str(path)!r}: unreadable USD file; check it with usdchecker")
    info: dict = {"metres_per_unit": None, "up_axis": None, "has_uv": False, "left_handed": {}}
    if stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit):
        mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
        if not math.isfinite(mpu) or mpu <= 0:
            raise InputError(f"{str(path)!r}: metersPerUnit {mpu!r} is not a positive number; fix the stage "
                             "metadata or pass --units")
        info["metres_per_unit"] = mpu
    if stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis):
        info["up_axis"] = str(UsdGeom.GetStageUpAxis(stage)).lower()
    time = Usd.TimeCode.EarliestTime()  # the default value, or the first sample of an animated mesh
    xforms = UsdGeom.XformCache(time)
    pieces = []
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies()):
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        if mesh.ComputePurpose() == UsdGeom.Tokens.guide or mesh.ComputeVisibility(time) == UsdGeom.Tokens.invisible:
            continue
        pts, counts, indices = (mesh.GetPointsAttr().Get(time), mesh.GetFaceVertexCountsAttr().Get(time),
                                mesh.GetFaceVertexIndicesAttr().Get(time))
        if pts is None or counts is None or indices is None or len(pts) == 0 or len(counts) == 0:
            log.info("%s: mesh <%s> has no points or faces; skipped", path, prim.GetPath())
            continue
        name = str(prim.GetPath())
        if max(len(pts), len(counts), len(indices)) > importer.MAX_MESH_ELEMENTS:  # refuse before converting
            raise InputError(f"{str(path)!r}: mesh <{name}> declares more than {importer.MAX_MESH_ELEMENTS} points "
                             "or face entries; the file is damaged: export it again")
        matrix = np.array(xforms.GetLocalToWorldTransform(prim), dtype=np.float64)  # row-vector convention
        points = np.asarray(pts, dtype=np.float64)
        pieces.append((points @ matrix[:3, :3] + matrix[3, :3], np.asarray(counts, dtype=np.int64),
                       np.asarray(indices, dtype=np.int64), name))
        info["left_handed"][name] = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
        info["has_uv"] |= any(UsdGeom.PrimvarsAPI(prim).HasPrimvar(n) for n in ("st", "uv", "st0"))
    return pieces, info


importer.register_reader(importer.USD_EXTENSIONS, read_usd_polygons)
