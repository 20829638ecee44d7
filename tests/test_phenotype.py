"""MakeHuman's macro interpolation weights."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fiton_usd.errors import InputError
from fiton_usd.models.phenotype import (
    DEFAULT_PHENOTYPE,
    PHENOTYPE_NAMES,
    age_from_years,
    factor_weights,
    phenotype_vector,
    years_from_age,
)

GROUPS = {
    "gender": ("female", "male"),
    "age": ("baby", "child", "young", "old"),
    "muscle": ("minmuscle", "averagemuscle", "maxmuscle"),
    "weight": ("minweight", "averageweight", "maxweight"),
    "race": ("african", "asian", "caucasian"),
}


@given(st.lists(st.floats(0, 1), min_size=9, max_size=9), st.floats(0.1875, 1.0))
def test_each_factor_group_is_a_partition_of_unity(values, age):
    ph = np.array(values)
    ph[1] = age
    w = factor_weights(ph[None])
    for labels in GROUPS.values():
        assert abs(sum(w[label][0] for label in labels) - 1.0) < 1e-12


def test_average_height_and_proportions_have_no_target_weight():
    w = factor_weights(phenotype_vector(DEFAULT_PHENOTYPE)[None])
    for label in ("minheight", "maxheight", "uncommonproportions", "idealproportions"):
        assert w[label][0] == 0.0
    w = factor_weights(phenotype_vector({"height": 1.0, "proportions": 0.25})[None])
    assert w["maxheight"][0] == 1.0 and w["uncommonproportions"][0] == 0.5


def test_age_anchors_match_makehuman():
    np.testing.assert_allclose(age_from_years([11, 25, 90]), [0.1875, 0.5, 1.0])
    np.testing.assert_allclose(years_from_age(age_from_years(37.0)), 37.0)
    w = factor_weights(phenotype_vector({"age": 0.5})[None])
    assert w["young"][0] == 1.0 and w["old"][0] == 0.0


def test_bad_names_and_values_are_rejected_with_the_valid_choices():
    with pytest.raises(InputError, match="valid: " + ", ".join(PHENOTYPE_NAMES)):
        phenotype_vector({"shoesize": 0.5})
    with pytest.raises(InputError, match=r"weight=1\.5 is outside \[0\.0, 1\.0\]"):
        phenotype_vector({"weight": 1.5})
    with pytest.raises(InputError, match="child anchor"):
        phenotype_vector({"age": 0.1})
