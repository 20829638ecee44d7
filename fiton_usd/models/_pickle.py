"""Safe loading of official SMPL / FLAME pickles, which hold chumpy and scipy.sparse objects.

A pickle is a program: ``pickle.load`` on an untrusted file runs whatever
callables it names. :func:`safe_load_pickle` runs it with an unpickler whose
``find_class`` answers only from an allow-list: numpy's array reconstruction,
and stand-ins for ``chumpy.Ch`` and the scipy.sparse matrices that only record
their state. Any other global (``os.system``, ``builtins.eval``, …) raises
:class:`~fiton_usd.errors.UnsafePickleError` before it is called, so nothing of
the file's choosing is executed. The stand-ins are converted to numpy arrays and
scipy sparse matrices afterwards.
"""

from __future__ import annotations

import io
import logging
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import FitonError, ModelFormatError, UnsafePickleError

try:  # numpy >= 2
    from numpy._core import multiarray as _multiarray
except ModuleNotFoundError:  # numpy 1.x
    from numpy.core import multiarray as _multiarray

log = logging.getLogger(__name__)

__all__ = ["safe_load_pickle", "safe_loads_pickle", "MAX_ARRAY_BYTES", "EXPECTED_MODEL_FILES"]

#: Largest array a model file may hold or ask for, bytes. The largest official array,
#: SMPL-X's posedirs (10,475 × 3 × 486 float64), is 122 MB; a file asking for more (an
#: ``ndarray(shape)`` call in a pickle, a sparse matrix's shape) is refused before allocating.
MAX_ARRAY_BYTES = 2**31

#: What a model file is, for messages about files that are not one.
EXPECTED_MODEL_FILES = ("an official SMPL / SMPL-H / SMPL-X (.pkl or .npz) or FLAME (.pkl) model file, "
                        "as downloaded from its website")

#: What the unpickler raises on bytes that are not a pickle, a damaged pickle, or state our
#: stand-ins cannot take (UnsafePickleError, a refused global, is raised as it is).
_NOT_A_PICKLE = (pickle.UnpicklingError, EOFError, ValueError, TypeError, KeyError, IndexError, AttributeError,
                 OverflowError, MemoryError, RecursionError)


class _Recorded:
    """A stand-in object: keeps what the pickle sets, runs nothing."""

    def __init__(self, *args: Any) -> None:
        self.args = args
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state


class _Chumpy(_Recorded):
    """Stand-in for ``chumpy.ch.Ch`` (and chumpy's reordering nodes): the value is ``x``."""


class _Sparse(_Recorded):
    """Stand-in for a scipy.sparse matrix of format ``fmt``."""

    fmt = "csc"


def _sparse_class(fmt: str) -> type:
    return type(f"_Sparse_{fmt}", (_Sparse,), {"fmt": fmt})


def _reconstructor(cls: type, base: type, state: Any) -> Any:
    """``copy_reg._reconstructor`` restricted to our stand-ins (used by Python 2 pickles)."""
    if not (isinstance(cls, type) and issubclass(cls, _Recorded)) or base is not object:
        raise UnsafePickleError(f"refused to reconstruct {cls!r} from {base!r}")
    return cls()


def _newobj(cls: type, *args: Any) -> Any:
    if not (isinstance(cls, type) and issubclass(cls, _Recorded)):
        raise UnsafePickleError(f"refused to create {cls!r}")
    return cls(*args)


def _array_bytes(shape: Any, dtype: Any) -> int:
    """Bytes of an array of ``shape`` and ``dtype`` as a pickle describes them (Python ints: no overflow)."""
    dims = (shape,) if isinstance(shape, int) else tuple(shape)
    return math.prod(int(n) for n in dims) * np.dtype(dtype).itemsize


def _refuse_huge(shape: Any, dtype: Any) -> None:
    size = _array_bytes(shape, dtype)
    if size > MAX_ARRAY_BYTES:
        raise ModelFormatError(f"the pickle asks for an array of shape {shape!r} ({size / 2**30:.3g} GB), more "
                               f"than any model holds ({MAX_ARRAY_BYTES // 2**30} GB); the file is damaged or "
                               f"not a model: use {EXPECTED_MODEL_FILES}")


class _Ndarray(np.ndarray):
    """``numpy.ndarray`` as the pickle names it: a call that would allocate is size-capped first.

    Numpy's own pickles pass the class to ``_reconstruct`` (mapped back to ``numpy.ndarray``
    there); a pickle that calls it, ``ndarray(shape)``, gets a plain array, refused above
    :data:`MAX_ARRAY_BYTES`.
    """

    def __new__(cls, shape: Any, dtype: Any = float, buffer: Any = None, *args: Any, **kwargs: Any) -> np.ndarray:
        if buffer is None:
            _refuse_huge(shape, dtype)
        return np.ndarray(shape, dtype, buffer, *args, **kwargs)


def _array_reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    """numpy's ``_reconstruct`` (an empty array that ``__setstate__`` then fills), size-capped."""
    _refuse_huge(shape, dtype)
    return _multiarray._reconstruct(np.ndarray if subtype is _Ndarray else subtype, shape, dtype)


def _encode(text: str, encoding: str = "utf-8") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for bytes: text codecs only."""
    if encoding.lower().replace("_", "-") not in ("latin1", "latin-1", "utf-8", "utf8", "ascii"):
        raise UnsafePickleError(f"refused codec {encoding!r} in _codecs.encode")
    return text.encode(encoding)


_SPARSE_FORMATS = ("csc", "csr", "coo")
_ALLOWED: dict[tuple[str, str], Any] = {
    ("copy_reg", "_reconstructor"): _reconstructor,
    ("copyreg", "_reconstructor"): _reconstructor,
    ("copyreg", "__newobj__"): _newobj,
    ("__builtin__", "object"): object,
    ("builtins", "object"): object,
    ("_codecs", "encode"): _encode,
    ("numpy", "ndarray"): _Ndarray,
    ("numpy", "dtype"): np.dtype,
    ("chumpy.ch", "Ch"): _Chumpy,
    ("chumpy.reordering", "Select"): _Chumpy,
    ("chumpy.reordering", "transpose"): _Chumpy,
}
for _module in ("numpy.core.multiarray", "numpy._core.multiarray"):
    _ALLOWED[(_module, "_reconstruct")] = _array_reconstruct
    _ALLOWED[(_module, "scalar")] = _multiarray.scalar
for _fmt in _SPARSE_FORMATS:
    _cls = _sparse_class(_fmt)
    for _module in (f"scipy.sparse.{_fmt}", f"scipy.sparse._{_fmt}"):
        _ALLOWED[(_module, f"{_fmt}_matrix")] = _cls
        _ALLOWED[(_module, f"{_fmt}_array")] = _cls


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: io.BufferedIOBase, source: str) -> None:
        super().__init__(file, encoding="latin1")
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickleError(
                f"{self.source}: refused to load global {module}.{name}; official SMPL/FLAME "
                "files only hold numpy, chumpy and scipy.sparse objects, so this file is "
                "either not a model or has been tampered with (nothing in it was executed)"
            ) from None


def _convert(obj: Any) -> Any:
    """Replace stand-ins by numpy / scipy values, recursively through dicts and lists."""
    if isinstance(obj, _Chumpy):
        state = obj.state if isinstance(obj.state, dict) else {}
        if "x" in state:
            return np.asarray(_convert(state["x"]))
        if "a" in state:  # reordering node over another Ch
            return np.asarray(_convert(state["a"]))
        raise UnsafePickleError("a chumpy object in the pickle carries no value ('x')")
    if isinstance(obj, _Sparse):
        state = obj.state if isinstance(obj.state, dict) else {}
        shape = state.get("_shape", state.get("shape"))
        if obj.fmt == "coo":
            return sp.coo_matrix((state["data"], (state["row"], state["col"])), shape=shape).tocsr()
        make = sp.csc_matrix if obj.fmt == "csc" else sp.csr_matrix
        return make((state["data"], state["indices"], state["indptr"]), shape=shape)
    if isinstance(obj, dict):
        return {(k.decode() if isinstance(k, bytes) else k): _convert(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_convert(v) for v in obj)
    return obj


def safe_loads_pickle(data: bytes, source: str = "<bytes>") -> Any:
    """Unpickle ``data`` with the allow-list above; see the module docstring.

    Raises:
        UnsafePickleError: the pickle names a global outside the allow-list.
        ModelFormatError: ``data`` is not a pickle, is truncated or damaged, or asks for an
            array larger than :data:`MAX_ARRAY_BYTES` (the message names ``source``).
    """
    try:
        return _convert(_RestrictedUnpickler(io.BytesIO(data), source).load())
    except FitonError as exc:
        if source in str(exc):
            raise
        raise type(exc)(f"{source}: {exc}") from exc
    except _NOT_A_PICKLE as exc:
        raise ModelFormatError(
            f"{source}: not a model file: it cannot be read as a pickle ({type(exc).__name__}: {exc}); "
            f"expected {EXPECTED_MODEL_FILES}: check the path, or download the file again"
        ) from exc


def safe_load_pickle(path: str | Path) -> Any:
    """Unpickle the file at ``path`` with the allow-list above.

    Raises:
        UnsafePickleError: the pickle names a global outside the allow-list.
        ModelFormatError: see :func:`safe_loads_pickle`.
    """
    path = Path(path)
    return safe_loads_pickle(path.read_bytes(), str(path))
