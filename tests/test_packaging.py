"""What the package ships: a py.typed marker in every package, as package data."""

from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("hal", "controllers", "learning", "sim", "tools")


def test_every_package_ships_its_py_typed_marker():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    data = project["tool"]["setuptools"]["package-data"]
    for package in PACKAGES:
        assert (REPO / package / "py.typed").is_file()
        assert "py.typed" in data.get(package, []), package
