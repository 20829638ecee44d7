"""``fiton mesh``: write a model's mesh for given shape, phenotype and pose as OBJ or PLY."""

from __future__ import annotations

import argparse
import logging

import numpy as np

from ..errors import InputError
from ._args import (
    EXPRESSION_RANGE_HELP,
    SHAPE_RANGE_HELP,
    add_force,
    float_list,
    key_values,
    lazy_help,
    phenotype_help,
    phenotype_values,
    resolve_phenotype,
    subcommand,
    warn_outside_trained_range,
)

log = logging.getLogger(__name__)

HELP = "write a model's mesh (shape or phenotype applied, rest pose) as OBJ or PLY"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "mesh", HELP)
    p.add_argument("--model", default="open-body", help="model name or official model file")
    p.add_argument("--shape", type=float_list, metavar="V1,V2,…",
                   help="shape (head: identity) coefficients, in standard deviations; " + SHAPE_RANGE_HELP)
    lazy_help(p.add_argument("--phenotype", type=phenotype_values, metavar="NAME=VALUE,…"), phenotype_help)
    p.add_argument("--expression", type=key_values, metavar="NAME=VALUE,…",
                   help="expression units of a head model, e.g. jawOpen=0.4; " + EXPRESSION_RANGE_HELP)
    p.add_argument("--out", required=True, help="output file (.obj or .ply)")
    add_force(p, "the --out file")
    return p


def run(args: argparse.Namespace) -> int:
    from ..export import write_mesh
    from ..models import BodyModel, load

    model = load(args.model)
    shape = np.zeros(model.num_shape)
    if args.shape is not None:
        if len(args.shape) > model.num_shape:
            raise InputError(
                f"--shape has {len(args.shape)} values; {model.name} has {model.num_shape}"
            )
        shape[: len(args.shape)] = args.shape
        warn_outside_trained_range("--shape", args.shape, *model.shape_range(), model_name=model.name)
    if args.phenotype is not None:
        if not isinstance(model, BodyModel):
            raise InputError(f"--phenotype needs a body model; {model.name} is a {model.kind} model")
        shape = shape + model.phenotype_to_shape(resolve_phenotype(model, args.phenotype))
    expression = None
    if args.expression is not None:
        names = list(model.expression_names)
        unknown = sorted(set(args.expression) - set(names))
        if unknown:
            raise InputError(
                f"--expression: unknown unit(s) {unknown} for {model.name}; valid: "
                + (", ".join(names) if names else "none (the model has no named expressions)")
            )
        expression = np.zeros(len(names))
        for k, v in args.expression.items():
            expression[names.index(k)] = v
        lo, hi = model.expression_range()
        keys = [names.index(k) for k in args.expression]
        warn_outside_trained_range("--expression", list(args.expression.values()), lo[keys], hi[keys],
                                   labels=list(args.expression), unit="", model_name=model.name)
    out = model.forward(shape=shape, expression=expression)
    comment = f"{model.name}, metres, Y up, facing +Z\nlicence: {model.licence}"
    write_mesh(args.out, out.vertices, model.polygons, uv=model.uv,
               face_uv_indices=model.face_uv_indices, comment=comment, force=args.force, flag="--out")
    height = float(np.ptp(out.vertices[:, 1]))
    print(f"wrote {args.out}: {model.num_vertices} vertices, {len(model.polygons)} faces, "
          f"height {height:.3f} m")
    return 0
