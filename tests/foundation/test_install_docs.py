"""The README's two set-up commands install from the lock, CI runs the README's test command, and the lock
satisfies the ranges pyproject.toml declares (read here with `packaging`, not with the installer)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]


def _setup_commands() -> list[str]:
    """The bash blocks of the README's "Set up and run" section, in order."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Set up and run", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def _lock_pins() -> dict[str, list[tuple[str, str]]]:
    """name -> [(version, environment marker)] from requirements.lock (a universal lock may fork on markers)."""
    pins: dict[str, list[tuple[str, str]]] = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        if line and not line.startswith((" ", "#")):
            requirement = Requirement(line)
            (spec,) = requirement.specifier
            assert spec.operator == "==", line
            marker = str(requirement.marker) if requirement.marker else ""
            pins.setdefault(canonicalize_name(requirement.name), []).append((spec.version, marker))
    return pins


def test_both_readme_commands_install_from_the_lock() -> None:
    run_job, run_tests = _setup_commands()[:2]
    assert run_job.startswith("pip install -r requirements.lock -e . && quadcal ")
    assert run_tests == 'pip install -r requirements.lock -e ".[test]" && python -m pytest'


def test_ci_runs_the_readme_test_command_in_a_loopback_namespace() -> None:
    install, test = _setup_commands()[1].split(" && ")
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert install in ci
    assert f"  loopback_only {test}" in ci
    assert any(line.strip().startswith("unshare -n ") for line in ci)


def test_every_declared_dependency_is_pinned_inside_its_range() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    pins = _lock_pins()
    for requirement in declared:
        versions = pins.get(canonicalize_name(requirement.name))
        assert versions, f"{requirement.name} is not in requirements.lock"
        for version, _marker in versions:
            assert requirement.specifier.contains(version), f"{requirement.name}=={version} outside {requirement}"
        upper = [s for s in requirement.specifier if s.operator == "<"]
        assert upper, f"{requirement} has no upper bound"


def test_ci_fetches_the_node_packages_the_foxglove_test_reads_with() -> None:
    """The suite runs without a registry: CI installs the test's npm packages beforehand, the same ones."""
    test = (ROOT / "tests" / "record" / "test_foxglove_log.py").read_text()
    packages = re.search(r"^NODE_PACKAGES = \((.*?)\)$", test, flags=re.M)
    assert packages is not None
    names = re.findall(r'"([^"]+)"', packages.group(1))
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert f"timeout 300 npm install --no-audit --no-fund --prefix .cache/node {' '.join(names)} \\" in ci
