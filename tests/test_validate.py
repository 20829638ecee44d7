"""``fiton validate`` on hand-written fixtures: clean ones pass, each bad one fails its rule."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fiton_usd.cli.main import main

DATA = Path(__file__).parent / "data"
EXPECTED = json.loads((DATA / "bad" / "expected.json").read_text())


@pytest.mark.parametrize("fixture", sorted(p.name for p in (DATA / "clean").glob("*.usda")))
def test_clean_fixtures_pass(fixture, capsys):
    assert main(["validate", "--strict", str(DATA / "clean" / fixture)]) == 0
    assert "passed" in capsys.readouterr().out


def test_every_bad_fixture_has_an_expectation():
    assert sorted(EXPECTED) == sorted(p.name for p in (DATA / "bad").glob("*.usda"))


@pytest.mark.parametrize("fixture", sorted(EXPECTED))
def test_bad_fixtures_fail_with_their_rule_named(fixture, capsys):
    expected = EXPECTED[fixture]
    code = main(["validate", "--json", str(DATA / "bad" / fixture)])
    assert code == expected["exit"]
    captured = capsys.readouterr()
    if expected["rule"] is None:
        assert expected["message"] in captured.err
        return
    findings = json.loads(captured.out)["findings"]
    hits = [f for f in findings if f["rule"] == expected["rule"]]
    assert hits, f"{fixture}: {expected['rule']} did not fire; got {[f['rule'] for f in findings]}"
    assert any(expected["message"] in f["message"] for f in hits), hits
    assert all("<" in f["message"] or f["rule"].endswith("StageMetadata") for f in hits)  # names the prim


def test_dump_rules_lists_ours_and_usds(capsys):
    assert main(["validate", "--dump-rules"]) == 0
    out = capsys.readouterr().out
    assert "fitonValidators:SkinInfluences:" in out and "usdSkelValidators:" in out


def test_missing_stage_exits_2(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.usda")]) == 2
    assert "does not exist" in capsys.readouterr().err
