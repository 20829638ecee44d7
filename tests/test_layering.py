"""The layout is the architecture: which packages may import what (an AST scan of the sources)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import fiton_usd

PACKAGE = Path(fiton_usd.__file__).parent
#: Array maths: plain numpy/scipy/trimesh, testable without USD or Mitsuba (DESIGN.md).
CORE = ("models", "fit", "assemble", "garments")
#: Known breaches, each to be moved out (the test fails once one is fixed: drop it from here).
KNOWN: dict[str, str] = {}


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports, at any depth (relative imports resolved)."""
    module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                stem = f"{base}.{node.module}" if node.module else base
            else:
                stem = node.module or ""
            names.add(stem)
            names.update(f"{stem}.{alias.name}" for alias in node.names)
    return names


def _sources(sub: str) -> list[Path]:
    return sorted((PACKAGE / sub).rglob("*.py"))


def _offenders(sub: str, forbidden: tuple[str, ...]) -> list[str]:
    found = []
    for path in _sources(sub):
        bad = sorted(n for n in _imports(path) if any(n == f or n.startswith(f + ".") for f in forbidden))
        if bad:
            found.append(f"{path.relative_to(PACKAGE.parent)}: {', '.join(bad)}")
    return found


def test_the_scan_sees_relative_imports():
    names = _imports(PACKAGE / "usd" / "package.py")
    assert "fiton_usd.usd.stage.prepare_stage" in names and "fiton_usd._atomic" in names


def test_no_module_under_usd_imports_render():
    assert _sources("usd")
    assert _offenders("usd", ("fiton_usd.render",)) == []


@pytest.mark.parametrize("sub", [pytest.param(sub, marks=pytest.mark.xfail(reason=KNOWN[sub], strict=True))
                                 if sub in KNOWN else sub for sub in CORE])
def test_core_packages_import_neither_pxr_nor_mitsuba(sub):
    assert _sources(sub)
    assert _offenders(sub, ("pxr", "mitsuba", "drjit", "fiton_usd.usd", "fiton_usd.render")) == []
