"""The fiton-usd exception family: every error a user can cause is one of these."""

from __future__ import annotations

__all__ = [
    "FitonError",
    "InputError",
    "ModelError",
    "ModelFormatError",
    "UnsafePickleError",
    "ShapeError",
    "MissingDependencyError",
    "RunFailedError",
    "NoPersonError",
]


class FitonError(Exception):
    """Base of every error fiton-usd raises on purpose.

    Messages name the input, say what is wrong with it and what to do about it.
    The CLI maps this family to exit code 2 (bad input) unless a subclass says
    otherwise.
    """

    exit_code = 2


class InputError(FitonError, ValueError):
    """An argument or a file given by the user is unusable."""


class ModelError(InputError):
    """A model name or model file cannot be resolved."""


class ModelFormatError(ModelError):
    """A file was read but does not hold a model of a known layout."""


class UnsafePickleError(ModelFormatError):
    """A pickle asked for a global outside the allow-list; nothing was executed."""


class ShapeError(InputError):
    """An array argument has the wrong shape."""


class MissingDependencyError(FitonError, ImportError):
    """An optional dependency is not installed; the message names the extra."""


class RunFailedError(FitonError):
    """The input was fine but the run could not produce a result (CLI exit code 1)."""

    exit_code = 1


class NoPersonError(RunFailedError):
    """No person was found in the photo."""
