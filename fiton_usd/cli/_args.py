"""Parsers for the value syntaxes the subcommands share (``--shape``, ``--phenotype``)."""

from __future__ import annotations

import argparse
import logging
import re

import numpy as np

log = logging.getLogger(__name__)

__all__ = [
    "add_observation_inputs",
    "subcommand", "image_size", "variant_selection", "float_list", "key_values",
    "phenotype_values", "resolve_phenotype",
]


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` that shows each option's default, unless it is None or the help already says it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is None or "default" in text or action.default is argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


def subcommand(sub: argparse._SubParsersAction, name: str, summary: str) -> argparse.ArgumentParser:
    """A subcommand parser whose ``--help`` shows every default."""
    return sub.add_parser(name, help=summary, description=summary + ".", formatter_class=DefaultsFormatter)


def add_observation_inputs(p: argparse.ArgumentParser) -> None:
    """The options that stand in for the detector: ``--keypoints``, ``--mask``, ``--person``."""
    p.add_argument("--keypoints", metavar="FILE", help="OpenPose or COCO keypoint JSON instead of the detector")
    p.add_argument("--mask", metavar="FILE", help="person mask image instead of the detector's")
    p.add_argument("--person", type=int, help="which person of a --keypoints file (default: the largest)")


def image_size(text: str) -> tuple[int, int]:
    """``"512x384"`` or ``"512"`` → ``(width, height)`` (argparse type)."""
    m = re.fullmatch(r"(\d+)(?:x(\d+))?", text)
    if not m:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size; give WIDTHxHEIGHT or one number, e.g. 512x512")
    w = int(m.group(1))
    return w, int(m.group(2) or w)


def variant_selection(text: str) -> tuple[str, str]:
    """``"upper=tshirt"`` → ``("upper", "tshirt")`` (argparse type)."""
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"{text!r} is not SET=VALUE, e.g. --variant upper=tshirt")
    return name, value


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


def phenotype_values(text: str) -> dict[str, str]:
    """``"gender=0.3,height=1.82m,age=35y"`` → raw values, checked for shape (argparse type).

    Values are numbers in [0, 1]; ``height`` may be given in metres (``1.82m``)
    or centimetres (``182cm``), ``age`` in years (``35y``). They are resolved
    against the model by :func:`resolve_phenotype`.
    """
    out: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or not value.strip():
            raise argparse.ArgumentTypeError(
                f"{item!r} in {text!r} is not NAME=VALUE (e.g. gender=0.3,height=1.82m,age=35y)"
            )
        out[key.strip()] = value.strip()
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}: give NAME=VALUE pairs, e.g. gender=0.3")
    return out


def resolve_phenotype(model, raw: dict[str, str]) -> dict[str, float]:
    """Phenotype values in MakeHuman's [0, 1] units from :func:`phenotype_values` output."""
    from ..errors import InputError
    from ..models.phenotype import age_from_years

    values: dict[str, float] = {}
    height_m = None
    for key, text in raw.items():
        try:
            if key == "height" and text.endswith("cm"):
                height_m = float(text[:-2]) / 100.0
            elif key == "height" and text.endswith("m"):
                height_m = float(text[:-1])
            elif key == "age" and text.endswith("y"):
                values[key] = float(age_from_years(float(text[:-1])))
            else:
                values[key] = float(text)
        except ValueError:
            raise InputError(
                f"--phenotype {key}={text!r} is not a number (heights take 1.82m or 182cm, ages 35y)"
            ) from None
    from ..models.phenotype import phenotype_vector

    phenotype_vector(values)  # names and ranges, with the valid choices in the error
    if height_m is not None:
        values = model.phenotype_for_height(height_m, values)
    return values


def add_force(p: argparse.ArgumentParser, what: str = "the output") -> None:
    """``--force``: replace what is at the output path even when fiton did not write it."""
    p.add_argument("--force", action="store_true",
                   help=f"replace {what} even when fiton did not write what is there (an output fiton wrote "
                        "of the same kind is replaced without it; inputs never are)")
