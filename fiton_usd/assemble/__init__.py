"""Assembling avatars: the ``Avatar`` type, clips, textures, head alignment, stitching, rigging."""

from __future__ import annotations

from ._avatar import Avatar, Clip, MeshPart, body_avatar
from .head import ALIGN_METHODS, assemble_avatar

__all__ = ["ALIGN_METHODS", "Avatar", "Clip", "MeshPart", "assemble_avatar", "body_avatar"]
