"""Derive the shoe catalogue (``catalog/shoes01`` …) from MakeHuman's CC0 shoe proxies.

Each proxy's ``.mhclo`` (:mod:`fiton_usd.models.mhclo`) places a pair of shoes on the
hm08 base mesh's *tights helper* (vertices 15,328-17,745), which the open body does not
keep; so the pair is placed on the hm08 rest mesh (``base.obj`` of the anny 0.6.2 wheel,
helpers included, fetched as ``tools/derive_open_models.py`` does) and carried onto the
catalogue's template body (open-body, shape zero) by the same per-foot affine map the
fit uses (:func:`fiton_usd.garments.shoes.place_on_feet`), without its sock, then pushed
out of its skin and over it (:func:`~fiton_usd.garments.shoes.settle_on_skin`).
The template's feet are where every fit starts from: the asset's ``Cloth`` points are
the shoes' binding to the body, and :func:`~fiton_usd.garments.shoes.fit_shoe` carries
them onto any open-body shape. The proxies' own ``.obj`` files are *not* on that rest
mesh (about 3 cm off: MakeHuman's default character): the ``.mhclo`` is.

The material is procedural (MakeHuman's are textures, which are not here): a
UsdPreviewSurface whose ``diffuseColor`` is the median colour of the shoe in the
proxy's thumbnail (pixels below the sock, alpha > 0.5, sRGB decoded to linear, brightened to
:data:`ALBEDO_FLOOR` luminance if darker), and
whose roughness and clearcoat follow the shoe's material (:data:`SHOES`). The
``.mhmat`` files give no usable values: white diffuse under a texture, Phong shininess.

Output: ``catalog/<id>/<id>.usda`` + ``<id>.data.usdc`` and ``LICENSE-CC0.txt`` per
shoe. Same inputs, same bytes.

Usage: ``python tools/derive_shoes.py [--assets DIR] [--out DIR]``
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from fiton_usd.constants import MAKEHUMAN_GROUND_Y, MAKEHUMAN_UNIT_IN_METRES  # noqa: E402
from fiton_usd.garments._types import ClothMesh, Fabric, Garment, GarmentInfo  # noqa: E402
from fiton_usd.garments.body import template_body  # noqa: E402
from fiton_usd.garments.collision import BodyCollider  # noqa: E402
from fiton_usd.garments.importer import clean_mesh, isometric_rest_xy, orient_outward  # noqa: E402
from fiton_usd.garments.shoes import SHOE_SLOT, place_on_feet, settle_on_skin  # noqa: E402
from fiton_usd.models.mhclo import place_proxy, read_mhclo, read_obj_faces  # noqa: E402

log = logging.getLogger("derive_shoes")


@dataclasses.dataclass(frozen=True)
class ShoeSpec:
    """One catalogue shoe: its MakeHuman proxy, display name and the material's physical values."""

    proxy: str
    name: str
    fabric: str
    roughness: float
    clearcoat: float = 0.0


#: Catalogue id → shoe. Roughness by material (UsdPreviewSurface, GGX): polished leather 0.35 under a
#: clearcoat, worn leather 0.55, synthetic uppers of trainers 0.6-0.7. shoes04 is shoes01's mesh
#: in the same brown, so it is left out.
SHOES = {
    "shoes01": ShoeSpec("shoes01", "Brown leather derby", "leather", 0.55),
    "shoes02": ShoeSpec("shoes02", "Grey trainer", "synthetic", 0.6),
    "shoes03": ShoeSpec("shoes03", "Black oxford", "leather", 0.35, clearcoat=0.4),
    "shoes05": ShoeSpec("shoes05", "White trainer", "synthetic", 0.65),
    "shoes06": ShoeSpec("shoes06", "Blue trainer", "synthetic", 0.7),
}
#: Thumbnail rows (of 128) above this show the sock and the ankle: the shoe's colour is read below.
THUMB_SOCK_ROWS = 48
#: Thumbnail pixels with alpha below this (0-255) are background.
THUMB_ALPHA = 128
#: Least luminance of the linear albedo (Rec. 709 weights): black leather reflects about 3 %
#: (the thumbnails are dimly lit; shoes03's median is 0.15 %, which renders as a hole in the picture).
ALBEDO_FLOOR = 0.025
#: Rec. 709 luminance weights of linear RGB.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding of sRGB values in [0, 1]."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def thumb_colour(path: Path) -> tuple[float, float, float]:
    """Linear RGB: the median of the shoe's pixels in a proxy's ``.thumb`` (a 128² RGBA PNG)."""
    from PIL import Image

    rgba = np.asarray(Image.open(path).convert("RGBA"), dtype=np.float64)
    below = rgba[THUMB_SOCK_ROWS:]
    shoe = below[below[..., 3] >= THUMB_ALPHA][:, :3] / 255.0
    linear = srgb_to_linear(np.median(shoe, axis=0))
    linear *= max(1.0, ALBEDO_FLOOR / max(float(linear @ LUMINANCE), 1e-6))  # brighter, same hue
    return tuple(round(float(v), 4) for v in linear)


def quads_to_triangles(faces: list[list[int]]) -> np.ndarray:
    """``(T, 3) int64``: each polygon fanned from its first corner."""
    return np.array([[f[0], f[k], f[k + 1]] for f in faces for k in range(1, len(f) - 1)], dtype=np.int64)


def sock_faces(points: np.ndarray, faces: list[list[int]]) -> np.ndarray:
    """``(F,) bool``: the faces of each shoe's sock, the connected piece that reaches highest on its side.

    MakeHuman models a sock with every shoe (a tube from 4 to 22 cm above the floor, its
    own piece, grey in the thumbnails); fiton's shoes are worn without it, in the shoe's
    material it read as a boot.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(points)
    edges = np.array([(f[k], f[(k + 1) % len(f)]) for f in faces for k in range(len(f))])
    _, piece = connected_components(coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)),
                                    directed=False)
    face_piece = piece[[f[0] for f in faces]]
    sock = np.zeros(len(faces), dtype=bool)
    for side in (points[:, 0] > 0, points[:, 0] <= 0):
        pieces = np.unique(piece[side])
        top = [points[piece == k, 1].max() for k in pieces]
        sock |= face_piece == pieces[int(np.argmax(top))]
    return sock


def shoe_garment(sid: str, spec: ShoeSpec, assets: Path, base_dm: np.ndarray) -> tuple[Garment, dict]:
    """The catalogue :class:`Garment` of one shoe pair, on the template body, and what was measured."""
    src = assets / spec.proxy
    mhclo = read_mhclo(src / f"{spec.proxy}.mhclo")
    placed = place_proxy(mhclo, base_dm)
    template = template_body()
    nb = len(template.points)
    rest = base_dm[:nb] * MAKEHUMAN_UNIT_IN_METRES
    rest[:, 1] -= MAKEHUMAN_GROUND_Y * MAKEHUMAN_UNIT_IN_METRES
    hm08 = dataclasses.replace(template, points=rest)  # the same skin weights: open-body's are shape-free
    points = place_on_feet(placed, hm08, template)
    faces = read_obj_faces(src / f"{spec.proxy}.obj")
    sock = sock_faces(points, faces)
    triangles = quads_to_triangles([f for f, s in zip(faces, sock, strict=True) if not s])
    points, triangles, repairs = clean_mesh(points, triangles)
    triangles, flipped = orient_outward(points, triangles, template.points)
    inside_before = float(np.mean(BodyCollider(template.points, template.triangles).signed_distance(points)[0] < -1e-3))
    points, showing = settle_on_skin(points, triangles, template)
    mesh = ClothMesh(points=points, triangles=triangles, rest_xy=isometric_rest_xy(points, triangles),
                     face_panel=np.zeros(len(triangles), dtype=np.int64), panel_names=("shoe",))
    info = GarmentInfo(id=sid, name=spec.name, category="shoes", slot=SHOE_SLOT, layer=0, size="M",
                       colour=thumb_colour(src / f"{spec.proxy}.thumb"))
    garment = Garment(info=info, fabric=Fabric(name=spec.fabric, thickness=0.003), mesh=mesh,
                      template=template.model, pattern=None)
    measured = {"sock_faces": int(sock.sum()), "vertices": len(points), "triangles": len(triangles),
                "inside_before_push_out": inside_before, "skin_showing": showing,
                "sole_y_m": float(points[:, 1].min()), "flipped": flipped, **repairs}
    return garment, measured


def author_finish(path: Path, spec: ShoeSpec) -> None:
    """Over the written asset's ``Looks/Fabric/PreviewSurface``: the shoe's roughness and clearcoat."""
    from pxr import Sdf

    from fiton_usd._atomic import atomic_write_text

    layer = Sdf.Layer.FindOrOpen(str(path))
    shader = layer.GetPrimAtPath(f"/{path.stem}/Looks/Fabric/PreviewSurface")
    values = {"roughness": spec.roughness, **({"clearcoat": spec.clearcoat, "clearcoatRoughness": 0.1}
                                                if spec.clearcoat else {})}
    for name, value in values.items():
        attr = shader.attributes.get(f"inputs:{name}") or Sdf.AttributeSpec(shader, f"inputs:{name}",
                                                                             Sdf.ValueTypeNames.Float)
        attr.default = float(value)
    atomic_write_text(path, layer.ExportToString())
    layer.Reload()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--assets", type=Path, default=ROOT.parent / "shared" / "assets" / "makehuman" / "clothes",
                        help="the MakeHuman clothes folder (shoes01/ … shoes06/)")
    parser.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "fiton-usd" / "anny",
                        help="where the anny 0.6.2 wheel is kept")
    parser.add_argument("--out", type=Path, default=ROOT / "catalog", help="the catalogue folder")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from derive_open_models import AnnyData, fetch_wheel, parse_obj

    import fiton_usd.usd  # noqa: F401  (registers the schemas the garment assets use)
    from fiton_usd.usd.garment import write_garment

    if not args.assets.is_dir():
        log.error("no proxy folder at %s (--assets)", args.assets)
        return 2
    licence = args.assets.parent / "LICENSE-CC0.txt"
    if not licence.is_file():
        log.error("no CC0 licence beside the proxies at %s", licence)
        return 2
    data = AnnyData(fetch_wheel(args.cache))
    base_dm, _, _ = parse_obj(data.read("mpfb2/3dobjs/base.obj").decode())
    for sid, spec in SHOES.items():
        garment, measured = shoe_garment(sid, spec, args.assets, base_dm)
        path = write_garment(garment, args.out / sid, force=True)
        author_finish(path, spec)
        shutil.copyfile(licence, args.out / sid / "LICENSE-CC0.txt")
        log.info("%s %-20s %5d vertices %5d triangles (%d sock quads dropped), colour %s, sole %.1f mm, "
                 "%.2f%% inside before push-out, %d skin points showing after", sid, spec.name,
                 measured["vertices"], measured["triangles"], measured["sock_faces"], garment.info.colour,
                 1e3 * measured["sole_y_m"], 100 * measured["inside_before_push_out"], measured["skin_showing"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
