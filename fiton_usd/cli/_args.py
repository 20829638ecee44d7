"""Parsers for the value syntaxes the subcommands share (``--shape``, ``--phenotype``)."""

from __future__ import annotations

import argparse
import logging

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["float_list", "key_values"]


def float_list(text: str) -> np.ndarray:
    """``"0.5,-1,2"`` → ``array([0.5, -1., 2.])`` (argparse type)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers (e.g. 0.5,-1,2)"
        ) from None
    if not values or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"{text!r}: give finite numbers, e.g. 0.5,-1,2")
    return np.array(values)


def key_values(text: str) -> dict[str, float]:
    """``"gender=0.3,age=0.5"`` → ``{"gender": 0.3, "age": 0.5}`` (argparse type)."""
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[key.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{item!r} in {text!r} is not NAME=NUMBER (e.g. gender=0.3,weight=0.6)"
            ) from None
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}: give NAME=NUMBER pairs, e.g. gender=0.3")
    return out
