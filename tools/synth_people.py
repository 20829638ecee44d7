"""Seeded synthetic people with ground truth, rendered as photos: the cases tools/eval_photo.py scores.

Two sets:

- **dressed** (:func:`dressed_case`): open-body bodies drawn from MakeHuman's
  phenotype (both sexes, ages 18–70 years, BMI 18–35 by rejection sampling of
  weight, muscle, height and proportions), skin tones across the Fitzpatrick
  range (:data:`FITZPATRICK_SRGB`), the personalised open head (a random identity;
  mouth closed in most cases, open or smiling in some), catalogue garments fitted
  as ``fiton dress`` fits them (:func:`fiton_usd.garments.fit.fit_garment`, inner
  layers first) in random fabric colours, a mild standing pose (the ``photo``
  clip), a camera held 0.8–1.8 m over the floor and pitched within ±15°, phone
  and camera focal lengths (in EXIF as a phone writes it), varied area lights,
  sun, walls and floors, and a camera-like auto-exposure with a random bias of
  ±0.7 EV, and hair (:func:`draw_hair`: every catalogue style over each sex's
  cases, some men bald, colours from black to blond, red and grey, as the
  ``hair`` BSDF's melanin) with the catalogue's brows and lashes. The photo is a
  JPEG.
- **naked** (:func:`naked_case`): the set the evaluation always had — random
  shape coefficients, untextured skin tones, the studio rig and the orbit camera.

Every case is a folder under the cache, keyed by set, seed, index and
:data:`GENERATOR_VERSIONS` (bump a set's when a change alters its photos); a folder
with its ``truth.json`` is complete and reused. ``truth.json`` records what the
scores compare against: phenotype, sex, age, height, weight, volume, BMI, shape
coefficients, pose, lean, skin tone, head identity, expression, outfit, camera
(OpenCV intrinsics and extrinsics, pitch, height over the floor, 35 mm focal
length), lights and hair (style, classes, melanin, display colour).

Usage (to look at cases): python tools/synth_people.py [--cases N] [--seed S] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fiton_usd.assemble import Clip  # noqa: E402
from fiton_usd.assemble.clips import arm_pose  # noqa: E402
from fiton_usd.errors import InputError  # noqa: E402
from fiton_usd.fit.person import BODY_DENSITY_KG_M3, mesh_volume, upright_lean_deg  # noqa: E402
from fiton_usd.models.phenotype import PHENOTYPE_NAMES, age_from_years  # noqa: E402

#: Bump when a change alters the rendered cases of a set: the cache keys on it. Dressed version 2:
#: the people carry hair (:func:`draw_hair`); everything else is version 1's draw.
GENERATOR_VERSIONS = {"dressed": 2, "naked": 1}
#: The dressed draw's stream: version 1's, so a case's body, outfit, camera and light stay as they were.
DRESSED_STREAM = 1
#: Default cache of rendered cases (not committed).
CACHE = ROOT / "renders" / "eval" / "cache"

#: sRGB skin albedos per Fitzpatrick type. Chosen so their individual typology angles
#: (ITA° = atan((L* − 50) / b*), Chardon et al. 1991) fall in the six ITA classes that
#: dermatology maps onto types I–VI: very light > 55°, light 41–55°, intermediate 28–41°,
#: tan 10–28°, brown −30–10°, dark < −30° (tests/test_eval_photo.py checks the angles).
FITZPATRICK_SRGB = {
    "I": (0.89, 0.78, 0.70),  # L* 82, b* 14: ITA 67°
    "II": (0.81, 0.66, 0.55),  # L* 72, b* 20: ITA 48°
    "III": (0.73, 0.56, 0.46),  # L* 63, b* 20: ITA 33°
    "IV": (0.65, 0.48, 0.40),  # L* 55, b* 18: ITA 16°
    "V": (0.54, 0.38, 0.30),  # L* 45, b* 19: ITA −16°
    "VI": (0.37, 0.26, 0.21),  # L* 31, b* 13: ITA −57°
}
#: Outfits (catalogue garment ids), with how often each is drawn for a woman and for a man.
OUTFITS = (
    (("tshirt", "trousers"), 3, 4),
    (("longsleeve", "trousers"), 2, 3),
    (("tshirt", "shorts"), 1, 2),
    (("longsleeve", "shorts"), 1, 1),
    (("tshirt", "trousers", "jacket"), 2, 3),
    (("longsleeve", "trousers", "jacket"), 1, 2),
    (("tshirt", "skirt"), 2, 0),
    (("longsleeve", "skirt"), 1, 0),
    (("dress",), 3, 0),
    (("dress", "jacket"), 1, 0),
)
#: Fabric colours, sRGB: denim, black, white, greys, navy, olive, khaki, burgundy, mustard, teal, pink, rust.
FABRICS = ((0.24, 0.33, 0.48), (0.07, 0.07, 0.08), (0.90, 0.90, 0.88), (0.45, 0.46, 0.47), (0.65, 0.65, 0.63),
           (0.12, 0.15, 0.30), (0.33, 0.36, 0.22), (0.70, 0.62, 0.45), (0.45, 0.10, 0.15), (0.80, 0.60, 0.15),
           (0.10, 0.42, 0.45), (0.88, 0.62, 0.68), (0.62, 0.30, 0.16), (0.75, 0.12, 0.12), (0.25, 0.50, 0.30))
#: 35 mm-equivalent focal lengths: phones' main (24–28 mm) and 2× cameras (48–52 mm), a 35 mm, an 85 mm.
FOCALS_35MM = (24.0, 26.0, 28.0, 35.0, 48.0, 52.0, 85.0)
#: Share of photos whose EXIF gives the focal length (messaging apps and screenshots drop it).
EXIF_SHARE = 0.8
#: Photo size (width, height) in pixels: portrait, as people photograph a standing person.
PHOTO_SIZES = ((512, 768), (576, 768), (600, 800))


# ------------------------------------------------------------------------------------------ bodies
def body_figures(model, shape: np.ndarray) -> dict:
    """Height (m, soles to crown, rest pose), volume (m³), mass (kg) and BMI of a body."""
    rest = model.forward(shape=shape, dtype=np.float64).vertices
    height = float(np.ptp(rest[:, 1]))
    volume = mesh_volume(rest, model.faces)
    mass = BODY_DENSITY_KG_M3 * volume
    return {"height_m": height, "volume_m3": volume, "weight_kg": mass, "bmi": mass / height ** 2}


#: Adult stature, metres: mean and standard deviation per sex (NCD-RisC 2016, world means of 18-year-olds
#: born 1996: women 1.59–1.65 m, men 1.71–1.78 m across regions; σ about 0.07 m within a population).
STATURE_M = {"female": (1.63, 0.07), "male": (1.76, 0.075)}


def _solve(f, target: float, lo: float = 0.0, hi: float = 1.0, steps: int = 14) -> float:
    """The ``x`` in ``[lo, hi]`` where increasing ``f(x)`` is nearest ``target`` (bisection; clamped at the ends)."""
    if f(lo) >= target:
        return lo
    if f(hi) <= target:
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < target else (lo, mid)
    return 0.5 * (lo + hi)


def draw_phenotype(model, rng: np.random.Generator, *, female: bool, bmi: float, years: float,
                   tries: int = 6) -> tuple[dict, np.ndarray, dict]:
    """A phenotype of the given sex and age, a drawn stature, and a body whose BMI is ``bmi`` where reachable.

    Rejection sampling over muscle and proportions: each try solves the height value for
    the stature and the weight value for the BMI (both increase monotonically with their
    value); a try whose BMI misses by more than 0.5 is rejected and the nearest kept.
    Returns the phenotype (names → values), its shape coefficients and :func:`body_figures`.
    """
    best = None
    gender = float(rng.uniform(0.0, 0.15) if female else rng.uniform(0.85, 1.0))
    races = rng.dirichlet((1.0, 1.0, 1.0))
    mean, sd = STATURE_M["female" if female else "male"]
    stature = float(np.clip(rng.normal(mean, sd), mean - 2.5 * sd, mean + 2.5 * sd))
    for k in range(tries):
        ph = {"gender": gender, "age": float(age_from_years(years)),
              # high BMIs are reached with little muscle in MakeHuman's targets: later tries lower it
              "muscle": float(rng.uniform(0.2, 0.8) * (1 - k / tries)), "weight": 0.5, "height": 0.5,
              "proportions": float(rng.uniform(0.3, 0.9)),
              **{r: float(v) for r, v in zip(PHENOTYPE_NAMES[6:], races, strict=True)}}

        def figures(ph=ph, **change):
            return body_figures(model, model.phenotype_to_shape({**ph, **change}))

        for _ in range(2):  # stature and weight interact a little: solve each twice
            ph["height"] = _solve(lambda h: figures(height=h)["height_m"], stature)
            ph["weight"] = _solve(lambda w: figures(weight=w)["bmi"], bmi)
        shape = model.phenotype_to_shape(ph)
        fig = body_figures(model, shape)
        if best is None or abs(fig["bmi"] - bmi) < abs(best[2]["bmi"] - bmi):
            best = (ph, shape, fig)
        if abs(fig["bmi"] - bmi) < 0.5:
            break
    return best


def standing_pose(model, shape: np.ndarray, rng: np.random.Generator, joint_count: int) -> np.ndarray:
    """A mild standing pose ``(joint_count, 3)``: arms down by 45–75°, small bends, turned ±15° about +Y."""
    from fiton_usd.fit.body import FIT_JOINTS

    names = list(model.joint_names)
    pose = np.zeros((joint_count, 3))
    pose[: model.num_joints] = arm_pose(names, model.forward(shape=shape, dtype=np.float64).joints,
                                        rng.uniform(-75, -45))
    for j in FIT_JOINTS[1:]:
        if j.startswith(("spine", "neck", "head")):
            pose[names.index(j)] += rng.normal(0, 0.04, 3)
        elif j.startswith(("thigh", "calf")):
            pose[names.index(j)] += rng.normal(0, 0.06, 3)
    pose[0] = Rotation.from_euler("y", rng.uniform(-15, 15), degrees=True).as_rotvec()
    return pose


# ------------------------------------------------------------------------------------------ light
def kelvin_rgb(kelvin: float) -> np.ndarray:
    """Linear RGB of a black body at ``kelvin`` (1000–40000 K), luminance 1 (Tanner Helland's fit of sRGB)."""
    t = kelvin / 100.0
    r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
    g = 99.4708025861 * np.log(t) - 161.1195681661 if t <= 66 else 288.1221695283 * (t - 60) ** -0.0755148492
    b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.5177312231 * np.log(t - 10) - 305.0447927307)
    srgb = np.clip(np.array([r, g, b]) / 255.0, 0.0, 1.0)
    lin = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    return lin / (lin @ np.array([0.2126, 0.7152, 0.0722]))


def surface_texture(rng: np.random.Generator, base: np.ndarray, *, kind: str, size: int = 256) -> np.ndarray:
    """A linear ``(size, size, 3)`` reflectance texture: ``plaster`` (soft mottling), ``boards`` or ``tiles``."""
    from scipy.ndimage import gaussian_filter

    noise = gaussian_filter(rng.normal(0, 1, (size, size)), 6.0)
    noise /= np.abs(noise).max() + 1e-9
    tex = np.ones((size, size)) + 0.08 * noise
    if kind == "boards":
        rows = np.arange(size) // (size // 12)
        tone = 1.0 + 0.18 * rng.uniform(-1, 1, rows.max() + 1)[rows]
        grain = gaussian_filter(rng.normal(0, 1, (size, size)), (0.6, 14.0))
        tex = tone[:, None] * (1.0 + 0.25 * grain / (np.abs(grain).max() + 1e-9))
        tex[(np.arange(size) % (size // 12)) == 0] *= 0.55
    elif kind == "tiles":
        grout = ((np.arange(size) % (size // 8)) < 2)
        tex = tex * (1.0 + 0.05 * rng.uniform(-1, 1, (8, 8))).repeat(size // 8, 0).repeat(size // 8, 1)
        tex[grout] *= 0.6
        tex[:, grout] *= 0.6
    return np.clip(tex[..., None] * np.asarray(base)[None, None], 0.0, 0.95).astype(np.float32)


def draw_lighting(rng: np.random.Generator):
    """Random lights and surroundings: a render.scene.Lighting, its backdrop and a summary for truth.json."""
    from fiton_usd.render.scene import AreaLight, Lighting

    outdoor = rng.random() < 0.3
    key_kelvin = float(rng.uniform(4800, 6500) if outdoor else rng.uniform(2700, 6000))
    key_az, key_el = np.radians(rng.uniform(-75, 75)), np.radians(rng.uniform(15, 60))
    key_dir = (float(np.sin(key_az) * np.cos(key_el)), float(np.sin(key_el)), float(np.cos(key_az) * np.cos(key_el)))
    key_power = float(rng.uniform(5, 14))
    lights = [AreaLight(key_dir, float(rng.uniform(1.2, 2.2)), float(rng.uniform(0.15, 0.6)),
                        tuple(key_power * kelvin_rgb(key_kelvin)))]
    fill_az = np.radians(rng.uniform(-80, 80))
    lights.append(AreaLight((float(np.sin(fill_az)), float(rng.uniform(0.0, 0.8)), float(np.cos(fill_az))),
                            float(rng.uniform(1.5, 2.5)), float(rng.uniform(0.4, 0.9)),
                            tuple(float(rng.uniform(0.5, 4.0)) * kelvin_rgb(float(rng.uniform(4000, 8000))))))
    has_wall = rng.random() < 0.7
    if not has_wall and rng.random() < 0.6:  # a rim or window light from behind, beside and above the figure
        rim_az = np.radians(rng.uniform(110, 150) * rng.choice([-1, 1]))
        lights.append(AreaLight((float(np.sin(rim_az)), float(rng.uniform(0.8, 1.5)), float(np.cos(rim_az))),
                                float(rng.uniform(1.2, 2.0)), float(rng.uniform(0.2, 0.5)),
                                tuple(float(rng.uniform(3, 14)) * kelvin_rgb(float(rng.uniform(3500, 7000))))))
    sky = kelvin_rgb(float(rng.uniform(7000, 12000))) if outdoor else kelvin_rgb(float(rng.uniform(3000, 6000)))
    environment = tuple(float(v) for v in float(rng.uniform(0.08, 0.35 if outdoor else 0.2)) * sky)
    sun = None
    if outdoor:
        az, el = np.radians(rng.uniform(-120, 120)), np.radians(rng.uniform(25, 65))
        sun = ((float(np.sin(az) * np.cos(el)), float(np.sin(el)), float(np.cos(az) * np.cos(el))),
               tuple(float(v) for v in float(rng.uniform(1.5, 4.0)) * kelvin_rgb(float(rng.uniform(5000, 6000)))))
    floor_kind = str(rng.choice(["plaster", "boards", "tiles"]))
    floor_base = {"plaster": rng.uniform(0.15, 0.5) * np.ones(3) * rng.uniform(0.9, 1.1, 3),
                  "boards": np.array([0.45, 0.28, 0.15]) * rng.uniform(0.5, 1.3),
                  "tiles": rng.uniform(0.2, 0.6) * rng.uniform(0.85, 1.1, 3)}[floor_kind]
    ground = surface_texture(rng, floor_base, kind=floor_kind)
    wall = None
    wall_colour = rng.uniform(0.2, 0.8) * rng.uniform(0.8, 1.1, 3)
    if has_wall:
        wall = (float(rng.uniform(0.8, 2.5)), surface_texture(rng, wall_colour, kind="plaster"))
    backdrop = (tuple(float(v) for v in np.asarray(environment) * rng.uniform(0.6, 2.0)),
                tuple(float(v) for v in np.asarray(environment) * rng.uniform(0.3, 0.9)))
    summary = {"outdoor": bool(outdoor), "key_kelvin": round(key_kelvin), "key_direction": key_dir,
               "key_power": key_power, "lights": len(lights), "sun": sun is not None, "floor": floor_kind,
               "wall": None if wall is None else {"distance_m": wall[0], "colour": wall_colour.tolist()}}
    return Lighting(lights=tuple(lights), environment=environment, ground=ground, sun=sun, wall=wall), backdrop, \
        summary


def write_photo(path: Path, srgb: np.ndarray, *, focal_35mm: float | None, quality: int = 92) -> None:
    """``srgb (H, W, 3)`` as a JPEG, with the EXIF a phone writes (35 mm-equivalent focal) when given."""
    import OpenImageIO as oiio

    data = (np.clip(srgb[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8)
    h, w, _ = data.shape
    spec = oiio.ImageSpec(w, h, 3, oiio.UINT8)
    spec.attribute("oiio:ColorSpace", "sRGB")
    spec.attribute("CompressionQuality", quality)
    if focal_35mm is not None:
        spec.attribute("Make", "fiton-synth")
        spec.attribute("Exif:FocalLengthIn35mmFilm", int(round(focal_35mm)))
    tmp = path.with_suffix(".tmp.jpg")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        raise RuntimeError(f"cannot write {tmp}: {oiio.geterror()}")
    out.write_image(data)
    out.close()
    tmp.replace(path)


def _json(value):
    if isinstance(value, dict):
        return {k: _json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.floating | np.integer | np.bool_):
        return value.item()
    return value


def camera_record(camera, floor_y: float, focal_35mm: float | None) -> dict:
    """The truth camera: OpenCV K/R/t, size, pitch, roll and height over the floor, 35 mm focal."""
    from fiton_usd.render.camera import camera_stance

    cv = camera.opencv()
    return {"K": cv["K"], "R": cv["R"], "t": cv["t"], "width": cv["width"], "height": cv["height"],
            "fov_deg": camera.fov_deg, **camera_stance(camera, floor_y), "focal_35mm": focal_35mm}


def _fabric_override(look: Path, rng: np.random.Generator) -> dict:
    """Recolour each garment's fabric in the look's own layer (this case's scratch copy); returns id → sRGB.

    Skin, head and hair materials keep their colours (and draw nothing from ``rng``, so the draws
    after it are version 1's).
    """
    from pxr import Gf, Usd, UsdShade

    stage = Usd.Stage.Open(str(look))
    colours = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdShade.Shader):
            continue
        shader = UsdShade.Shader(prim)
        colour = shader.GetInput("diffuseColor")
        path = str(prim.GetPath())
        if not colour or "Skin" in path or "Head" in path or "/Hair/" in path or colour.HasConnectedSource():
            continue
        srgb = np.asarray(FABRICS[rng.integers(len(FABRICS))]) * rng.uniform(0.9, 1.05)
        lin = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
        colour.Set(Gf.Vec3f(*[float(v) for v in np.clip(lin, 0, 1)]))
        colours[str(prim.GetPath())] = [round(float(v), 3) for v in srgb]
    stage.GetRootLayer().Save()
    return colours


#: Hair colours of the dressed set, black to blond and red: Mitsuba's ``hair`` BSDF melanin
#: (eumelanin, pheomelanin), Chiang et al. 2016's pigments; grey is drawn for some people over 50.
HAIR_MELANIN = {"black": (8.0, 0.5), "dark brown": (2.5, 0.4), "brown": (1.3, 0.35), "light brown": (0.6, 0.3),
                "auburn": (0.6, 1.2), "red": (0.25, 1.5), "blond": (0.25, 0.2), "light blond": (0.1, 0.1)}
GREY_MELANIN = (0.05, 0.03)
#: Strand density of the photographed people's hair: a person's hair is dense (~100,000 strands); an
#: avatar's is thinned to its render budget (hair.constants.AVATAR_DENSITY, 0.5) over a scalp cap.
SYNTH_DENSITY = 2.0
#: Hairstyles, cycled over each sex's cases so that 20 cases of a sex see every style (None: bald).
HAIR_STYLES = {"female": ("bob01", "long01", "ponytail01", "bob02", "braid01", "short02", "afro01", "long01",
                          "bob01", "short01"),
               "male": ("short01", "short03", "short02", "short04", None, "afro01", "short02", "ponytail01",
                        "short01", "long01")}


def draw_hair(index: int, seed: int, *, female: bool, years: float) -> dict:
    """Case ``index``'s hair: the style (cycled per sex, :data:`HAIR_STYLES`) and a colour.

    Drawn from a stream of its own, so the rest of a case is what generator version 1 drew.
    Returns the truth record: ``style`` (None: bald), its classes, the colour's name, melanin and
    display sRGB (the fibre's multiple-scattering albedo, as :func:`fiton_usd.hair.photo.melanin_colour`).
    """
    from fiton_usd.hair.catalog import load_style
    from fiton_usd.hair.photo import melanin_colour
    from fiton_usd.imageio import linear_to_srgb

    rng = np.random.default_rng([seed, index, 13])
    sex = "female" if female else "male"
    style_id = HAIR_STYLES[sex][(index // 2) % len(HAIR_STYLES[sex])]
    name = str(rng.choice(list(HAIR_MELANIN)))
    eu, ph = HAIR_MELANIN[name]
    if years > 50 and rng.random() < 0.4:
        name, (eu, ph) = "grey", GREY_MELANIN
    eu, ph = eu * float(rng.uniform(0.85, 1.15)), ph * float(rng.uniform(0.85, 1.15))
    display = tuple(float(v) for v in linear_to_srgb(melanin_colour(eu, ph)))
    record = {"style": style_id, "colour_name": name, "eumelanin": eu, "pheomelanin": ph, "display_srgb": display}
    if style_id is not None:
        style = load_style(style_id)
        record |= {"length": style.length, "volume": style.volume, "tied": style.tied}
    return record


def grow_case_hair(hair: dict, model, shape: np.ndarray, avatar, *, seed: int) -> dict:
    """The avatar's ``hair`` (style id → strands) for a :func:`draw_hair` record: the style at the avatar
    density, the catalogue's brows (the hair's melanin, 1.2x darker) and lashes (dark)."""
    from fiton_usd.hair import HairColour
    from fiton_usd.hair.catalog import list_styles
    from fiton_usd.hair.photo import LONGITUDINAL_ROUGHNESS, melanin_colour
    from fiton_usd.hair.transfer import grow_for_avatar
    from fiton_usd.imageio import linear_to_srgb

    def colour(eu, ph):
        srgb = tuple(float(v) for v in linear_to_srgb(melanin_colour(eu, ph)))
        return HairColour(display_srgb=srgb, eumelanin=eu, pheomelanin=ph, roughness=LONGITUDINAL_ROUGHNESS)

    eu, ph = hair["eumelanin"], hair["pheomelanin"]
    grown = {list_styles(kind="eyebrows")[0]: colour(min(8.0, max(1.2 * eu, 0.3)), ph),
             list_styles(kind="eyelashes")[0]: colour(max(eu, 3.0), ph)}
    if hair["style"] is not None:
        grown = {hair["style"]: colour(eu, ph)} | grown
    return {sid: grow_for_avatar(sid, model, shape, avatar, colour=c, seed=seed,
                                 density=SYNTH_DENSITY if sid == hair["style"] else 1.0) for sid, c in grown.items()}


# ------------------------------------------------------------------------------------------ cases
def case_folder(cache: Path, kind: str, seed: int, index: int) -> Path:
    return Path(cache) / f"{kind}_v{GENERATOR_VERSIONS[kind]}_s{seed}_{index:03d}"


def read_case(folder: Path) -> dict | None:
    """A complete cached case's truth (None if the folder is missing or incomplete)."""
    truth = folder / "truth.json"
    if not truth.exists():
        return None
    record = json.loads(truth.read_text())
    kind = record.get("kind")
    return record if kind in GENERATOR_VERSIONS and record.get("generator_version") == GENERATOR_VERSIONS[kind] \
        else None


def _case_to_render(cache: Path, kind: str, seed: int, index: int) -> tuple[Path, dict | None]:
    """A case's folder and its cached truth; without one, the folder emptied for a fresh render."""
    folder = case_folder(cache, kind, seed, index)
    done = read_case(folder)
    if done is None:
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
    return folder, done


def _finish(folder: Path, truth: dict) -> dict:
    truth = _json(truth)
    tmp = folder / "truth.json.tmp"
    tmp.write_text(json.dumps(truth, indent=1) + "\n")
    tmp.replace(folder / "truth.json")
    return truth


def dressed_case(index: int, *, seed: int, cache: Path = CACHE, models_=None, spp: int = 48) -> dict:
    """Dressed case ``index`` of ``seed``: rendered into the cache unless already there; returns its truth."""
    from fiton_usd import models
    from fiton_usd.garments.fit import fit_garment
    from fiton_usd.pipeline import AvatarRequest, make_avatar
    from fiton_usd.render import RenderOptions, render_stage
    from fiton_usd.usd import write_avatar
    from fiton_usd.usd.garment import get_garment
    from fiton_usd.usd.look import read_body, write_look

    folder, done = _case_to_render(cache, "dressed", seed, index)
    if done is not None:
        return done
    t0 = time.perf_counter()
    body, head = models_ or (models.load("open-body"), models.load("open-head"))
    rng = np.random.default_rng([seed, index, DRESSED_STREAM])
    female = index % 2 == 0  # both sexes, balanced
    # BMI and age stratified over the cases' order, so 40 cases cover both ranges evenly
    strata = np.random.default_rng([seed, 7]).permutation(64)
    bmi = 18.0 + 17.0 * (strata[index % 64] + rng.random()) / 64
    years = float(rng.uniform(18, 70))
    phenotype, shape, figures = draw_phenotype(body, rng, female=female, bmi=bmi, years=years)
    tone_names = list(FITZPATRICK_SRGB)
    skin_type = tone_names[(index // 2 + (index % 2) * 3) % len(tone_names)]
    tone = tuple(float(np.clip(v * rng.uniform(0.97, 1.03), 0, 1)) for v in FITZPATRICK_SRGB[skin_type])
    identity = np.clip(rng.normal(0, 0.8, head.num_identity), -2, 2)
    mood = rng.choice(["closed", "open", "smile"], p=[0.6, 0.2, 0.2])
    expression = {"jawOpen": 0.0}
    if mood == "open":
        expression["jawOpen"] = float(rng.uniform(0.2, 0.6))
    elif mood == "smile":
        s = float(rng.uniform(0.4, 0.9))
        expression |= {"mouthSmileLeft": s, "mouthSmileRight": s * float(rng.uniform(0.85, 1.0))}
    name = f"Dressed{index:03d}"
    avatar = make_avatar(AvatarRequest(name=name, model=body, shape=shape, head=head, identity=identity,
                                       expression={k: v for k, v in expression.items() if v > 0} or None,
                                       allow_scale=True, skin_tone=tone, texture_size=512, seed=index))
    pose = standing_pose(body, shape, rng, len(avatar.joint_names))
    lean = upright_lean_deg(body, shape, pose[: body.num_joints])
    avatar.clips["photo"] = Clip("photo", np.array([1.0]), pose[None], np.zeros((1, 3)))
    avatar.default_clip = "photo"
    truth = {"kind": "dressed", "index": index, "seed": seed, "generator_version": GENERATOR_VERSIONS["dressed"],
             "name": name,
             "sex": "female" if female else "male", "phenotype": phenotype, "age_years": years,
             **figures, "shape": shape, "pose": pose[: body.num_joints], "lean_deg": lean,
             "skin_type": skin_type, "skin_srgb": tone, "identity": identity, "expression": expression,
             "mood": str(mood)}
    truth["hair"] = draw_hair(index, seed, female=female, years=years)
    avatar.hair = grow_case_hair(truth["hair"], body, shape, avatar, seed=index)
    avatar.hair_selection = truth["hair"]["style"] or "none"
    root = write_avatar(avatar, folder / "avatar")
    # the outfit, fitted as `fiton dress` fits it: inner layers first, bottoms before tops within a layer
    weights = np.array([o[1] if female else o[2] for o in OUTFITS], dtype=np.float64)
    outfit = OUTFITS[rng.choice(len(OUTFITS), p=weights / weights.sum())][0]
    surface = read_body(root)
    loaded = {gid: get_garment(gid) for gid in outfit}
    order = ("bottom", "full", "top", "outer")
    fitted = []
    for gid in sorted(outfit, key=lambda g: (loaded[g][0].info.layer, order.index(loaded[g][0].info.slot))):
        fitted.append(fit_garment(loaded[gid][0], surface, under=list(fitted)))
    look = write_look(root, fitted, folder / "look" / f"{name}.usda", name=f"{name}Look",
                      assets={g: p for g, (_, p) in loaded.items()})
    fabrics = _fabric_override(look, rng)
    # the camera a person holds, the lights, the exposure
    width, height = PHOTO_SIZES[rng.integers(len(PHOTO_SIZES))]
    focal_35 = float(rng.choice(FOCALS_35MM))
    focal_px = focal_35 / 36.0 * max(width, height)  # the 35 mm-equivalent as capture.photo reads it
    fov = float(np.degrees(2 * np.arctan(0.5 * width / focal_px)))
    camera_height = float(rng.uniform(0.8, 1.8))
    fov_y = 2 * np.arctan(0.5 * height / focal_px)
    distance = 1.1 * 0.5 * figures["height_m"] / np.tan(fov_y / 2) + 0.3  # about where the person fills the frame
    aim = float(np.degrees(np.arctan2(0.5 * figures["height_m"] - camera_height, distance)))
    lighting, backdrop, light_summary = draw_lighting(rng)
    ev = float(rng.uniform(-0.7, 0.7))
    azimuth = float(rng.uniform(-20, 20))
    margin = float(rng.uniform(1.04, 1.2))
    result = None
    for attempt in range(8):
        pitch = float(np.clip(aim + rng.uniform(-5, 5) * (1 - attempt / 8), -15, 15))
        options = RenderOptions(width=width, height=height, spp=spp, denoise=True, clip="photo", fov_deg=fov,
                                azimuth_deg=azimuth, camera_height_m=camera_height, pitch_deg=pitch,
                                frame_margin=margin, backdrop=backdrop, lighting=lighting, auto_exposure=True,
                                exposure_ev=ev, highlight_rolloff=True)
        try:
            result = render_stage(look, folder / "frames", options, name=name)
            break
        except InputError as exc:  # a pitch the figure does not fit: aim closer
            if "does not fit the frame" not in str(exc):
                raise
    if result is None:
        raise RuntimeError(f"case {index}: no pitch fits the figure in the frame")
    from fiton_usd.imageio import read_image

    exif = rng.random() < EXIF_SHARE
    photo = folder / f"{name}.jpg"
    write_photo(photo, np.asarray(read_image(result.frames[0]))[..., :3], focal_35mm=focal_35 if exif else None)
    truth |= {"photo": str(photo.relative_to(folder)), "outfit": list(outfit), "fabrics": fabrics,
              "camera": camera_record(result.camera, 0.0, focal_35) | {"exif_focal": bool(exif)},
              "lighting": light_summary, "exposure_ev": ev, "frame_margin": margin, "spp": spp,
              "render_s": time.perf_counter() - t0}
    return _finish(folder, truth)


#: Skin tones of the naked set (sRGB), as the evaluation always had them.
NAKED_TONES = ((0.93, 0.78, 0.68), (0.85, 0.66, 0.55), (0.76, 0.57, 0.45), (0.60, 0.42, 0.31), (0.42, 0.28, 0.20))


def naked_case(index: int, *, seed: int, cache: Path = CACHE, body=None) -> dict:
    """Naked case ``index`` of ``seed`` (the set the evaluation always had), rendered unless cached."""
    from fiton_usd import models
    from fiton_usd.assemble import body_avatar
    from fiton_usd.fit.body import FIT_JOINTS
    from fiton_usd.render import RenderOptions, render_stage
    from fiton_usd.usd import write_avatar

    folder, done = _case_to_render(cache, "naked", seed, index)
    if done is not None:
        return done
    t0 = time.perf_counter()
    body = body or models.load("open-body")
    rng = np.random.default_rng([seed, index])
    names = list(body.joint_names)
    beta = np.zeros(body.num_shape)
    beta[0] = rng.uniform(-1, 1)
    beta[1:10] = rng.uniform(-2, 2, 9)
    pose = arm_pose(names, body.forward(shape=beta, dtype=np.float64).joints, rng.uniform(-55, -30))
    for j in FIT_JOINTS[1:]:
        if j.startswith(("spine", "neck", "head", "thigh", "calf")):
            pose[names.index(j)] += rng.normal(0, 0.08, 3)
    pose[0] = Rotation.from_euler("y", rng.uniform(-15, 15), degrees=True).as_rotvec()
    name = f"Naked{index:03d}"
    tone = NAKED_TONES[rng.integers(len(NAKED_TONES))]
    avatar = body_avatar(body, name=name, shape=beta, skin_tone=tone, texture_size=256, seed=index)
    avatar.clips["photo"] = Clip("photo", np.array([1.0]), pose[None], np.zeros((1, 3)))
    root = write_avatar(avatar, folder / "avatar")
    backdrop = (rng.uniform(0.05, 0.5, 3), rng.uniform(0.02, 0.2, 3))
    options = RenderOptions(width=384, height=512, spp=16, denoise=True, clip="photo", fov_deg=rng.uniform(24, 36),
                            azimuth_deg=rng.uniform(-20, 20), elevation_deg=rng.uniform(0, 12), backdrop=backdrop)
    result = render_stage(root, folder / "frames", options, name=name)
    from fiton_usd.imageio import read_image

    focal_35 = result.camera.focal_px * 36.0 / max(result.camera.width, result.camera.height)
    photo = folder / f"{name}.jpg"
    write_photo(photo, np.asarray(read_image(result.frames[0]))[..., :3], focal_35mm=focal_35, quality=95)
    floor = float(body.forward(shape=beta, pose=pose, dtype=np.float64).vertices[:, 1].min())
    truth = {"kind": "naked", "index": index, "seed": seed, "generator_version": GENERATOR_VERSIONS["naked"],
             "name": name,
             **body_figures(body, beta), "shape": beta, "pose": pose,
             "lean_deg": upright_lean_deg(body, beta, pose), "skin_srgb": tone, "photo": photo.name,
             "camera": camera_record(result.camera, floor, focal_35) | {"exif_focal": True},
             "render_s": time.perf_counter() - t0}
    return _finish(folder, truth)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=4, help="dressed cases to render")
    parser.add_argument("--first", type=int, default=0, help="index of the first case")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--cache", type=Path, default=CACHE, help="folder of rendered cases")
    args = parser.parse_args(argv)
    from fiton_usd import models

    loaded = (models.load("open-body"), models.load("open-head"))
    for i in range(args.first, args.first + args.cases):
        truth = dressed_case(i, seed=args.seed, cache=args.cache, models_=loaded)
        print(f"{truth['name']}: {truth['sex']} {truth['age_years']:.0f} y, BMI {truth['bmi']:.1f}, "
              f"{truth['height_m']:.2f} m, {truth['weight_kg']:.0f} kg, skin {truth['skin_type']}, {truth['mood']}, "
              f"{'+'.join(truth['outfit'])}, camera {truth['camera']['height_m']:.2f} m pitch "
              f"{truth['camera']['pitch_deg']:+.1f}°, f {truth['camera']['focal_35mm']:.0f} mm, "
              f"hair {truth['hair']['style'] or 'bald'} {truth['hair']['colour_name']}, "
              f"{truth.get('render_s', 0):.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
