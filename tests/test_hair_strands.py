"""The hair catalogue and strands: shells on any body, roots on the scalp in every pose, no strand in the body."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fiton_usd.errors import InputError
from fiton_usd.geometry import winding_number
from fiton_usd.hair import HairColour, catalog, strands
from fiton_usd.hair._surface import signed_distance
from fiton_usd.hair.constants import HAIR_CLEARANCE_M

HAIR_IDS = ("afro01", "bob01", "bob02", "braid01", "long01", "ponytail01", "short01", "short02", "short03", "short04")
#: A head turn as the ``head_turn`` clip's extreme frame: 45° yaw split between neck and head.
TURN_RAD = np.radians(45.0)


def head_turn(model) -> np.ndarray:
    names = list(model.joint_names)
    pose = np.zeros((model.num_joints, 3))
    pose[names.index("head"), 1] = 0.5 * TURN_RAD
    pose[names.index("neck_01"), 1] = 0.5 * TURN_RAD
    return pose


def root_mask(hair) -> np.ndarray:
    starts = np.concatenate([[0], np.cumsum(hair.counts)[:-1]])
    mask = np.zeros(len(hair.points), bool)
    for r in range(strands.ROOT_REPEATS):
        mask[starts + r] = True
    return mask


@pytest.fixture(scope="module")
def rest(open_body):
    return catalog.rest_vertices(open_body)


@pytest.fixture(scope="module")
def bob(open_body):
    return strands.grow_strands("bob02", open_body, density=0.08, seed=3)


@pytest.fixture(scope="module")
def long_hair(open_body):
    return strands.grow_strands("long01", open_body, density=0.05, seed=1,
                                colour=HairColour(display_srgb=(0.55, 0.4, 0.2)))


def test_the_catalogue_has_ten_hair_styles_and_brows_and_lashes():
    assert tuple(catalog.list_styles()) == HAIR_IDS
    every = catalog.styles()
    assert every[catalog.DEFAULT_EYEBROWS].kind == "eyebrows"
    assert every[catalog.DEFAULT_EYELASHES].kind == "eyelashes"
    assert every["afro01"].volume == "big"
    assert every["long01"].length == "long" and every["short04"].length == "cropped"
    assert every["ponytail01"].tied and every["braid01"].tied and not every["long01"].tied
    assert all(0.9 <= every[s].coverage <= 1.0 for s in HAIR_IDS)


def test_an_unknown_style_id_is_refused_listing_the_valid_ones(open_body):
    with pytest.raises(InputError, match="mohawk01.*afro01.*short04"):
        catalog.load_style("mohawk01")
    with pytest.raises(InputError, match="mohawk01"):
        strands.grow_strands("mohawk01", open_body)


def test_a_binding_of_another_topology_is_refused_naming_both(open_body):
    smpl = SimpleNamespace(name="smpl", num_vertices=6890, polygons=np.zeros((13776, 3), np.int32))
    with pytest.raises(InputError, match=r"'bob01' is bound to open-body \(13,380 vertices.*'smpl' has 6,890"):
        catalog.shell("bob01", smpl)


def test_every_shell_sits_on_the_head_of_the_default_body(open_body, rest):
    head = rest[rest[:, 1] > rest[:, 1].max() - 0.25]
    for sid in HAIR_IDS:
        points, faces = catalog.shell(sid, open_body)
        assert points.dtype == np.float64 and faces.shape[1] == 4 and faces.max() < len(points)
        # the crown of the shell is within a few centimetres above the body's crown
        assert 0.0 < points[:, 1].max() - head[:, 1].max() < 0.05, sid
        top = points[points[:, 1] > 1.55]
        assert abs(top[:, 0].min() + top[:, 0].max()) / 2 < 0.015, sid  # centred on the head (bob01 is swept)


def test_shells_follow_a_tall_and_a_short_body(open_body):
    short = open_body.phenotype_to_shape({"height": 0.1})
    tall = open_body.phenotype_to_shape({"height": 0.95})
    lifts = []
    for shape in (short, tall):
        body = catalog.rest_vertices(open_body, shape)
        points, _ = catalog.shell("short02", open_body, shape)
        crown = body[:, 1].max()
        lifts.append((points[:, 1].max() - crown, crown))
    (gap_short, crown_short), (gap_tall, crown_tall) = lifts
    assert crown_tall - crown_short > 0.15  # the bodies differ
    assert abs(gap_tall - gap_short) < 0.01  # the shell stays on the head


def test_roots_are_on_the_scalp_at_rest_and_after_a_head_turn(open_body, rest, bob):
    triangles = open_body.faces
    assert np.abs(signed_distance(bob.roots, rest, triangles)).max() <= 1e-6
    pose = head_turn(open_body)
    posed_body = open_body.forward(pose=pose, dtype=np.float64).vertices
    # the strands' skinning is the body's
    transforms = strands.skinning_transforms(open_body, pose=pose)
    turned = strands.skin_strands(bob, transforms)
    starts = np.concatenate([[0], np.cumsum(bob.counts)[:-1]])
    assert np.abs(signed_distance(turned[starts], posed_body, triangles)).max() <= 1e-6
    settled = strands.settle(bob, open_body, pose=pose)
    assert np.abs(signed_distance(settled[starts], posed_body, triangles)).max() <= 1e-6
    # the head turned the hair: the crown's strands moved
    assert np.abs(turned - bob.points).max() > 0.05


def test_no_strand_point_is_inside_the_head_or_shoulders_at_rest(open_body, rest, long_hair):
    free = long_hair.points[~root_mask(long_hair)].astype(np.float64)
    distance = signed_distance(free, rest, open_body.faces)
    assert distance.min() >= 0.8 * HAIR_CLEARANCE_M
    # the winding number agrees, for the points nearest the body and a sample of the far ones
    rng = np.random.default_rng(0)
    sample = np.concatenate([free[np.argsort(distance)[:32]], free[rng.choice(len(free), 32, replace=False)]])
    assert winding_number(sample, rest, open_body.faces).max() < 0.5


def test_settled_strands_stay_outside_the_body_in_a_head_turn(open_body, long_hair):
    pose = head_turn(open_body)
    posed_body = open_body.forward(pose=pose, dtype=np.float64).vertices
    settled = strands.settle(long_hair, open_body, pose=pose)
    free = settled[~root_mask(long_hair)].astype(np.float64)
    assert signed_distance(free, posed_body, open_body.faces).min() >= 0.8 * HAIR_CLEARANCE_M


def test_counts_widths_colours_and_weights_are_consistent(open_body, long_hair):
    h = long_hair
    n = len(h.points)
    assert h.counts.sum() == n and h.points.dtype == np.float32 and h.basis == "bspline"
    assert h.widths.shape == (n,) and h.colours.shape == (n, 3) and h.guides.shape == (h.num_strands,)
    assert 0 < h.guides.sum() < h.num_strands
    per = h.widths.reshape(h.num_strands, -1)
    assert np.all(np.diff(per, axis=1) <= 0) and per[:, -1].max() < per[:, 0].min()
    tint = h.colours.reshape(h.num_strands, -1, 3)
    assert np.all(tint[:, -1].mean(axis=1) > tint[:, 0].mean(axis=1))  # lighter tips
    assert h.joint_indices.shape == h.joint_weights.shape and h.joint_indices.shape[0] == n
    np.testing.assert_allclose(h.joint_weights.sum(axis=1), 1.0, atol=1e-5)
    names = list(open_body.joint_names)
    used = {names[j] for j in np.unique(h.joint_indices[h.joint_weights > 0])}
    assert "head" in used and used <= {"head", "neck_01"}
    head = names.index("head")
    crown = h.roots[:, 1] > h.roots[:, 1].max() - 0.04
    head_w = np.where(h.joint_indices == head, h.joint_weights, 0).sum(axis=1)[root_mask(h)]
    roots_head_w = head_w[:: strands.ROOT_REPEATS]
    assert np.all(roots_head_w[crown] > 0.99)


def test_strands_are_deterministic_for_a_seed(open_body):
    a = strands.grow_strands("short04", open_body, density=0.05, seed=7)
    b = strands.grow_strands("short04", open_body, density=0.05, seed=7)
    c = strands.grow_strands("short04", open_body, density=0.05, seed=8)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.colours, b.colours)
    assert not np.array_equal(a.points, c.points)


def test_density_scales_the_strand_count(open_body):
    few = strands.grow_strands("short04", open_body, density=0.05)
    more = strands.grow_strands("short04", open_body, density=0.1)
    assert 1.7 < more.num_strands / few.num_strands < 2.3
    with pytest.raises(InputError, match="density"):
        strands.grow_strands("short04", open_body, density=0.0)


def test_brows_and_lashes_are_short_strands_on_the_face(open_body, rest):
    for sid, longest in ((catalog.DEFAULT_EYEBROWS, 0.012), (catalog.DEFAULT_EYELASHES, 0.012)):
        h = strands.grow_strands(sid, open_body, density=0.2)
        pts = h.points.reshape(h.num_strands, -1, 3).astype(np.float64)
        length = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)
        assert length.max() < longest and length.min() > 0.002, sid
        assert np.abs(signed_distance(h.roots, rest, open_body.faces)).max() <= 1e-6
        assert np.all(h.roots[:, 2] > 0.08)  # on the face
