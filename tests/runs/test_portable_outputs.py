"""A run's files (summary.json, report.md, the log's metadata) name no folder of this machine that the user did
not type: the profile by name, model files relative to quadcal's data root."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from quadcal.record.reader import read_log
from quadcal.resources import data_root

Cli = Callable[..., tuple[int, str, str]]


def test_a_run_folder_names_no_absolute_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, quadcal: Cli) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = quadcal("drop-test", "--height", "0.2", "--out", "run")
    assert code == 0, err
    machine = [str(tmp_path), str(tmp_path.resolve()), str(data_root()), str(data_root().resolve())]
    for name in ("summary.json", "report.md"):
        text = (tmp_path / "run" / name).read_text()
        assert not [m for m in machine if m in text], name
    log = read_log(tmp_path / "run" / "run.mcap")
    found = [(s, k) for s, section in log.metadata.items() for k, v in section.items() if any(m in v for m in machine)]
    assert found == []
    assert log.metadata["run"]["profile_ref"] == "a1_rw"  # a plain string, not JSON text
    model = json.loads(log.metadata["profile"]["resolved"])["model"]
    assert model["robot_mjcf"] == "models/a1.xml" and (data_root() / model["robot_mjcf"]).is_file()
