"""`quadcal log video`: an MP4 of a short drop test, rendered offscreen from its log."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

Cli = Callable[..., tuple[int, str, str]]


def test_video_of_a_drop_test(tmp_path: Path, quadcal: Cli) -> None:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    run = tmp_path / "drop"
    code, _, err = quadcal("drop-test", "--height", "0.2", "--out", str(run))
    assert code == 0, err
    video = tmp_path / "drop.mp4"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}  # the command picks EGL by itself
    proc = subprocess.run([sys.executable, "-m", "quadcal", "log", "video", str(run), "--out", str(video),
                           "--fps", "20"], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(480, 640, 3) for f in reader]
    assert meta["size"] == (640, 480) and meta["fps"] == 20
    assert f"{len(frames)} frames" in proc.stdout and len(frames) >= 8
    assert frames[0].std() > 5  # a picture, not a blank frame
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1  # the robot moved


def test_video_needs_truth_poses(tmp_path: Path, run_log: Callable[..., Path], quadcal: Cli) -> None:
    log = run_log(tmp_path / "x" / "run.mcap", params={}, metrics={}, pitch0_rad=0.1)
    code, _, err = quadcal("log", "video", str(log), "--out", str(tmp_path / "x.mp4"))
    assert code == 2 and "no /truth poses" in err
