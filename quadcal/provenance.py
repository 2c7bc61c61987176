"""What made a run: quadcal's version and git state, Python and the libraries the numbers depend on, the CPU.

`provenance()` is a flat mapping of strings, the same for every run of one process (computed once), recorded
in each log's `run` metadata and in summary.json under "provenance". `provenance_warning` names the keys in
which runs' records disagree, so that a comparison can say its numbers may differ for that reason.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import subprocess
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path

from quadcal import __version__

# Distributions whose versions are recorded: those whose floating point or timing a run's numbers depend on.
LIBRARIES = ("numpy", "scipy", "mujoco", "pin", "osqp", "numba", "python-can", "mcap")
GIT_TIMEOUT_S = 2.0
UNKNOWN = "unknown"


def provenance() -> dict[str, str]:
    """quadcal_version; git_commit and git_dirty ("true"/"false") when quadcal runs from a git checkout;
    python; one key per library in LIBRARIES ("not installed" when absent); cpu_model, cpu_cores."""
    return dict(_collect())  # a copy: the cached record stays as collected


@functools.cache
def _collect() -> dict[str, str]:
    out = {"quadcal_version": __version__}
    out.update(_git_state(Path(__file__).resolve().parent.parent))
    out["python"] = platform.python_version()
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["cpu_model"] = _cpu_model()
    out["cpu_cores"] = str(os.cpu_count() or UNKNOWN)
    return out


def provenance_warning(labels: Sequence[str], records: Sequence[Mapping[str, str] | None]) -> str | None:
    """One line naming, for every run whose record differs from the first recorded one, the keys that differ
    ('label: key A vs B, ...'); None when all recorded runs agree (runs without a record are left out)."""
    recorded = [(label, record) for label, record in zip(labels, records) if record is not None]
    if len(recorded) < 2:
        return None
    (first_label, first), parts = recorded[0], []
    for label, record in recorded[1:]:
        keys = list(first) + [k for k in record if k not in first]
        changed = [f"{k} {first.get(k, 'absent')} vs {record.get(k, 'absent')}" for k in keys
                   if first.get(k) != record.get(k)]
        if changed:
            parts.append(f"{label}: " + ", ".join(changed))
    if not parts:
        return None
    return f"the runs were made by different software or machines (against {first_label}): " + "; ".join(parts)


def logged_provenance(run_section: Mapping[str, str]) -> dict[str, str] | None:
    """The record from a log's `run` metadata section (its values are JSON text), or None if it has none."""
    text = run_section.get("provenance")
    if text is None:
        return None
    try:
        record = json.loads(text)
    except ValueError:
        return None
    return {str(k): str(v) for k, v in record.items()} if isinstance(record, dict) else None


def _git_state(source_root: Path) -> dict[str, str]:
    """The checkout's commit and whether its tree differs from it; nothing outside a checkout or without git."""
    if not (source_root / ".git").exists():  # an installed copy: site-packages is no checkout
        return {}
    try:
        commit = _git(source_root, "rev-parse", "HEAD")
        status = _git(source_root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"git_commit": commit, "git_dirty": "true" if status else "false"}


def _git(cwd: Path, *args: str) -> str:
    done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=GIT_TIMEOUT_S,
                          stdin=subprocess.DEVNULL, check=True)
    return done.stdout.strip()


def _cpu_model() -> str:
    """The first 'model name' of /proc/cpuinfo (Linux), else what the platform module knows."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, sep, value = line.partition(":")
                if sep and key.strip() == "model name":
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or UNKNOWN
