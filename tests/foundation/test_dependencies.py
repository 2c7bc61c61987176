"""Every runtime dependency declared in pyproject.toml is imported somewhere in quadcal/ (or is what a library
quadcal uses needs, and quadcal uses that part); optional extras are exempt."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python ≥ 3.11

REPO = Path(__file__).resolve().parents[2]
# Distribution name -> the module it is imported as, where the two differ.
IMPORT_NAMES = {"pin": "pinocchio", "python-can": "can", "pyyaml": "yaml"}
# Needed by another dependency without being declared by it: (the library, the word in quadcal/ that uses it).
NEEDED_BY = {"msgpack": ("can", "udp_multicast")}  # python-can's udp_multicast bus packs frames with msgpack


def _name(requirement: str) -> str:
    """The normalized distribution name of a requirement ("Dask[distributed]>=2024.1" -> "dask")."""
    match = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement.strip())
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group(0)).lower()


def _imported_modules() -> set[str]:
    """Top-level names of every module imported (at any depth of the code) in quadcal/."""
    names: set[str] = set()
    for path in (REPO / "quadcal").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def _quadcal_source() -> str:
    return "\n".join(p.read_text() for p in (REPO / "quadcal").rglob("*.py"))


def test_every_runtime_dependency_is_used() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    imported, source = _imported_modules(), _quadcal_source()
    unused = []
    for requirement in project["dependencies"]:
        name = _name(requirement)
        if name in NEEDED_BY:
            library, usage = NEEDED_BY[name]
            assert library in imported and usage in source, f"{name}: {library} no longer used for {usage}"
        elif IMPORT_NAMES.get(name, name.replace("-", "_")) not in imported:
            unused.append(name)
    assert unused == [], f"declared in pyproject.toml but never imported in quadcal/: {unused}"


def test_the_name_mapping_finds_real_imports() -> None:
    """The check above would pass vacuously if no name matched: the renamed ones are found as imported."""
    imported = _imported_modules()
    assert set(IMPORT_NAMES.values()) <= imported
    assert _name("Dask[distributed]>=2024.1") == "dask" and _name("python_can >= 4.3") == "python-can"
