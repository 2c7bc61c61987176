"""Shared fixtures: the shipped robot profiles, loaded once, and a writer for throw-away profile YAML files."""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest

from quadcal.profile import ProfileFile, load_profile


@pytest.fixture(scope="session")
def a1_profile_file() -> ProfileFile:
    """The bare A1 profile as shipped (profiles/a1.yaml)."""
    return load_profile("a1")


@pytest.fixture(scope="session")
def a1_rw_profile_file() -> ProfileFile:
    """The A1 with the reaction-wheel module as shipped (profiles/a1_rw.yaml)."""
    return load_profile("a1_rw")


@pytest.fixture
def write_yaml(tmp_path: Path) -> Callable[[str, str], Path]:
    """write_yaml(name, text) -> path of tmp_path/name holding the dedented text."""

    def write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text).lstrip("\n"))
        return path

    return write
