"""Exports of fiton-usd geometry to interchange formats (OBJ and PLY now; glTF later)."""

from __future__ import annotations

from .mesh import MESH_WRITERS, write_mesh

__all__ = ["MESH_WRITERS", "write_mesh"]
