"""Colour maths: CIEDE2000 against Sharma et al.'s published pairs; the dominant skin colour."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.assemble.colour import delta_e2000, dominant_skin_colour, lab_to_srgb, srgb_to_lab

# Sharma, Wu & Dalal (2005), table 1, pairs 1-4
SHARMA = [
    ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
    ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
    ((50.0, 2.8361, -74.0200), (50.0, 0.0, -82.7485), 3.4412),
    ((50.0, -1.3802, -84.2814), (50.0, 0.0, -82.7485), 1.0000),
]


@pytest.mark.parametrize("lab1, lab2, expected", SHARMA)
def test_ciede2000_matches_the_published_pairs(lab1, lab2, expected):
    assert abs(float(delta_e2000(np.array(lab1), np.array(lab2))) - expected) < 1e-4


def test_lab_round_trips_through_srgb():
    rgb = np.random.default_rng(0).uniform(0.05, 0.95, (100, 3))
    np.testing.assert_allclose(lab_to_srgb(srgb_to_lab(rgb)), rgb, atol=1e-5)


def test_dominant_skin_colour_ignores_lips_brows_and_eye_whites():
    rng = np.random.default_rng(1)
    skin = np.array([0.78, 0.58, 0.48])
    pixels = np.concatenate([
        skin + rng.normal(0, 0.02, (3000, 3)),          # skin with texture
        skin * 0.7 + rng.normal(0, 0.02, (800, 3)),     # shaded skin
        np.tile([0.75, 0.25, 0.28], (600, 1)),          # lips
        np.tile([0.08, 0.06, 0.05], (600, 1)),          # brows and hair
        np.tile([0.96, 0.96, 0.95], (300, 1)),          # eye whites
    ]).clip(0, 1)
    found = dominant_skin_colour(pixels)
    assert float(delta_e2000(srgb_to_lab(found), srgb_to_lab(skin))) < 2.0
