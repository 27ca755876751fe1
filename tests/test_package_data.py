"""Everything the installed package needs at run time is declared as package data.

The studio page, its vendored three.js and the study page are served from the package alone
(``pip install "gesturegen[studio]"``, no build step), and the configs and schema are read from
it: every non-Python file under ``src/gesturegen`` must match a ``[tool.setuptools.package-data]``
glob of ``pyproject.toml``, or a wheel would silently leave it out.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

import pytest

try:
    import tomllib  # Python >= 3.11
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    tomllib = pytest.importorskip("tomli", reason="reading pyproject.toml needs tomllib or tomli")

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "gesturegen"


def _globs() -> list[str]:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))
    return data["tool"]["setuptools"]["package-data"]["gesturegen"]


def _shipped(rel: str, globs: list[str]) -> bool:
    # setuptools globs are relative to the package folder; "*" does not cross "/"
    return any(fnmatch.fnmatchcase(rel, g) and rel.count("/") == g.count("/") for g in globs)


def test_every_data_file_of_the_package_is_declared():
    globs = _globs()
    data_files = [
        p.relative_to(PKG).as_posix()
        for p in PKG.rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
    ]
    assert any(f.startswith("resources/") for f in data_files)  # the scan sees the data
    missing = [f for f in data_files if not _shipped(f, globs)]
    assert not missing, f"not declared as package data (a wheel would drop them): {missing}"


def test_the_studio_page_and_its_three_js_are_in_the_package():
    static = PKG / "studio" / "static"
    for name in ("index.html", "vendor/three/three.module.min.js", "vendor/three/LICENSE"):
        assert (static / name).is_file(), name
    html = (static / "index.html").read_text("utf-8")
    assert "http://" not in html and "https://" not in html.replace("https://www.w3.org", "")
