"""USD's own C++ diagnostics (TF_WARN, TF_STATUS, unraised TF errors) re-emitted through Python logging.

By default USD prints its warnings straight to stderr (``Warning: in
_ReportErrors at line 3326 of …/stage.cpp -- Could not open asset …``), past
any logging configuration. :func:`usd_diagnostics_logged` traps them with
``Tf.DiagnosticTrap`` (in usd-core 26.11; older wheels lack it) and logs each one on a
``pxr.<library>`` logger (``pxr.usd``, ``pxr.sdf``, ``pxr.usdUtils`` …), each
distinct message once.

TF errors that a Python call turns into ``Tf.ErrorException`` still raise; only
those nothing raised are logged, at ERROR. A trap sees its own thread's
diagnostics; USD's worker threads report theirs through the calling thread.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Iterator

log = logging.getLogger(__name__)

__all__ = ["usd_diagnostics_logged"]

# "(instantiating stage on stage @a.usda@ <0x55c271e0a1f0>)": the pointer differs on every run
_POINTER = re.compile(r"\s*<0x[0-9a-fA-F]+>")
_LIBRARY = re.compile(r"/pxr/(?:[^/]+/)*?([A-Za-z]+)/[^/]+\.(?:cpp|h)$")


def _logger_for(diagnostic) -> logging.Logger:
    """``pxr.usd`` for a diagnostic posted from ``…/pxr/usd/usd/stage.cpp``."""
    match = _LIBRARY.search(getattr(diagnostic, "sourceFileName", "") or "")
    return logging.getLogger(f"pxr.{match.group(1)}" if match else "pxr")


def _emit(diagnostics, level: int, seen: set) -> None:
    for d in diagnostics:
        text = _POINTER.sub("", str(getattr(d, "commentary", "") or d)).strip()
        logger = _logger_for(d)
        if (logger.name, level, text) not in seen:  # USD repeats itself each time a stage is recomposed
            seen.add((logger.name, level, text))
            logger.log(level, "%s", text)


@contextlib.contextmanager
def usd_diagnostics_logged() -> Iterator[None]:
    """Within this block USD's warnings, statuses and unraised errors go to logging, not to stderr.

    They are logged when the block ends (a trap holds them until then), also
    when it ends with an exception. Without ``Tf.DiagnosticTrap`` (older
    usd-core wheels) the block changes nothing.
    """
    from pxr import Tf

    if not hasattr(Tf, "DiagnosticTrap"):
        yield
        return
    with Tf.DiagnosticTrap() as trap:
        try:
            yield
        finally:
            seen: set = set()
            _emit(trap.GetErrors(), logging.ERROR, seen)
            _emit(trap.GetWarnings(), logging.WARNING, seen)
            _emit(trap.GetStatuses(), logging.INFO, seen)
            trap.Clear()  # dismissed: nothing is printed again when the trap closes
