"""Rendering with Mitsuba 3: stage → scene, stills, turntables, comparisons (the only mitsuba importer)."""

from __future__ import annotations

from .camera import Camera, frame_bounds, look_at
from .render import RenderOptions, RenderResult, render_stage

__all__ = ["Camera", "frame_bounds", "look_at", "RenderOptions", "RenderResult", "render_stage"]
