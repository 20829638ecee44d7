"""``--all-variants`` sheets a person can read: whole outfits under the cap, labels on the tiles, denoised."""

from __future__ import annotations

import numpy as np
import pytest

from fiton_usd.cli.main import main
from fiton_usd.render.label import GLYPH_SIZE, label_band, text_mask
from fiton_usd.render.render import MAX_OUTFITS, contact_sheet, outfit_caption, outfit_label, outfits

#: 2 tops x 3 bottoms + a dress, a jacket and two pairs of shoes: 84 slot combinations.
WARDROBE = {"full": ["none", "dress"], "outer": ["none", "jacket"], "top": ["none", "tshirt", "longsleeve"],
            "bottom": ["none", "trousers", "shorts", "skirt"], "feet": ["none", "shoes01", "shoes02"]}
DEFAULT = {"full": "none", "outer": "none", "top": "tshirt", "bottom": "trousers", "feet": "shoes01"}


def test_a_big_wardrobe_shows_every_garment_in_a_whole_outfit_under_the_cap():
    chosen = outfits(WARDROBE, DEFAULT)
    assert len(chosen) == MAX_OUTFITS == 16
    assert chosen[0] == DEFAULT
    garments = {g for names in WARDROBE.values() for g in names if g != "none"}

    def covered(sel):  # a whole outfit: a dress, or a top and a bottom
        return sel["full"] != "none" or "none" not in (sel["top"], sel["bottom"])

    assert garments <= {g for sel in chosen if covered(sel) for g in sel.values()}, "a garment never in an outfit"
    assert all(covered(sel) for sel in chosen[:8])  # the default and its one-slot changes come first
    assert all(sel["top"] == sel["bottom"] == "none" for sel in chosen if sel["full"] != "none")
    assert len({outfit_label(sel) for sel in chosen}) == len(chosen)
    assert len(outfits(WARDROBE, DEFAULT, limit=5)) == 5
    with pytest.raises(ValueError, match="at least 1"):
        outfits(WARDROBE, DEFAULT, limit=0)


def test_labels_are_drawn_on_a_band_beneath_each_tile():
    tiles = [np.full((96, 128, 3), 0.5, np.float32) for _ in range(5)]
    captions = [outfit_caption(sel) for sel in outfits(WARDROBE, DEFAULT)[:5]]
    assert captions[0] == ["top: tshirt", "bottom: trousers", "feet: shoes01"]
    sheet = contact_sheet(tiles, labels=captions)
    blank = label_band(128, [], rows=max(len(c) for c in captions))  # a band without text
    band = sheet.shape[0] // 2 - 96
    assert sheet.shape == (2 * (96 + band), 3 * 128, 3) and band >= 3 * GLYPH_SIZE[1]  # 5 tiles: 3 wide, 2 rows
    for k in range(5):
        r, c = divmod(k, 3)
        tile = sheet[r * (96 + band):(r + 1) * (96 + band), c * 128:(c + 1) * 128]
        assert np.array_equal(tile[:96], tiles[k]), f"tile {k}: its picture was drawn over"
        assert blank.shape == tile[96:].shape
        text = (tile[96:] != blank).any(axis=-1)
        assert text.mean() > 0.05 and tile[96:].max() == 1.0, f"tile {k}: no label drawn"


def test_the_bitmap_font_draws_every_character_it_knows_and_scales_by_whole_pixels():
    ink = text_mask("top: tshirt", 2)
    assert ink.shape == (2 * GLYPH_SIZE[1], 2 * (6 * len("top: tshirt") - 1))
    assert text_mask("A", 1).sum() > 10 and not text_mask(" ", 1).any()
    assert np.array_equal(text_mask("a"), text_mask("A"))  # lower case in capitals
    narrow = label_band(20, ["a very long label", "two"])
    assert narrow.shape[1] == 20 and narrow.shape[0] == label_band(20, ["x"], rows=2).shape[0]  # cut to the width


@pytest.fixture
def captured(monkeypatch):
    """``fiton render --all-variants`` with render_outfits replaced: the options and limit it was given."""
    import fiton_usd.render.render as render

    seen = {}

    def fake(path, out, options, *, progress=None, limit=MAX_OUTFITS, force=False):
        seen.update(options=options, limit=limit)
        return [], out

    monkeypatch.setattr(render, "render_outfits", fake)
    return seen


def test_all_variants_denoises_by_default_and_takes_a_limit(captured, tmp_path):
    look = str(tmp_path / "Look.usda")
    assert main(["render", look, "--all-variants", "--out", str(tmp_path)]) == 0
    assert captured["options"].denoise is True and captured["limit"] == 16
    assert main(["render", look, "--all-variants", "--no-denoise", "--limit", "4", "--out", str(tmp_path)]) == 0
    assert captured["options"].denoise is False and captured["limit"] == 4


def test_a_limit_without_all_variants_or_out_of_range_is_a_usage_error(tmp_path, capsys):
    assert main(["render", str(tmp_path / "a.usda"), "--limit", "4"]) == 2
    assert "--limit 4 caps --all-variants" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["render", str(tmp_path / "a.usda"), "--all-variants", "--limit", "65"])
    assert exit_.value.code == 2 and "65 is outside 1–64 outfits" in capsys.readouterr().err
