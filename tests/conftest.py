"""Shared fixtures (the shipped robot profiles, loaded once; a writer for throw-away profile YAML files) and the
scheduling of the tests that pass by the wall clock under pytest-xdist."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import sys
import tempfile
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


# Tests whose pass depends on the wall clock: a client paced at 1 kHz against an emulator or a robot thread (its
# watchdog, reply waits and link trust), signals sent at a moment, progress lines on a timer, a live server. Under
# pytest-xdist they all go to one worker (`--dist loadgroup`) and run alone: the other workers finish the test they
# are in and start no other until the group is done (`_alone`), so each sees the machine a serial run gave it. It also
# runs at WALL_CLOCK_NICE where the user may raise priority (as root in CI), as a robot's computer runs its loop.
WALL_CLOCK_PATHS = ("hardware_backend/", "hardware/", "record/test_live.py", "record/test_record_writer.py",
                    "record/test_mujoco_view.py", "record/test_foxglove_log.py", "experiments/test_run_end_signals.py",
                    "experiments/test_step_timing.py", "foundation/test_progress.py",
                    "foundation/test_runner_interrupt.py", "foundation/test_stop_signals.py",
                    "runs/test_run_folders.py")
WALL_CLOCK_NICE = -10
# A test's robot thread stands in for a machine of its own: with Python's 5 ms switch interval it waits for the
# client thread's GIL up to 5 ms (while the client spins to a tick deadline), and a robot that answers in 0.8 ms
# answers in 5
WALL_CLOCK_SWITCH_S = 1e-4
# The folder of this run's readers-writer lock (`_alone`): made by the xdist controller before its workers start
# (they inherit its environment), removed when it ends
LOCK_DIR_ENV = "QUADCAL_TEST_LOCK_DIR"


def _is_xdist_controller(config: pytest.Config) -> bool:
    return not hasattr(config, "workerinput") and bool(getattr(config.option, "numprocesses", None))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "wall_clock: passes or fails by the wall clock (see tests/conftest.py)")
    if _is_xdist_controller(config):
        os.environ[LOCK_DIR_ENV] = tempfile.mkdtemp(prefix="quadcal-tests-")


def pytest_unconfigure(config: pytest.Config) -> None:
    if _is_xdist_controller(config) and LOCK_DIR_ENV in os.environ:
        shutil.rmtree(os.environ.pop(LOCK_DIR_ENV), ignore_errors=True)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    tests_dir = Path(__file__).parent
    for item in items:
        if item.path.relative_to(tests_dir).as_posix().startswith(WALL_CLOCK_PATHS):
            item.add_marker(pytest.mark.wall_clock)
            item.add_marker(pytest.mark.xdist_group("wall_clock"))


@contextlib.contextmanager
def _alone(lock_dir: Path, exclusive: bool) -> Iterator[None]:
    """A readers-writer lock over the xdist workers of a test run (flock on two files in its `lock_dir`):
    exclusive for a wall-clock test, shared for the others. The turnstile, held by a wall-clock test while it
    waits, keeps the other workers from taking the shared lock anew meanwhile (flock alone could starve it)."""
    with (open(lock_dir / "turnstile", "a") as turnstile, open(lock_dir / "lock", "a") as lock):
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        finally:
            fcntl.flock(turnstile, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@contextlib.contextmanager
def _wall_clock_scheduling(nice: int) -> Iterator[None]:
    """This thread (and what it starts) at `nice`, where allowed, and a GIL switch interval of WALL_CLOCK_SWITCH_S;
    both as before after it."""
    before_nice, before_switch_s = os.getpriority(os.PRIO_PROCESS, 0), sys.getswitchinterval()
    sys.setswitchinterval(WALL_CLOCK_SWITCH_S)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
        reniced = True
    except PermissionError:
        reniced = False
    try:
        yield
    finally:
        sys.setswitchinterval(before_switch_s)
        if reniced:
            os.setpriority(os.PRIO_PROCESS, 0, before_nice)


_exclusive: contextlib.ExitStack | None = None  # this worker's exclusive lock, held over its wall-clock tests in a row


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """Around a test's whole protocol (set-up of the fixtures it is first to need, call, tear-down). A worker keeps
    the exclusive lock from its first wall-clock test to the last of those in a row (xdist sends the group
    together), so the other workers wait for the group once, not between its tests."""
    global _exclusive
    wall_clock = item.get_closest_marker("wall_clock") is not None
    lock_dir = Path(os.environ[LOCK_DIR_ENV]) if "PYTEST_XDIST_WORKER" in os.environ else None
    with contextlib.ExitStack() as stack:
        if lock_dir is not None and not wall_clock:
            stack.enter_context(_alone(lock_dir, exclusive=False))
        if lock_dir is not None and wall_clock and _exclusive is None:
            _exclusive = contextlib.ExitStack()
            _exclusive.enter_context(_alone(lock_dir, exclusive=True))
        if wall_clock:
            stack.enter_context(_wall_clock_scheduling(WALL_CLOCK_NICE))
        try:
            return (yield)
        finally:
            if _exclusive is not None and (nextitem is None or nextitem.get_closest_marker("wall_clock") is None):
                _exclusive.close()
                _exclusive = None
