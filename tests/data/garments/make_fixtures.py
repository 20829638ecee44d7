"""Write the small imported-garment fixtures: a tube "shirt" around the open-body torso in several formats.

Run from the repository root: ``.venv/bin/python tests/data/garments/make_fixtures.py``.
Deterministic (no randomness beyond the seeded jitter of the soup file); the tests read
the files written here and also call :func:`tube` directly.

Files (metres, Y up, +Z forward unless said):

- ``tube_shirt_cm.obj``: quads, centimetres, the tube 3 cm to the right (+x) of the body centre.
- ``tube_shirt_soup.obj``: metres, triangles that share no vertex (every corner written
  again), normals pointing *into* the body, positions jittered by < 0.1 µm.
- ``tube_shirt.glb``: metres, two geometries (upper and lower half) placed by node transforms.
- ``tube_shirt_zup_cm.usda``: ``metersPerUnit = 0.01``, ``upAxis = "Z"``, two ``Mesh`` prims
  (quads, ``primvars:st``) under an ``Xform`` translated to chest height.
- ``tube_shirt_fin.obj``: metres, the tube plus one "fin" triangle on an inner edge:
  that edge is shared by three triangles (non-manifold).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
AROUND, ROWS = 24, 6
#: Tube half-widths (m) and heights (m): encloses the open-body torso between hips and shoulders.
RADIUS_X, RADIUS_Z = 0.2, 0.16
Y_BOTTOM, Y_TOP = 0.95, 1.45
SEED = 6


def body_centre_z() -> float:
    """z centre of the open-body torso strip (|x| < 0.12) between the tube's heights, metres."""
    from fiton_usd.models import load

    v = load("open-body").forward(shape=None).vertices.astype(np.float64)
    strip = v[(np.abs(v[:, 0]) < 0.12) & (v[:, 1] >= Y_BOTTOM) & (v[:, 1] <= Y_TOP)]
    return float(0.5 * (strip[:, 2].min() + strip[:, 2].max()))


def tube(*, centre=(0.0, 0.0), y_range=(Y_BOTTOM, Y_TOP), rows=ROWS) -> tuple[np.ndarray, np.ndarray]:
    """An open elliptic tube: ``points ((rows+1)·AROUND, 3)`` metres, ``quads (rows·AROUND, 4)``, outward CCW."""
    theta = 2 * np.pi * np.arange(AROUND) / AROUND
    ys = np.linspace(*y_range, rows + 1)
    points = np.array([[centre[0] + RADIUS_X * np.sin(t), y, centre[1] + RADIUS_Z * np.cos(t)]
                       for y in ys for t in theta])
    quads = []
    for j in range(rows):
        for i in range(AROUND):
            a, b = j * AROUND + i, j * AROUND + (i + 1) % AROUND
            quads.append([a, b, b + AROUND, a + AROUND])
    return points, np.array(quads, dtype=np.int64)


def quads_to_triangles(quads: np.ndarray) -> np.ndarray:
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def write_obj(path: Path, points: np.ndarray, faces: np.ndarray) -> None:
    lines = [f"# fiton-usd test fixture written by {Path(__file__).name}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in points]
    lines += ["f " + " ".join(str(i + 1) for i in face) for face in faces]
    path.write_text("\n".join(lines) + "\n")


def write_usda(path: Path, points_m: np.ndarray, quads: np.ndarray, offset_m: np.ndarray) -> None:
    """The tube in Z-up centimetres: two prims (lower and upper rows) under a translated Xform."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/Garment")
    stage.SetDefaultPrim(root.GetPrim())
    # Y-up metres → Z-up centimetres: (x, y, z) → (x, -z, y)
    local = points_m - offset_m
    zup_cm = np.stack([local[:, 0], -local[:, 2], local[:, 1]], axis=1) * 100.0
    o = offset_m * 100.0
    root.AddTranslateOp().Set(Gf.Vec3d(float(o[0]), float(-o[2]), float(o[1])))
    half = len(quads) // 2
    for name, part in (("Lower", quads[:half]), ("Upper", quads[half:])):
        mesh = UsdGeom.Mesh.Define(stage, f"/Garment/{name}")
        used = np.unique(part)
        remap = np.full(len(points_m), -1)
        remap[used] = np.arange(len(used))
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(zup_cm[used].astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(part)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in remap[part].ravel()]))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                     UsdGeom.Tokens.vertex)
        st.Set(Vt.Vec2fArray.FromNumpy(np.stack([used % AROUND / AROUND, used // AROUND / ROWS], 1).astype(np.float32)))
    stage.GetRootLayer().Export(str(path))


def write_glb(path: Path, cz: float) -> None:
    """Two geometries (lower and upper half, authored around the origin), placed by node transforms."""
    import trimesh

    scene = trimesh.Scene()
    mid = 0.5 * (Y_BOTTOM + Y_TOP)
    for name, (y0, y1) in (("lower", (Y_BOTTOM, mid)), ("upper", (mid, Y_TOP))):
        pts, quads = tube(centre=(0.0, 0.0), y_range=(y0 - mid, y1 - mid), rows=ROWS // 2)
        mesh = trimesh.Trimesh(pts, quads_to_triangles(quads), process=False)
        scene.add_geometry(mesh, geom_name=name, node_name=name,
                           transform=trimesh.transformations.translation_matrix([0.0, mid, cz]))
    path.write_bytes(scene.export(file_type="glb"))


def main() -> None:
    cz = body_centre_z()
    points, quads = tube(centre=(0.0, cz))
    triangles = quads_to_triangles(quads)

    write_obj(HERE / "tube_shirt_cm.obj", (points + [0.03, 0.0, 0.0]) * 100.0, quads)

    rng = np.random.default_rng(SEED)
    soup = points[triangles[:, ::-1]].reshape(-1, 3)  # reversed: normals into the body
    soup = soup + rng.uniform(-5e-8, 5e-8, soup.shape)
    write_obj(HERE / "tube_shirt_soup.obj", soup, np.arange(len(soup)).reshape(-1, 3))

    write_glb(HERE / "tube_shirt.glb", cz)
    write_usda(HERE / "tube_shirt_zup_cm.usda", points, quads, np.array([0.0, 1.2, cz]))

    # the fin: a triangle on the inner vertical edge between rings 2 and 3 at column 0
    a, b = 2 * AROUND, 3 * AROUND
    tip = len(points)
    fin_points = np.vstack([points, [points[a] + [0.0, 0.025, 0.05]]])
    write_obj(HERE / "tube_shirt_fin.obj", fin_points, np.vstack([triangles, [[a, b, tip]]]))


if __name__ == "__main__":
    main()
