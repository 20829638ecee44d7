"""``fiton avatar``: write an avatar asset (layered UsdSkel stage) from model parameters."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from ..errors import InputError
from ._args import add_force, float_list, key_values, phenotype_values, resolve_phenotype, subcommand

log = logging.getLogger(__name__)

HELP = "write an avatar asset (UsdSkel stage, materials, clips) from body-model parameters"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "avatar", HELP)
    p.add_argument("--model", default="open-body", help="body model name or official model file")
    p.add_argument("--shape", type=float_list, metavar="V1,V2,…", help="shape coefficients (σ units)")
    p.add_argument("--phenotype", type=phenotype_values, metavar="NAME=VALUE,…",
                   help="MakeHuman phenotype (open-body): values in [0, 1], height as 1.82m or 182cm, "
                        "age as 35y; added to --shape")
    p.add_argument("--head", metavar="MODEL",
                   help="stitch a separate head onto the body: open-head or a FLAME-layout file "
                        "(default: the body's own head)")
    p.add_argument("--head-identity", type=float_list, metavar="V1,V2,…",
                   help="identity coefficients of the head (σ units)")
    p.add_argument("--expression", type=key_values, metavar="NAME=VALUE,…",
                   help="ARKit expression weights the clips hold, e.g. jawOpen=0.3 (needs --head)")
    p.add_argument("--align", choices=("procrustes", "paper"), default="procrustes",
                   help="head alignment: closed-form similarity, or the paper's iterative method")
    p.add_argument("--allow-scale", action="store_true",
                   help="accept neck loops whose sizes differ by more than 30 %% (the head is scaled)")
    p.add_argument("--name", required=True, help="asset name: the default prim and NAME.usda")
    p.add_argument("--out", help="asset folder (default: avatars/NAME/)")
    add_force(p, "the --out folder")
    p.add_argument("--skin-tone", type=float_list, metavar="R,G,B", default=None,
                   help="sRGB skin tone of the texture, each in [0, 1] (default: a medium tone)")
    p.add_argument("--texture-size", type=int, default=1024, help="skin texture size in pixels")
    p.add_argument("--seed", type=int, default=0, help="seed of the texture noise")
    return p


def run(args: argparse.Namespace) -> int:
    from ..assemble import assemble_avatar, body_avatar
    from ..assemble.texture import DEFAULT_SKIN_TONE
    from ..models import BodyModel, load
    from .._atomic import check_output_folder
    from ..usd import write_avatar
    from ..usd.outputs import avatar_folder_kind

    model = load(args.model)
    if not isinstance(model, BodyModel):
        raise InputError(f"--model {args.model!r} is a {model.kind} model; fiton avatar needs a body model")
    phenotype = resolve_phenotype(model, args.phenotype) if args.phenotype else None
    tone = tuple(DEFAULT_SKIN_TONE) if args.skin_tone is None else tuple(float(v) for v in args.skin_tone)
    if len(tone) != 3 or not all(0 <= v <= 1 for v in tone):
        raise InputError(f"--skin-tone {args.skin_tone!r}: give three values in [0, 1], e.g. 0.78,0.57,0.47")
    if not 16 <= args.texture_size <= 8192:
        raise InputError(f"--texture-size {args.texture_size}: give 16 to 8192 pixels")
    out = Path(args.out) if args.out else Path("avatars") / args.name
    check_output_folder(out, "avatar", force=args.force, recognise=avatar_folder_kind)  # before any work
    t0 = time.perf_counter()
    if args.head is None:
        if args.head_identity is not None or args.expression is not None:
            raise InputError("--head-identity and --expression need --head (e.g. --head open-head)")
        avatar = body_avatar(model, name=args.name, shape=args.shape, phenotype=phenotype,
                             skin_tone=tone, texture_size=args.texture_size, seed=args.seed)
    else:
        from ..models import HeadModel

        head = load(args.head)
        if not isinstance(head, HeadModel):
            raise InputError(f"--head {args.head!r} is a {head.kind} model; give a head model (open-head, FLAME)")
        avatar = assemble_avatar(model, head, name=args.name, shape=args.shape, phenotype=phenotype,
                                 identity=args.head_identity, expression=args.expression, align=args.align,
                                 allow_scale=args.allow_scale, skin_tone=tone, texture_size=args.texture_size,
                                 seed=args.seed)
    root = write_avatar(avatar, out, force=args.force)
    skin = avatar.parts[0]  # the skin: the body's, or the stitched body and head
    height = float(skin.points[:, 1].max() - skin.points[:, 1].min())
    print(f"wrote {root} ({len(skin.points)} points, {len(avatar.joint_names)} joints, "
          f"clips {', '.join(avatar.clips)}, height {height:.3f} m) in {time.perf_counter() - t0:.2f} s")
    return 0
