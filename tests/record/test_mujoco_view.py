"""--view: on a display (a virtual X server, Xvfb, where installed) the viewer draws the run and the process ends
cleanly; where no window can open, one line, exit 2, before anything opens."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

SCREEN = (320, 240)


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


@pytest.fixture
def x_display() -> Iterator[str]:
    """A private virtual X server (Xvfb picks a free display number and reports it), killed after the test."""
    if shutil.which("Xvfb") is None:
        pytest.skip("no Xvfb here (apt install xvfb): the viewer cannot be shown")
    read_fd, write_fd = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
                               "-nolisten", "tcp"], pass_fds=(write_fd,), stderr=subprocess.DEVNULL)
    os.close(write_fd)
    with os.fdopen(read_fd) as numbers:
        display = f":{numbers.readline().strip()}"
    try:
        yield display
    finally:
        server.kill()
        server.wait()


def _screen(display: str) -> np.ndarray:
    """The X screen now, (height, width, 3) uint8, grabbed by ffmpeg's x11grab (an independent reader)."""
    grab = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-f", "x11grab", "-draw_mouse", "0",
                           "-video_size", f"{SCREEN[0]}x{SCREEN[1]}", "-i", display, "-frames:v", "1",
                           "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], capture_output=True, timeout=30)
    assert grab.returncode == 0, grab.stderr
    return np.frombuffer(grab.stdout, np.uint8).reshape(SCREEN[1], SCREEN[0], 3)


def test_view_draws_the_run_and_the_process_ends_cleanly(tmp_path, x_display):
    """The empty screen is one colour; while the run goes, the viewer's window shows a scene of many; the command
    then exits 0 with its summary and no X error (MuJoCo's close, not waited for, left one at exit)."""
    assert np.ptp(_screen(x_display)) == 0
    env = {k: v for k, v in os.environ.items() if k != "WAYLAND_DISPLAY"} | {"DISPLAY": x_display}
    run = subprocess.Popen([sys.executable, "-m", "quadcal", "run-mpc", "--duration", "3", "--view", "--quiet",
                            "--out", str(tmp_path / "run")], env=env, stderr=subprocess.PIPE, text=True)
    colours = 1
    while run.poll() is None and colours < 100:
        colours = len(np.unique(_screen(x_display).reshape(-1, 3), axis=0))
        time.sleep(0.2)
    _, stderr = run.communicate(timeout=60)
    assert colours >= 100, "the viewer never drew a scene"
    assert run.returncode == 0 and stderr == "", stderr
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["metrics"]["fell"] is False
