"""Re-write every catalogue garment asset with the current writer, nothing re-draped or retrained.

Each garment is read (``read_garment``: mesh, UVs, panels, fabric, regression, the
learned correction), written back in place by ``write_garment`` (today: ``<id>.usda``
over the crate ``<id>.data.usdc``), read again and compared with what was read
first: points, triangles, UVs, panels, attachments, the correction and its record
exactly (they are stored as float32 and the correction already at 0.1 mm, so a
re-write reproduces them bit for bit), fabric, regression and metadata equal.
Exits 1 when any garment does not round-trip (its old asset is then already
replaced: restore it from git).

Usage: python tools/rewrite_catalog.py [--catalog DIR] [--only ID ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pxr import Sdf  # noqa: E402

from fiton_usd.usd.garment import catalog_dir, get_garment, list_garments, read_garment, write_garment  # noqa: E402

log = logging.getLogger("rewrite_catalog")


def differences(before, after) -> list[str]:
    """What differs between two :class:`~fiton_usd.garments.Garment` (empty: equal)."""
    out = []
    a, b = before.mesh, after.mesh
    for name in ("points", "triangles", "rest_xy", "face_panel"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            out.append(f"mesh.{name}")
    if a.panel_names != b.panel_names:
        out.append("mesh.panel_names")
    if sorted(a.attachments) != sorted(b.attachments) or any(
            not np.array_equal(a.attachments[k], b.attachments[k]) for k in a.attachments):
        out.append("mesh.attachments")
    for name in ("info", "fabric", "template", "resolution_cm"):
        if getattr(before, name) != getattr(after, name):
            out.append(name)
    if Path(before.pattern or "").resolve() != Path(after.pattern or "").resolve():
        out.append("pattern")
    if repr(before.regression) != repr(after.regression):
        out.append("regression")
    ca, cb = before.correction, after.correction
    if (ca is None) != (cb is None):
        out.append("correction")
    elif ca is not None:
        if not np.array_equal(ca.coef, cb.coef):
            out.append("correction.coef")
        for field in dataclasses.fields(ca):
            if field.name != "coef" and repr(getattr(ca, field.name)) != repr(getattr(cb, field.name)):
                out.append(f"correction.{field.name}")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--catalog", type=Path, default=None, help="catalogue folder (default: catalog/)")
    parser.add_argument("--only", nargs="*", default=None, help="garment ids (default: all)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    catalog = args.catalog or catalog_dir()
    ids = args.only or [info.id for info in list_garments(catalog)]
    failed = []
    for gid in ids:
        before, path = get_garment(gid, catalog)
        size_before = sum(p.stat().st_size for p in path.parent.glob(f"{gid}.usd[ac]"))
        written = write_garment(before, path.parent, force=True)
        for layer_path in path.parent.glob(f"{gid}*.usd[ac]"):  # read the new files, not cached layers
            layer = Sdf.Layer.Find(str(layer_path))
            if layer is not None:
                layer.Reload(force=True)
        after = read_garment(written)
        diff = differences(before, after)
        size_after = sum(p.stat().st_size for p in path.parent.glob(f"{gid}*.usd[ac]"))
        log.info("%-11s %6.2f MB -> %6.2f MB  %s", gid, size_before / 2**20, size_after / 2**20,
                 "round-trips equal" if not diff else "DIFFERS: " + ", ".join(diff))
        if diff:
            failed.append(gid)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
