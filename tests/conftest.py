"""Shared fixtures (the shipped robot profiles, loaded once; a writer for throw-away profile YAML files) and the
scheduling of the tests that pass by the wall clock under pytest-xdist."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Callable, Iterator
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


# Tests whose pass depends on the wall clock: a client paced at 1 kHz against an emulator (its watchdog, reply
# waits and link trust), signals sent at a moment, progress lines on a timer, a live server. Under pytest-xdist they
# run one at a time on one worker (`--dist loadgroup`), and ahead of the tests that only compute on the other worker
# (WALL_CLOCK_NICE, where the user may raise priority: as root in CI), as a robot's computer runs its control loop.
WALL_CLOCK_PATHS = ("hardware_backend/", "hardware/", "record/test_live.py", "record/test_record_writer.py",
                    "experiments/test_run_end_signals.py", "experiments/test_step_timing.py",
                    "foundation/test_progress.py", "foundation/test_runner_interrupt.py",
                    "foundation/test_stop_signals.py", "runs/test_run_folders.py")
WALL_CLOCK_NICE = -10


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "wall_clock: passes or fails by the wall clock (see tests/conftest.py)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    tests_dir = Path(__file__).parent
    for item in items:
        if item.path.relative_to(tests_dir).as_posix().startswith(WALL_CLOCK_PATHS):
            item.add_marker(pytest.mark.wall_clock)
            item.add_marker(pytest.mark.xdist_group("wall_clock"))


@pytest.fixture(autouse=True)
def _wall_clock_priority(request: pytest.FixtureRequest) -> Iterator[None]:
    """A wall-clock test runs at WALL_CLOCK_NICE, and so do the processes it starts; the priority before it comes
    back after it. Without the permission to raise priority, it runs as it is."""
    if request.node.get_closest_marker("wall_clock") is None:
        yield
        return
    before = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, WALL_CLOCK_NICE)
    except PermissionError:
        yield
        return
    try:
        yield
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)
