"""Run files: every file in commands/ checks out, parsing errors are one clear line, a run file and the
equivalent command line give the same run."""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import click
import pytest

from quadcal.record.metadata import metadata_value
from quadcal.cli.main import main
from quadcal.errors import InputError
from quadcal.experiments.runner import run_experiment
from quadcal.record.reader import read_log
from quadcal.runfile import command_args, load_runfile, with_overrides

REPO = Path(__file__).resolve().parents[2]
RUN_FILES = sorted((REPO / "commands").glob("*.yaml"))
# wall-clock and CPU-time measurements differ between any two runs
TIMING_METRICS = ("attitude_controller_ms", "attitude_controller_cpu_ms")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "case.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("path", RUN_FILES, ids=[p.name for p in RUN_FILES])
def test_every_command_file_checks_out(path: Path, quadcal: Callable[..., tuple[int, str, str]]) -> None:
    code, out, err = quadcal("run", str(path), "--check")
    assert code == 0, err
    assert out.startswith(f"{path}: ok: quadcal ")


def test_commands_folder_is_not_empty() -> None:
    assert RUN_FILES


@pytest.mark.parametrize("text, needle", [
    ("command: drop-tset\n", "unknown command 'drop-tset' (did you mean 'drop-test'?)"),
    ("command: drop-test\nparams: {heigth: 0.3}\n", "params.heigth: unknown parameter of 'drop-test' "
                                                    "(did you mean 'height'?)"),
    ("command: drop-test\nparams: {pitch_rad: 0.3}\n", "(did you mean 'pitch'?)"),
    ("command: drop-test\nparams: {height: high}\n", "params.height: Invalid value for '--height': "
                                                     "'high' is not a valid float"),
    ("command: run-cimpc\nparams: {horizon: 2.5}\n", "params.horizon: Invalid value for '--horizon'"),
    ("command: drop-test\nparams: {no_wheels: 1}\n", "params.no_wheels: --no-wheels is a flag"),
    ("command: drop-test\nparams: {out: x}\n", "params.out: not a parameter; set it with quadcal run --out"),
    ("command: drop-test\nparms: {}\n", "parms: unknown key (did you mean 'params'?)"),
    ("command: drop-test\nbackend: gazebo\n", "backend: Invalid value for '--backend'"),
    ("command: log\n", "unknown command 'log'"),
    ("params: {}\n", "command: required"),
    ("command: [drop-test\n", "not valid YAML"),
])
def test_bad_run_file_is_one_clear_line(tmp_path: Path, quadcal: Callable[..., tuple[int, str, str]], text: str,
                                        needle: str) -> None:
    path = _write(tmp_path, text)
    code, out, err = quadcal("run", str(path), "--check")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"quadcal: error: {path}: ")
    assert needle in err


def test_missing_run_file(tmp_path: Path, quadcal: Callable[..., tuple[int, str, str]]) -> None:
    code, _, err = quadcal("run", str(tmp_path / "nope.yaml"), "--check")
    assert code == 2 and "run file not found" in err


def test_unknown_profile_fails_the_check(tmp_path: Path, quadcal: Callable[..., tuple[int, str, str]]) -> None:
    code, _, err = quadcal("run", str(_write(tmp_path, "command: drop-test\nprofile: a2\n")), "--check")
    assert code == 2 and "profile 'a2' not found" in err


def _demo_command() -> click.Command:
    @click.command("demo")
    @click.option("--profile", default="a1")
    @click.option("--backend", default="mujoco")
    @click.option("--out", default=None)
    @click.option("--speed", type=float, nargs=3, default=(0.0, 0.0, 0.0))
    @click.option("--wheels/--no-wheels", default=True)
    @click.option("--quiet", is_flag=True)
    @click.option("--tag", multiple=True)
    def demo(**kwargs: object) -> None:
        """Demo."""

    return demo


def test_values_become_the_equivalent_words(tmp_path: Path) -> None:
    path = _write(tmp_path, "command: demo\nprofile: a1_rw\nparams:\n  speed: [0.3, 0, 0]\n  wheels: false\n"
                            "  quiet: true\n  tag: [a, b]\n")
    runfile = load_runfile(path)
    command = _demo_command()
    argv = command_args(runfile, command)
    assert argv == ["--profile", "a1_rw", "--speed", "0.3", "0", "0", "--no-wheels", "--quiet",
                    "--tag", "a", "--tag", "b"]
    parsed = command.make_context("demo", argv).params
    assert parsed["speed"] == (0.3, 0.0, 0.0) and parsed["wheels"] is False and parsed["tag"] == ("a", "b")
    assert command_args(with_overrides(runfile, ("quiet=false", "speed=[1, 2, 3]", "profile=a1")), command) == \
        ["--profile", "a1", "--speed", "1", "2", "3", "--no-wheels", "--tag", "a", "--tag", "b"]
    for value, words in ((True, ["--no-wheels"]), (False, ["--wheels"])):  # the --no-x name as a key
        assert command_args(replace(runfile, profile=None, params={"no_wheels": value}), command) == words
    with pytest.raises(InputError, match="--set speed: expected KEY=VALUE"):
        with_overrides(runfile, ("speed",))
    assert with_overrides(runfile, ("tol=1e-5",)).params["tol"] == 1e-5  # YAML 1.2 float, not the string
    with pytest.raises(InputError, match=r"--set speed=\[1: not valid YAML"):
        with_overrides(runfile, ("speed=[1",))


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """The same short drop test from a run file (with a --set) and from the equivalent command line."""
    root = tmp_path_factory.mktemp("equivalent")
    runfile = root / "short_drop.yaml"
    # the realistic robot, its compute time charged as none: the same seed gives the same run
    (root / "reproducible.yaml").write_text("inherits: a1_rw\nname: a1_rw_reproducible\n"
                                            "simulation:\n  timing: {compute: none}\n")
    runfile.write_text("command: drop-test\nprofile: reproducible.yaml\nparams:\n  height: 0.3\n  pitch: 0.4\n"
                       "  roll: 0.1\n")
    for argv in (["run", str(runfile), "--set", "height=0.2", "--out", str(root / "from_file"), "--json"],
                 ["drop-test", "--profile", str(root / "reproducible.yaml"), "--height", "0.2", "--pitch", "0.4",
                  "--roll", "0.1",
                  "--out", str(root / "from_cli"), "--json"]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 0
    return runfile, root / "from_file", root / "from_cli"


def test_run_file_and_command_line_give_the_same_run(two_runs: tuple[Path, Path, Path]) -> None:
    _, from_file, from_cli = two_runs
    a, b = (json.loads((d / "summary.json").read_text()) for d in (from_file, from_cli))
    assert a["params"] == b["params"] and a["params"]["height_m"] == 0.2
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING_METRICS}  # noqa: E731
    assert strip(a["metrics"]) == strip(b["metrics"])
    assert a["ticks"] == b["ticks"]


@pytest.mark.skipif("extra_metadata" not in inspect.signature(run_experiment).parameters,
                    reason="runner hook for extra metadata not applied yet (see the run-file notes)")
def test_run_file_goes_into_the_log(two_runs: tuple[Path, Path, Path]) -> None:
    runfile, from_file, _ = two_runs
    log = read_log(from_file / "run.mcap")
    section = {k: metadata_value(v) for k, v in log.metadata["runfile"].items()}
    assert section["text"] == runfile.read_text()
    assert section["sha256"] == load_runfile(runfile).sha256
    assert section["overrides"] == ["height=0.2"]
    assert log.attachments[runfile.name] == runfile.read_bytes()
