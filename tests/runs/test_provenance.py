"""Runs say what made them: a real run's summary.json and log carry the versions, the commit and the CPU (each
checked against a second source), and `quadcal log compare` warns, in one line, when two runs differ in them."""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from packaging.version import Version

from quadcal.provenance import provenance
from quadcal.record.reader import read_log

Cli = Callable[..., tuple[int, str, str]]
REPO = Path(__file__).resolve().parents[2]
METRICS = {"touchdown_attitude_error_rad": {"norm": 0.05}}
PARAMS = {"height_m": 0.3, "pitch_rad": 0.4}


@pytest.fixture(scope="module")
def short_drop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from quadcal.cli.main import main

    out = tmp_path_factory.mktemp("provenance") / "drop"
    with pytest.raises(SystemExit) as exit_info:
        main(["drop-test", "--height", "0.2", "--pitch", "0.3", "--out", str(out)])
    assert exit_info.value.code == 0
    return out


def _library_versions() -> dict[str, str]:
    """The same libraries' versions from the modules themselves (not from the installed metadata)."""
    import can
    import mcap
    import mujoco
    import numba
    import numpy
    import osqp
    import pinocchio
    import scipy

    return {"numpy": numpy.__version__, "scipy": scipy.__version__, "mujoco": mujoco.__version__,
            "pin": pinocchio.__version__, "osqp": osqp.__version__, "numba": numba.__version__,
            "python-can": can.__version__, "mcap": mcap.__version__}


def test_summary_and_log_record_what_made_the_run(short_drop: Path) -> None:
    summary = json.loads((short_drop / "summary.json").read_text())
    record = summary["provenance"]
    assert all(isinstance(v, str) for v in record.values())
    assert json.loads(read_log(short_drop / "run.mcap").metadata["run"]["provenance"]) == record
    for name, version in _library_versions().items():  # a wheel's post-release tag is not in __version__
        assert Version(record[name]).release == Version(version).release, name
    assert record["quadcal_version"] == summary["version"]
    assert record["python"] == ".".join(map(str, sys.version_info[:3]))
    cpuinfo = Path("/proc/cpuinfo").read_text().splitlines()
    assert record["cpu_cores"] == str(sum(line.startswith("processor") for line in cpuinfo))
    models = {line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")}
    assert record["cpu_model"] in (models or {platform.processor() or "unknown"})  # ARM kernels name no model
    if (REPO / ".git").exists():  # run from a checkout (as CI does)
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
        assert record["git_commit"] == head.stdout.strip()
        changed = subprocess.run(["git", "-C", str(REPO), "diff", "--quiet", "HEAD"]).returncode == 1
        assert record["git_dirty"] == ("true" if changed else "false")


def test_provenance_is_collected_once_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    first = provenance()
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: pytest.fail("git asked again"))
    first["numpy"] = "edited"  # a caller's copy: the record stays as collected
    assert provenance()["numpy"] != "edited" and provenance() == provenance()


def _two_logs(tmp_path: Path, run_log: Callable[..., Path], second: dict[str, str] | None) -> list[str]:
    base = provenance()
    a = run_log(tmp_path / "a" / "run.mcap", params=PARAMS, metrics=METRICS, pitch0_rad=0.4, provenance=base)
    b = run_log(tmp_path / "b" / "run.mcap", params=PARAMS, metrics=METRICS, pitch0_rad=0.4,
                provenance=base if second is None else {**base, **second})
    return [str(a.parent), str(b.parent)]


def test_compare_warns_once_when_one_version_differs(tmp_path: Path, run_log: Callable[..., Path],
                                                    quadcal: Cli) -> None:
    code, out, err = quadcal("log", "compare", *_two_logs(tmp_path, run_log, {"numpy": "1.26.4"}))
    assert code == 0
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadcal: warning: ")
    assert f"b: numpy {provenance()['numpy']} vs 1.26.4" in lines[0] and "scipy" not in lines[0]
    assert "warning" not in out


def test_compare_names_a_commit_that_differs(tmp_path: Path, run_log: Callable[..., Path], quadcal: Cli) -> None:
    _, _, err = quadcal("log", "compare", *_two_logs(tmp_path, run_log, {"git_commit": "0" * 40, "git_dirty": "true"}))
    assert len(err.splitlines()) == 1 and f"git_commit {provenance().get('git_commit', 'absent')} vs {'0' * 40}" in err


def test_compare_is_quiet_for_runs_made_alike(tmp_path: Path, run_log: Callable[..., Path], quadcal: Cli) -> None:
    code, _, err = quadcal("log", "compare", *_two_logs(tmp_path, run_log, None))
    assert code == 0 and err == ""
