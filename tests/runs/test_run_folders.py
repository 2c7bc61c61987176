"""Run folders are one run's: a second run on a folder in use fails at once (exit 2, one line) and leaves the
first run's log whole; a folder holding a finished run is refused unless --overwrite, which deletes that run's
outputs (and nothing else) first but never the profile the new run reads."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader

from quadcal.run_folder import claim_run_folder

Cli = Callable[..., tuple[int, str, str]]
SHORT_DROP = ("drop-test", "--height", "0.2")


def _stock_count(log: Path) -> int:
    """Messages in a log, read with the stock mcap reader alone; they must agree with its statistics."""
    with open(log, "rb") as f:
        reader = make_reader(f)
        count = sum(1 for _ in reader.iter_messages())
        assert reader.get_summary().statistics.message_count == count
        return count


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_a_second_run_on_the_same_folder_fails_at_once_and_the_first_log_stays_whole(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-m", "quadcal", "run-mpc", "--duration", "10", "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # ~20 s: still running
    try:
        deadline = time.monotonic() + 60
        while not (out / "run.mcap").exists():
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.02)
        second = subprocess.run([sys.executable, "-m", "quadcal", *SHORT_DROP, "--out", str(out)],
                                capture_output=True, text=True, timeout=60)
        assert first.poll() is None  # the second one was refused while the first was running
        first.send_signal(signal.SIGINT)
        _, first_err = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    assert second.returncode == 2
    assert _one_line(second.stderr) == f"quadcal: error: --out {out}: another run is using this folder"
    assert first.returncode == 130, first_err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["command"] == "run-mpc" and _stock_count(out / "run.mcap") > summary["ticks"] >= 0


def test_the_lock_is_the_folder_held_not_a_file_left_behind(tmp_path: Path, quadcal: Cli) -> None:
    out = tmp_path / "run"
    with claim_run_folder(out):
        code, _, err = quadcal(*SHORT_DROP, "--out", str(out))
        assert code == 2 and "another run is using this folder" in _one_line(err)
    assert list(out.iterdir()) == []  # no lock file, nothing written by the refused run


def _finished_run(folder: Path) -> dict[str, bytes]:
    """A folder as a finished run leaves it (fake contents), plus a note of the user's."""
    folder.mkdir()
    files = {"run.mcap": b"old log", "summary.json": b"{}", "report.md": b"# old", "old_plot.png": b"png",
             "notes.txt": b"mine"}
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return files


def test_a_finished_run_is_refused_without_overwrite(tmp_path: Path, quadcal: Cli) -> None:
    out = tmp_path / "run"
    files = _finished_run(out)
    code, _, err = quadcal(*SHORT_DROP, "--out", str(out))
    assert code == 2
    assert _one_line(err) == (f"quadcal: error: --out {out}: holds another run (run.mcap); give --overwrite to "
                              "replace it, or another folder")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == files


def test_overwrite_deletes_the_old_run_outputs_and_keeps_other_files(tmp_path: Path, quadcal: Cli) -> None:
    out = tmp_path / "run"
    _finished_run(out)
    code, _, err = quadcal(*SHORT_DROP, "--out", str(out), "--overwrite")
    assert code == 0, err
    names = {p.name for p in out.iterdir()}
    assert "old_plot.png" not in names and (out / "notes.txt").read_bytes() == b"mine"
    assert names == {"run.mcap", "summary.json", "report.md", "drop_test.png", "notes.txt"}
    assert json.loads((out / "summary.json").read_text())["command"] == "drop-test"
    assert _stock_count(out / "run.mcap") > 0


def test_overwrite_never_deletes_the_profile_the_run_reads(tmp_path: Path, quadcal: Cli) -> None:
    out = tmp_path / "run"
    files = _finished_run(out)
    profile = out / "calibrated_profile.yaml"
    profile.write_text("inherits: a1_rw\nname: calibrated\n")
    files["calibrated_profile.yaml"] = profile.read_bytes()
    code, _, err = quadcal(*SHORT_DROP, "--profile", str(profile), "--out", str(out), "--overwrite")
    assert code == 2 and "would delete calibrated_profile.yaml" in _one_line(err)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == files


def test_overwrite_deletes_a_symlinked_log_not_what_it_points_to(tmp_path: Path, quadcal: Cli) -> None:
    elsewhere = tmp_path / "precious.mcap"
    elsewhere.write_bytes(b"someone else's log")
    out = tmp_path / "run"
    out.mkdir()
    (out / "run.mcap").symlink_to(elsewhere)
    code, _, err = quadcal(*SHORT_DROP, "--out", str(out))
    assert code == 2 and "holds another run (run.mcap)" in _one_line(err)
    code, _, err = quadcal(*SHORT_DROP, "--out", str(out), "--overwrite")
    assert code == 0, err
    assert elsewhere.read_bytes() == b"someone else's log" and not (out / "run.mcap").is_symlink()
    assert _stock_count(out / "run.mcap") > 0
