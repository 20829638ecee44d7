"""Assembling avatars: the ``Avatar`` type, clips, textures (later: neck cut, alignment, stitching)."""

from __future__ import annotations

from ._avatar import Avatar, Clip, MeshPart, body_avatar

__all__ = ["Avatar", "Clip", "MeshPart", "body_avatar"]
