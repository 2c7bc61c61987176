"""--view where no window can open (this machine has no display): one line, exit 2, before anything opens."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def _quadcal(tmp_path: Path, env_display: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")} | env_display
    return subprocess.run([sys.executable, "-m", "quadcal", *args, "--view", "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, env=env, timeout=60)


@pytest.mark.parametrize("display, line", [
    ({}, "quadcal: error: --view: no display for MuJoCo's viewer (DISPLAY and WAYLAND_DISPLAY are unset); "
         "--live or --video show a run without one"),
    ({"DISPLAY": ":97"}, "quadcal: error: --view: MuJoCo's viewer cannot open a window "
                         "(GLFW: X11: Failed to open display :97)"),
])
def test_view_without_a_display_is_a_usage_error(tmp_path, display, line):
    if display and os.path.exists("/tmp/.X11-unix/X97"):
        pytest.skip("an X server listens on :97 here")
    result = _quadcal(tmp_path, display, "drop-test")
    assert (result.returncode, result.stderr.strip().splitlines()) == (2, [line])
    assert not (tmp_path / "run").exists()


def test_view_needs_the_mujoco_backend(tmp_path):
    result = _quadcal(tmp_path, {}, "drop-test", "--backend", "hardware", "--dry-run")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "quadcal: error: --view: only --backend mujoco has a simulation to watch (got --backend hardware; "
        "--live serves any run)"]
