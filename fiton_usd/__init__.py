"""fiton-usd: one photo of a person to a personalised, animatable, dressable avatar in OpenUSD."""

from __future__ import annotations

import logging

from ._version import __version__
from .errors import FitonError

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["__version__", "FitonError"]
