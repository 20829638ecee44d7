"""The project's packaging: every sub-package ships, and the schemas ship inside the package."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "fiton_usd").rglob("__init__.py")}
    assert found | {"fiton_usd.schemas"} == listed
    assert config["tool"]["setuptools"]["package-dir"]["fiton_usd.schemas"] == "schemas"
