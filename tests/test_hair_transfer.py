"""Hair on a stitched head: grown on the body's scalp, carried onto the head the avatar really has."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.garments.skinning import closest_points
from fiton_usd.hair._surface import signed_distance
from fiton_usd.hair.constants import HAIR_CLEARANCE_M
from fiton_usd.hair.strands import ROOT_REPEATS, grow_strands
from fiton_usd.hair.transfer import carry_onto_surface, root_offsets, skin_triangles
from fiton_usd.pipeline import AvatarRequest, make_avatar

#: Roots are float32 points on a float64 surface: 1 µm is far below a strand's width.
ROOT_TOLERANCE_M = 1e-6
#: A strand cut at the face zone ends on its edge (float32 points): within 0.1 mm of it.
EDGE_M = 1e-4


@pytest.fixture(scope="module")
def kai(open_body):
    """The demo's Kai: the open head (a personalised identity) stitched on, short02 hair."""
    return make_avatar(AvatarRequest(name="Kai", model=open_body, head="open-head",
                                     identity=np.array([1.0, -0.5, 0.5]), hair="short02"))


def _skin(avatar):
    part = avatar.parts[0]
    return np.asarray(part.points, dtype=np.float64), skin_triangles(part.faces)


def test_body_grown_hair_lies_inside_a_stitched_head(open_body, kai):
    """Why the carry exists: strands grown on the body's scalp sit under the stitched head's skin."""
    vertices, triangles = _skin(kai)
    grown = grow_strands("short02", open_body, np.asarray(kai.record["shape"]), density=0.5)
    assert np.median(root_offsets(grown, vertices, triangles)) > 3e-4  # the personalised scalp is elsewhere
    inside = signed_distance(grown.points.astype(np.float64), vertices, triangles) < 0
    assert inside.mean() > 0.01  # short hair hugs the scalp: some of it is hidden inside the head


def test_carried_roots_on_the_stitched_scalp_and_strands_outside(kai):
    vertices, triangles = _skin(kai)
    for sid, strands in kai.hair.items():
        assert root_offsets(strands, vertices, triangles).max() < ROOT_TOLERANCE_M, sid
        starts = np.concatenate([[0], np.cumsum(strands.counts)[:-1]])
        free = np.ones(len(strands.points), bool)
        for r in range(ROOT_REPEATS):
            free[starts + r] = False
        clearance = HAIR_CLEARANCE_M if strands.style.kind == "hair" else 0.3e-3
        d = signed_distance(strands.points[free].astype(np.float64), vertices, triangles)
        # never inside; at the clearance but in creases (eyelids, behind the ears), pushed along one normal
        assert d.min() > 0.0 and np.quantile(d, 0.01) > 0.7 * clearance, (sid, d.min())
        np.testing.assert_allclose(strands.joint_weights.sum(axis=1), 1.0, atol=1e-5)


def test_carried_roots_skin_with_the_scalp(kai):
    """A root takes its triangle's shared weights (or its corner's): skinned, it stays on the skinned scalp."""
    vertices, triangles = _skin(kai)
    part = kai.parts[0]
    strands = kai.hair["short02"]
    starts = np.concatenate([[0], np.cumsum(strands.counts)[:-1]])
    tri, bary, _, _ = closest_points(strands.points[starts].astype(np.float64), vertices, triangles)
    corners = triangles[tri]
    j = max(int(part.joint_indices.max()), int(strands.joint_indices.max())) + 1
    dense = np.zeros((len(vertices), j))
    np.add.at(dense, (np.arange(len(vertices))[:, None], part.joint_indices), part.joint_weights)
    root = np.zeros((len(starts), j))
    np.add.at(root, (np.arange(len(starts))[:, None], strands.joint_indices[starts]), strands.joint_weights[starts])
    blended = np.einsum("sk,skj->sj", bary, dense[corners])
    np.testing.assert_allclose(root, blended, atol=2e-5)


def test_carry_checks_the_skin_arrays(kai):
    vertices, triangles = _skin(kai)
    part = kai.parts[0]
    with pytest.raises(Exception, match="joint indices"):
        carry_onto_surface(kai.hair["short02"], vertices, triangles, part.joint_indices[:10], part.joint_weights)
    with pytest.raises(Exception, match="quads"):
        skin_triangles(np.zeros((4, 5), dtype=np.int64))


@pytest.mark.parametrize("style_id", ["bob01", "long01", "bob02", "short01"])
def test_no_head_hair_in_front_of_the_face(open_body, style_id):
    """Fringes end at the brows: no strand falls over the eyes, nose or mouth (bob01's did)."""
    from fiton_usd.hair._face import _in_zone, clear_face, face_zone
    from fiton_usd.hair.catalog import rest_vertices, shell

    body = rest_vertices(open_body)
    zone = face_zone(shell("eyebrow001", open_body, vertices=body)[0])
    strands = grow_strands(style_id, open_body, density=0.1)
    top, cx, half, back = zone
    inner = (top - EDGE_M, cx, half - EDGE_M, back + EDGE_M)  # cut strands end on the zone's edge
    assert not _in_zone(strands.points.astype(np.float64), inner).any()
    # and the cut itself: a strand falling straight down the face ends at the zone's top
    falling = np.stack([np.full(12, cx), np.linspace(top + 0.05, top - 0.1, 12), np.full(12, back + 0.05)], 1)
    cut, which = clear_face(falling[None], zone)
    assert which[0] and abs(cut[0, -1, 1] - top) < 1e-4 and not _in_zone(cut, zone).any()


def test_scalp_cap_under_the_roots(kai):
    """Head hair gets a cap: the skin under its roots, lifted CAP_LIFT_M, with the skin's own weights."""
    from fiton_usd.hair.cap import CAP_LIFT_M

    vertices, triangles = _skin(kai)
    part = kai.parts[0]
    strands = kai.hair["short02"]
    cap = strands.cap
    assert cap is not None and all(kai.hair[s].cap is None for s in ("eyebrow001", "eyelashes01"))
    d = signed_distance(cap.points.astype(np.float64), vertices, triangles)
    np.testing.assert_allclose(d, CAP_LIFT_M, atol=1.5e-4)  # off the skin, along the normals
    np.testing.assert_array_equal(cap.joint_indices, part.joint_indices[cap.skin_vertices])
    # every root lies under the cap: its closest cap point is within a lift and a little of it
    tri, _, dist, _ = closest_points(strands.roots.astype(np.float64), cap.points.astype(np.float64),
                                     cap.triangles)
    assert np.quantile(dist, 0.99) < 2 * CAP_LIFT_M
    # and it is the scalp, not the face: no cap point in front of the brows
    assert cap.points[:, 1].min() > np.asarray(kai.hair["eyebrow001"].points)[:, 1].min() - 0.08


def test_cap_authored_skinned_in_the_hair_variant(kai, tmp_path):
    """Plain UsdSkel skins the cap with the strands; the bald variant has neither."""
    from pxr import Usd, UsdGeom, UsdShade, UsdSkel

    from fiton_usd.usd import write_avatar
    from fiton_usd.usd.skel import skinned_points

    root = write_avatar(kai, tmp_path / "Kai")
    stage = Usd.Stage.Open(str(root))
    cap = stage.GetPrimAtPath("/Kai/Character/Hair/short02/Cap")
    assert cap.IsA(UsdGeom.Mesh) and UsdSkel.BindingAPI(cap).GetJointIndicesPrimvar().HasAuthoredValue()
    assert UsdShade.MaterialBindingAPI(cap).ComputeBoundMaterial()[0].GetPrim().IsValid()
    turned = skinned_points(stage, stage.GetEndTimeCode())
    assert str(cap.GetPath()) in turned
    stage.GetSessionLayer()  # the bald variant, as a user switches it
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        stage.GetPrimAtPath("/Kai").GetVariantSet("hair").SetVariantSelection("none")
    assert not stage.GetPrimAtPath("/Kai/Character/Hair/short02").IsValid()
