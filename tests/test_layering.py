"""The layers import downwards only: tools -> learning -> controllers -> hal, and sim implements hal.

Read from the source (every ``import``, lazy ones inside functions included), so the test fails the moment
someone adds an upward import, wherever it hides.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("hal", "controllers", "learning", "sim", "tools")

FORBIDDEN = {
    "hal": {"controllers", "learning", "sim", "tools"},
    "controllers": {"learning", "sim", "tools"},
    "learning": {"sim", "tools"},
    "sim": {"learning", "tools"},
    "tools": set(),
}


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in a file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


def _files(folder: str) -> list[Path]:
    return sorted((REPO / folder).rglob("*.py"))


@pytest.mark.parametrize("package", PACKAGES)
def test_packages_import_only_the_layers_below(package: str) -> None:
    wrong = [f"{path.relative_to(REPO)}:{line} imports {module}"
             for path in _files(package) for line, module in _imports(path)
             if module.split(".")[0] in FORBIDDEN[package]]
    assert wrong == []


def test_no_module_imports_a_command_module() -> None:
    """Commands hold no logic another module could need: what they share lives in the scenario layer."""
    wrong = [f"{path.relative_to(REPO)}:{line} imports {module}"
             for folder in (*PACKAGES, "bench") for path in _files(folder) for line, module in _imports(path)
             if module.startswith("tools.cmd_")]
    assert wrong == []


def test_bench_scripts_run_from_the_installed_package_without_editing_sys_path() -> None:
    wrong = [str(path.relative_to(REPO)) for path in _files("bench") if "sys.path" in path.read_text()]
    assert wrong == []
