"""Hair cards: guide strands baked into skinned, alpha-textured ribbons; ``fiton package --arkit`` ships them."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from hair_samples import sphere_strands
from pxr import Usd, UsdGeom, UsdShade, UsdSkel

from fiton_usd.assemble import body_avatar
from fiton_usd.cli.main import main
from fiton_usd.garments.skinning import closest_points
from fiton_usd.hair import constants as C
from fiton_usd.hair.cards import bake_cards, scalp_normals
from fiton_usd.hair.strands import grow_strands
from fiton_usd.usd import write_avatar
from fiton_usd.usd.arkit import arkit_findings


@pytest.fixture(scope="module")
def grown(open_body):
    strands = grow_strands("bob01", open_body, density=0.2, seed=3)
    body, faces = open_body.template.astype(np.float64), np.asarray(open_body.faces)
    normals = scalp_normals(strands.roots[strands.guides], body, faces)
    return strands, bake_cards(strands, root_normals=normals), body, faces


def test_every_card_root_edge_lies_on_the_scalp_centred_on_its_guide_root(grown):
    strands, cards, body, faces = grown
    edges = cards.root_edges
    np.testing.assert_allclose(edges.mean(axis=1), strands.roots[strands.guides], atol=1e-6)
    _, _, distance, _ = closest_points(edges.reshape(-1, 3).astype(np.float64), body, faces)
    assert distance.max() < C.CARD_ROOT_TOLERANCE_M
    across = edges[:, 1] - edges[:, 0]
    assert np.abs(np.einsum("ij,ij->i", across, cards.root_normals)).max() < 1e-5  # in the tangent plane
    np.testing.assert_allclose(np.linalg.norm(across, axis=1), C.CARD_ROOT_WIDTH_FRACTION * cards.width_m, rtol=1e-4)


def test_one_card_per_guide_with_a_quad_per_segment(grown):
    strands, cards, _, _ = grown
    assert cards.num_cards == int(strands.guides.sum())
    assert len(cards.face_vertex_counts) == int((cards.card_counts // 2 - 1).sum())
    assert set(cards.face_vertex_counts.tolist()) == {4} and cards.face_vertex_indices.max() == len(cards.points) - 1


def test_uvs_lie_in_the_unit_square_and_weight_rows_sum_to_one(grown):
    strands, cards, _, _ = grown
    assert cards.st.min() >= 0.0 and cards.st.max() <= 1.0
    np.testing.assert_allclose(cards.joint_weights.sum(axis=1), 1.0, atol=1e-6)
    assert cards.joint_indices.shape == (len(cards.points), strands.joint_indices.shape[1])
    assert set(np.unique(cards.joint_indices)) <= set(np.unique(strands.joint_indices))


def test_cards_face_away_from_the_scalp_and_wind_that_way(grown):
    _, cards, _, _ = grown
    card = np.repeat(np.arange(cards.num_cards), cards.card_counts)
    facing = np.bincount(card, np.einsum("ij,ij->i", cards.normals, cards.root_normals[card]))
    assert (facing > 0).all()  # on the whole: a card leaving the scalp along its normal stands up at the root
    quads = cards.face_vertex_indices.reshape(-1, 4)
    p = cards.points.astype(np.float64)
    winding = np.cross(p[quads[:, 1]] - p[quads[:, 0]], p[quads[:, 3]] - p[quads[:, 0]])
    assert (np.einsum("ij,ij->i", winding, cards.normals[quads[:, 0]]) > 0).mean() > 0.99


def test_the_strand_texture_has_opaque_strands_and_clear_pattern_edges(grown):
    _, cards, _, _ = grown
    tex = cards.texture
    assert tex.shape == (C.CARD_TEXTURE_HEIGHT, C.CARD_TEXTURE_WIDTH, 4) and tex.dtype == np.uint8
    alpha = tex[..., 3]
    assert alpha.max() == 255 and alpha[:, ::C.CARD_TEXTURE_WIDTH // C.CARD_TEXTURE_PATTERNS].max() == 0
    assert alpha[:50].mean() > alpha[-50:].mean()  # tapering towards the tip
    assert tex[:8, :, :3].mean() < tex[-8:, :, :3].mean()  # lighter tips


@pytest.fixture(scope="module")
def hairy(open_body, tmp_path_factory):
    avatar = body_avatar(open_body, name="Ada", texture_size=32)
    avatar.hair = {"cap01": sphere_strands(avatar, strands=400)}
    return write_avatar(avatar, tmp_path_factory.mktemp("avatars") / "Ada")


def test_arkit_package_holds_skinned_cards_with_an_opacity_texture_and_passes_arkits_rules(hairy, tmp_path,
                                                                                             capsys):
    out = tmp_path / "Ada_ar.usdz"
    assert main(["package", str(hairy), "--usdz", str(out), "--arkit"]) == 0
    printed = capsys.readouterr().out
    assert "[HairCardsBaked] </Ada/Character/Hair/cap01/Strands>" in printed and "ARKit rules passed" in printed
    assert arkit_findings(out) == []
    stage = Usd.Stage.Open(str(out))
    assert not [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    cards = stage.GetPrimAtPath("/Ada/Character/Hair/cap01/Cards")
    assert cards.IsA(UsdGeom.Mesh) and cards.HasAPI(UsdSkel.BindingAPI)
    binding = UsdSkel.BindingAPI(cards)
    n = len(UsdGeom.Mesh(cards).GetPointsAttr().Get())
    assert len(binding.GetJointIndicesPrimvar().Get()) == n * binding.GetJointIndicesPrimvar().GetElementSize()
    assert list(binding.GetJointsAttr().Get()) and UsdSkel.BindingAPI(cards).GetInheritedSkeleton()
    surface = UsdShade.MaterialBindingAPI(cards).ComputeBoundMaterial()[0].ComputeSurfaceSource()[0]
    opacity = surface.GetInput("opacity").GetConnectedSources()[0][0]
    texture = UsdShade.Shader(opacity.source.GetPrim())
    assert texture.GetIdAttr().Get() == "UsdUVTexture" and opacity.sourceName == "a"
    assert texture.GetInput("file").Get().resolvedPath and surface.GetInput("opacityThreshold").Get() > 0
    assert any(name.endswith("hair_cap01.png") for name in zipfile.ZipFile(out).namelist())
    from pxr import UsdUtils

    if hasattr(UsdUtils, "ComplianceChecker"):  # usd-core before 26 ships usdchecker's checker
        checker = UsdUtils.ComplianceChecker(arkit=True)
        checker.CheckCompliance(str(out))
        assert checker.GetFailedChecks() == [] and checker.GetErrors() == []


def test_default_package_keeps_the_curves_which_arkits_rules_refuse(hairy, tmp_path):
    out = tmp_path / "Ada.usdz"
    assert main(["package", str(hairy), "--usdz", str(out)]) == 0
    stage = Usd.Stage.Open(str(out))
    assert stage.GetPrimAtPath("/Ada/Character/Hair/cap01/Strands").IsA(UsdGeom.BasisCurves)
    assert not stage.GetPrimAtPath("/Ada/Character/Hair/cap01/Cards")
    assert "ARKitPrimTypes" in {f.rule for f in arkit_findings(out)}


def test_the_renderer_reads_the_cards_opacity_texture_as_a_cutout(hairy, tmp_path):
    from fiton_usd.render.scene import read_stage

    out = tmp_path / "Ada_ar.usdz"
    assert main(["package", str(hairy), "--usdz", str(out), "--arkit"]) == 0
    meshes = {m.path: m for m in read_stage(Usd.Stage.Open(str(out)))}
    card = meshes["/Ada/Character/Hair/cap01/Cards"]
    assert card.material.opacity_texture.endswith("hair_cap01.png]") and card.material.opacity_channel == 3
    assert card.material.opacity_threshold == pytest.approx(C.CARD_OPACITY_THRESHOLD) and card.double_sided
