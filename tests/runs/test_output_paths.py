"""Run files and sweeps name output files only inside their run folder; only the command line names a path
anywhere."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

Cli = Callable[..., tuple[int, str, str]]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "case.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("key, value", [
    ("write_profile", "/tmp/elsewhere.yaml"),
    ("write_profile", "../escape.yaml"),
    ("write_profile", "sub/../../escape.yaml"),
    ("video", "/tmp/video.mp4"),
    ("write_profile", "[a.yaml, b.yaml]"),
])
def test_a_run_file_output_outside_the_run_folder_is_refused(tmp_path: Path, quadcal: Cli, key: str,
                                                              value: str) -> None:
    command = "drop-test" if key == "video" else "calibrate-com"
    path = _write(tmp_path, f"command: {command}\nparams:\n  {key}: {value}\n")
    code, _, err = quadcal("run", str(path), "--check")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{path}: params.{key}: expected a file name inside the run folder" in err


def test_a_run_file_output_goes_inside_the_run_folder(tmp_path: Path, quadcal: Cli) -> None:
    path = _write(tmp_path, "command: calibrate-com\nparams:\n  write_profile: sub/cal.yaml\n  tolerance_mm: 2\n")
    out = tmp_path / "run"
    code, stdout, err = quadcal("run", str(path), "--out", str(out), "--check")
    assert code == 0, err
    assert stdout.strip() == (f"{path}: ok: quadcal calibrate-com --tolerance-mm 2 --write-profile {out}/sub/cal.yaml "
                              f"--out {out}")


def test_without_out_the_output_goes_into_the_default_run_folder(tmp_path: Path, quadcal: Cli) -> None:
    path = _write(tmp_path, "command: drop-test\nparams: {video: drop.mp4}\n")
    code, stdout, err = quadcal("run", str(path), "--check")
    assert code == 0, err
    words = stdout.split()
    out = words[words.index("--out") + 1]
    assert Path(out).parent == Path("logs") and out.endswith("_drop-test_a1_rw")
    assert words[words.index("--video") + 1] == f"{out}/drop.mp4"


def test_a_sweep_point_outside_the_run_folder_stops_the_sweep_before_running(tmp_path: Path, quadcal: Cli) -> None:
    path = _write(tmp_path, "command: calibrate-com\nsweep:\n  grid: {write_profile: [a.yaml, /tmp/b.yaml]}\n")
    code, _, err = quadcal("run", str(path), "--check")
    assert code == 2 and "params.write_profile: expected a file name inside the run folder" in err, err
    code, _, err = quadcal("sweep", str(path), "--out", str(tmp_path / "sweep"))
    assert code == 2 and "params.write_profile: expected a file name inside the run folder" in err, err
    assert not (tmp_path / "sweep").exists()


def test_overwrite_is_for_the_command_line_only(tmp_path: Path, quadcal: Cli) -> None:
    path = _write(tmp_path, "command: drop-test\nparams: {overwrite: true}\n")
    code, _, err = quadcal("run", str(path), "--check")
    assert code == 2 and "params.overwrite: not a parameter; set it with quadcal run --overwrite" in err, err
