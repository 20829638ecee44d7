"""Read a user's crate (``.usdc``/``.usdz``) stage in a child process first, with a time and memory limit.

OpenUSD's crate reader trusts the counts it finds in a file: one flipped count
of a compressed array can make it spend tens of seconds and gigabytes before it
fails (or take the process down), and nothing outside OpenUSD can stop that in
process. So a stage whose layers may be crate files is first opened, and every
attribute value read, by a child Python under ``RLIMIT_AS`` and a timeout; only
when that succeeds does the caller open it in process. Text-only stages skip
the child (OpenUSD's text parser fails fast), and a file is probed once per
process while its size and modification time stay the same.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

from ..constants import USD_PROBE_MEMORY_BYTES, USD_PROBE_MEMORY_PER_BYTE, USD_PROBE_SECONDS, USD_PROBE_SECONDS_PER_MB
from ..errors import InputError

log = logging.getLogger(__name__)

__all__ = ["probe_stage_file", "probe_stage_files", "may_hold_crate_data"]

#: What the child runs: open the stage, read every attribute's default and time samples.
_CHILD = r"""
import sys
from pxr import Tf, Usd
try:
    stage = Usd.Stage.Open(sys.argv[1], Usd.Stage.LoadAll)
    if stage is None:
        sys.exit(3)
    for prim in stage.TraverseAll():
        for attr in prim.GetAttributes():
            attr.Get()
            for t in attr.GetTimeSamples():
                attr.Get(t)
except Tf.ErrorException:
    sys.exit(3)
"""

#: How the text of a ``.usda`` names a crate layer or package it composes.
_CRATE_MENTIONS = (b".usdc", b".usdz", b".usd@", b".usd'", b'.usd"')

#: Bytes of a text layer read to look for crate mentions.
_TEXT_SCAN_BYTES = 1 << 20


def may_hold_crate_data(path: str | Path) -> bool:
    """Whether opening ``path`` may read crate data: it is a crate or a package, or its text names one."""
    with open(path, "rb") as f:
        head = f.read(_TEXT_SCAN_BYTES)
    if head.startswith(b"PXR-USDC") or head.startswith(b"PK"):
        return True
    return any(mention in head for mention in _CRATE_MENTIONS)


#: (resolved path, size, mtime) → the problem its child met (None: it read cleanly).
_PROBED: dict[tuple[str, int, int], str | None] = {}


def _start(path: str, size: int):
    """The child reading ``path``, started (``(process, seconds, memory)``)."""
    import resource

    seconds = USD_PROBE_SECONDS + USD_PROBE_SECONDS_PER_MB * size / 1e6
    memory = USD_PROBE_MEMORY_BYTES + USD_PROBE_MEMORY_PER_BYTE * size

    def limit_memory() -> None:  # runs in the child, before it starts Python
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    child = subprocess.Popen([sys.executable, "-c", _CHILD, path], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             preexec_fn=limit_memory, env={**os.environ, "TF_DEBUG": ""})
    return child, seconds, memory


def _finish(child, seconds: float, memory: int) -> str | None:
    """What the started child met (None: it read cleanly)."""
    try:
        _, stderr = child.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        return f"reading it took longer than {seconds:.0f} s"
    if child.returncode == 0:
        return None
    if child.returncode == 3:
        return "OpenUSD reports damaged data"
    if child.returncode < 0 or b"MemoryError" in stderr or b"bad_alloc" in stderr:
        return f"reading it needs more than {memory / 2**30:.1f} GiB"
    return f"OpenUSD stopped reading it (exit {child.returncode})"


def _probe(path: str, size: int, mtime_ns: int) -> str | None:
    """The problem the child met reading ``path`` (None: it read cleanly). Cached per file state."""
    key = (path, size, mtime_ns)
    if key not in _PROBED:
        _PROBED[key] = _finish(*_start(path, size))
    return _PROBED[key]


def _key(path: Path) -> tuple[str, int, int]:
    state = path.stat()
    return str(path.resolve()), state.st_size, state.st_mtime_ns


def probe_stage_files(paths) -> None:
    """:func:`probe_stage_file` for several files, their children run side by side (a look's garments).

    Raises:
        InputError: the first damaged stage, as :func:`probe_stage_file` words it.
    """
    started = {}
    for path in map(Path, paths):
        key = _key(path)
        if key not in _PROBED and key not in started and may_hold_crate_data(path):
            started[key] = _start(key[0], key[1])
    for key, child in started.items():
        _PROBED[key] = _finish(*child)
    for path in map(Path, paths):
        probe_stage_file(path)


def probe_stage_file(path: str | Path) -> None:
    """Refuse ``path`` when reading it in a child process fails, runs out of time or of memory.

    Raises:
        InputError: the stage is damaged (the message names it and what happened).
    """
    path = Path(path)
    if not may_hold_crate_data(path):
        return
    problem = _probe(*_key(path))
    if problem is not None:
        raise InputError(f"cannot open stage {str(path)!r}: {problem}; the file (or a layer it composes) is "
                         "damaged: write it again, or check it with usdchecker")
