"""Fixtures for the run-file, sweep and log-tool tests: the CLI in-process, small synthetic logs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from quadcal.cli.main import main
from quadcal.record.metadata import metadata_section
from quadcal.record.schemas import COMMAND_SCHEMA, STATE_SCHEMA
from quadcal.record.writer import Recorder

CliResult = tuple[int, str, str]


@pytest.fixture
def quadcal(capsys: pytest.CaptureFixture[str]) -> Callable[..., CliResult]:
    """quadcal(*argv) runs the CLI in this process as the console script would: (exit code, stdout, stderr)."""

    def run(*argv: str) -> CliResult:
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_info:
            main(list(argv))
        out, err = capsys.readouterr()
        return int(exit_info.value.code or 0), out, err

    return run


@pytest.fixture(scope="session")
def run_log() -> Callable[..., Path]:
    """run_log(path, params=..., metrics=..., pitch0_rad=...) writes a small runner-shaped log."""
    return write_run_log


def write_run_log(path: Path, *, params: dict, metrics: dict, pitch0_rad: float, command: str = "drop-test",
                  event: str | None = "free fall detected", event_t_s: float = 0.1, ticks: int = 300,
                  mpc: bool = False, provenance: dict[str, str] | None = None) -> Path:
    """A small log laid out as the runner writes it: /state, /command at 1 kHz, one /events message, metadata
    (`provenance`, when given, in the run section)."""
    path.parent.mkdir(parents=True, exist_ok=True)

    def section(values: dict) -> dict[str, str]:
        return metadata_section(values)

    run = {"command": command, "profile": "a1_rw", "backend": "mujoco", "seed": 0}
    if provenance is not None:
        run["provenance"] = provenance
    metadata = {"run": section(run),
                "params": section(params), "profile": {"resolved": "{}"}}
    # a fixed time origin: the same bytes every session, so a byte the fault tests flip is the same byte
    with Recorder(path, metadata=metadata, chunk_size_bytes=4096, time_origin_ns=1_766_000_000_000_000_000) as rec:
        rec.add_channel("/state", "quadcal.SensorState", STATE_SCHEMA)
        rec.add_channel("/command", "quadcal.Command", COMMAND_SCHEMA)
        if mpc:
            rec.add_channel("/mpc", "quadcal.mpc", {"type": "object"})
        for i in range(ticks):
            t_s = i * 1e-3
            pitch = pitch0_rad * (1.0 if t_s < event_t_s else np.exp(-(t_s - event_t_s) * 10.0))
            t_ns = i * 1_000_000
            rec.write("/state", t_ns, {"t_s": t_s, "imu_quat_wxyz": [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]})
            rec.write("/command", t_ns, {"tau_wheel_nm": [0.0, -pitch]})
            if mpc:
                rec.write("/mpc", t_ns, {"solve_ms": 1.0 + pitch})
            if event is not None and i == int(round(event_t_s * 1e3)):
                rec.log_event(t_ns, f"{event}: pitch {pitch:.3f} rad")
        rec.add_metadata("metrics", section(metrics))
        rec.add_metadata("outcome", section({"duration_s": ticks * 1e-3, "ticks": ticks, "safety_stop": None,
                                             "interrupted": False, "wall_time_s": 0.1}))
    return path
