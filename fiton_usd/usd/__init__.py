"""OpenUSD adapters: stage authoring, schema registration, validation, inspection, packaging.

The only package that imports ``pxr``. Importing it registers fiton-usd's
codeless schemas (``FitOnAvatarAPI``, ``FitOnGarmentAPI``) with USD's plugin
registry before anything reads ``Usd.SchemaRegistry``.
"""

from __future__ import annotations

from ._schemas import SCHEMA_DIR, register_schemas

register_schemas()

from . import meshes  # noqa: E402, F401  (registers the garment importer's USD reader)
from .avatar import write_avatar  # noqa: E402

__all__ = ["SCHEMA_DIR", "register_schemas", "write_avatar"]
