"""Loading Mitsuba with a working LLVM: find libLLVM >= 16, else fall back to scalar_rgb.

Mitsuba's CPU variants (``llvm_ad_*``) JIT-compile through LLVM; the system's
LLVM 14/15 crash in code generation, 16+ work (Debian's ``libllvm19``).
``DRJIT_LIBLLVM_PATH`` must point at it before drjit is imported.
"""

from __future__ import annotations

import glob
import logging
import os
import re
import sys

log = logging.getLogger(__name__)

__all__ = ["find_llvm", "load_mitsuba", "set_buffer", "MIN_LLVM"]

MIN_LLVM = 16
_SEARCH = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
           "/usr/local/lib", "/usr/lib/llvm-*/lib", "/opt/homebrew/opt/llvm/lib", "/usr/local/opt/llvm/lib")


def _version(path: str) -> int:
    m = re.search(r"LLVM(?:-|\.so\.|\.)(\d+)", os.path.basename(path)) or re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else 0


def find_llvm() -> str | None:
    """Path of the newest libLLVM >= 16 (``DRJIT_LIBLLVM_PATH`` wins when it is set and exists)."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env and os.path.exists(env):
        return env
    found = []
    for pattern in _SEARCH:
        for folder in glob.glob(pattern):
            names = glob.glob(os.path.join(folder, "libLLVM*.so*")) + glob.glob(os.path.join(folder, "libLLVM*.dylib"))
            for name in names:
                v = _version(name)
                if v >= MIN_LLVM:
                    found.append((v, name))
    return max(found)[1] if found else None


_loaded: dict = {}


def load_mitsuba(variant: str | None = None):
    """Import mitsuba with ``variant`` (default ``llvm_ad_rgb``; ``scalar_rgb`` without LLVM).

    Returns the ``mitsuba`` module. Warns (once) when falling back to the scalar
    variant, which is about 40× slower.
    """
    if "mi" in _loaded and (variant is None or _loaded["variant"] == variant):
        return _loaded["mi"]
    llvm = find_llvm()
    if llvm and "drjit" not in sys.modules:
        os.environ["DRJIT_LIBLLVM_PATH"] = llvm
    import mitsuba as mi

    wanted = variant or ("llvm_ad_rgb" if llvm else "scalar_rgb")
    try:
        mi.set_variant(wanted)
    except (ImportError, AttributeError, RuntimeError) as exc:
        if variant is not None:
            from ..errors import InputError

            raise InputError(f"Mitsuba variant {variant!r} is unavailable ({exc}); "
                             f"available: {', '.join(mi.variants())}") from exc
        log.warning("Mitsuba's LLVM variant failed (%s); rendering with scalar_rgb, ~40x slower. "
                    "Install libLLVM >= 16 (Debian: apt-get install libllvm19).", exc)
        wanted = "scalar_rgb"
        mi.set_variant(wanted)
    if wanted.startswith("scalar") and variant is None:
        log.warning("no libLLVM >= %d found: rendering with scalar_rgb, ~40x slower "
                    "(Debian: apt-get install libllvm19)", MIN_LLVM)
    _loaded.update(mi=mi, variant=wanted)
    return mi


def set_buffer(params, key: str, values) -> None:
    """Write a flat numpy array into a traversed Mitsuba buffer, in that buffer's own type.

    The type differs by variant (``mi.Float`` on LLVM, ``drjit.scalar.ArrayXf``
    on ``scalar_rgb``), so it is taken from the buffer rather than named.
    """
    params[key] = type(params[key])(values)
