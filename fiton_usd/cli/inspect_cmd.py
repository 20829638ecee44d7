"""``fiton inspect``: what a TD would look at in usdview, printed (usd-core ships no usdview)."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from ._args import subcommand, variant_selection

log = logging.getLogger(__name__)

HELP = "summarise a stage: prims, kinds, variants, skeleton, meshes, materials, clips, build layers"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subcommand(sub, "inspect", HELP)
    p.add_argument("stage", metavar="STAGE", help="the stage to inspect")
    p.add_argument("--history", action="store_true", help="list the build layers with their figures")
    p.add_argument("--variant", type=variant_selection, action="append", default=[], metavar="SET=VALUE",
                   help="select a variant on the default prim first, in the session layer (repeatable)")
    p.add_argument("--json", action="store_true", help="print JSON for machines")
    return p


def _text(info: dict) -> None:
    print(f"stage        {info['stage']}")
    print(f"defaultPrim  {info['defaultPrim']}   upAxis {info['upAxis']}   metersPerUnit {info['metersPerUnit']}")
    if info["timeRange"]:
        print(f"time         {info['timeRange'][0]:g}-{info['timeRange'][1]:g} at {info['timeCodesPerSecond']:g} tc/s")
    if "avatar" in info:
        a = info["avatar"]
        print(f"avatar       model {a.get('bodyModel')!r}, {len(a.get('shape') or [])} shape coefficients, "
              f"source {a.get('source')!r}, fiton-usd {a.get('toolVersion')}")
    print("\nprims")
    for p in info["prims"]:
        extra = []
        if "kind" in p:
            extra.append(f"kind={p['kind']}")
        if "apiSchemas" in p:
            extra.append("+" + ",".join(p["apiSchemas"]))
        for name, vs in p.get("variantSets", {}).items():
            extra.append(f"{{{name}={vs['selection']} of {'|'.join(vs['variants'])}}}")
        print(f"  {'  ' * (p['depth'] - 1)}{p['path'].rsplit('/', 1)[-1]} ({p['type'] or 'over'}) {' '.join(extra)}")
    for s in info["skeletons"]:
        print(f"\nskeleton     {s['path']}: {s['joints']} joints, roots {s['roots']}, "
              f"animation {s['animationSource']}")
    print("\nmeshes")
    for m in info["meshes"]:
        skin = m.get("skinning")
        skin_text = f", skinned ({skin['interpolation']}, {skin['elementSize']} influences)" if skin else ""
        shapes = f", {m['blendShapes']} blend shapes" if m.get("blendShapes") else ""
        print(f"  {m['path']}: {m['points']} points, {m['faces']} faces{skin_text}{shapes}, "
              f"material {m.get('material')}")
    print("\nmaterials")
    for mat in info["materials"]:
        print(f"  {mat['path']} ({mat['surface']})")
        for t in mat["textures"]:
            state = "ok" if t["resolved"] else "MISSING"
            print(f"    texture @{t['file']}@ {state}")
    print("\nclips")
    for c in info["clips"]:
        rng = f"{c['timeRange'][0]:g}-{c['timeRange'][1]:g}" if c["timeRange"] else "static"
        print(f"  {c['path']}: {c['joints']} joints, {c['frames']} frame(s), {rng}")
    if "history" in info:
        print("\nbuild layers (strongest first)")
        for h in info["history"]:
            figures = json.dumps(h["figures"], sort_keys=True) if h["figures"] else ""
            print(f"  {h['step'] or '-':10s} {h['layer']}{' (muted)' if h['muted'] else ''}  {figures}")


def run(args: argparse.Namespace) -> int:
    from ..usd.inspect import inspect_stage
    from ..usd.validate import open_stage

    if args.variant:
        from ..usd.stage import prepare_stage  # opens and selects in the session layer

        stage = prepare_stage(args.stage, variants=dict(args.variant))
    else:
        stage = open_stage(args.stage)
    info = inspect_stage(stage, history=args.history)
    if args.json:
        json.dump(info, sys.stdout, indent=2, default=str)
        sys.stdout.write("\n")
    else:
        _text(info)
    return 0
