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


@pytest.fixture
def zero_model_profile(tmp_path: Path) -> Callable[..., ProfileFile]:
    """zero_model_profile(base="a1", **section_overrides) -> a profile inheriting `base` whose realistic robot model
    is RobotModelConfig.zero() (nothing to add), with keys of its sections overridden, e.g.
    timing={"compute": "fixed_ms", "compute_fixed_ms": 3}. Written as JSON, which is YAML."""
    import dataclasses
    import json

    from quadcal.robot_model.config import RobotModelConfig

    def make(base: str = "a1", **overrides: dict[str, object]) -> ProfileFile:
        sections = json.loads(json.dumps(dataclasses.asdict(RobotModelConfig.zero())))
        for section, values in overrides.items():
            sections[section].update(values)
        path = tmp_path / f"{base}_zero_model.yaml"
        path.write_text(json.dumps({"inherits": base, "name": f"{base}_zero_model", "simulation": sections}))
        return load_profile(str(path))

    return make
