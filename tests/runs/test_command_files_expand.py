"""Every run file in commands/ expands, through its command's own click parser, to the command line it stands
for (written out by hand below); a flag that defaults to off takes `false` and `true`, in the file, in a --set
and in every sweep point; the shipped sweeps plan every point."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import click
import pytest

from quadcal.cli.main import cli
from quadcal.cli.run import checked_sweep
from quadcal.runfile import check_args, command_args, load_runfile, with_overrides

COMMANDS = Path(__file__).resolve().parents[2] / "commands"
SIM = ["--profile", "a1_rw", "--backend", "mujoco"]
TROT = SIM + ["--gait", "trot", "--speed", "0.3"]
IMPULSE = TROT + ["--duration", "6.0", "--push-axis", "y", "--push-at-s", "3.6", "--push-duration-s", "0.05"]

# (file, --set assignments, the equivalent command line after the command's name)
EXPANSIONS = [
    ("beam_walk_seeds.yaml", (), SIM + ["--speed", "0.2", "--push-n", "15"]),
    ("beam_walk_seeds.yaml", ("no_wheels=false", "com_error_mm=10", "seed=3"),
     SIM + ["--speed", "0.2", "--push-n", "15", "--com-error-mm", "10", "--seed", "3"]),
    ("beam_walk_seeds.yaml", ("no_wheels=true", "com_error_mm=0", "seed=0"),
     SIM + ["--speed", "0.2", "--push-n", "15", "--no-wheels", "--com-error-mm", "0", "--seed", "0"]),
    ("beam_walk_width.yaml", (), SIM + ["--speed", "0.2"]),
    ("beam_walk_width.yaml", ("beam_width=0.025", "push_n=15"),
     SIM + ["--speed", "0.2", "--beam-width", "0.025", "--push-n", "15"]),
    ("calibrate_com_montecarlo.yaml", (), SIM + ["--tolerance-mm", "1.0", "--t-thres", "0.4", "--tilt-deg", "10.0"]),
    ("calibrate_com_montecarlo.yaml", ("sim_payload=[1.5, 0.01, -0.02, 0.03]", "seed=7"),
     SIM + ["--tolerance-mm", "1.0", "--t-thres", "0.4", "--tilt-deg", "10.0",
            "--sim-payload", "1.5", "0.01", "-0.02", "0.03", "--seed", "7"]),
    ("drop_test_pitch.yaml", (), SIM + ["--height", "0.5", "--roll", "0.0", "--pitch", "0.6"]),
    ("drop_test_roll.yaml", (), SIM + ["--height", "0.5", "--roll", "0.6", "--pitch", "0.0"]),
    ("drop_test_sweep.yaml", (), SIM + ["--height", "0.3"]),
    ("drop_test_sweep.yaml", ("no_wheels=false", "height=0.2", "pitch=0.45", "roll=-0.05", "seed=2"),
     SIM + ["--height", "0.2", "--pitch", "0.45", "--roll", "-0.05", "--seed", "2"]),
    ("drop_test_sweep.yaml", ("no_wheels=true", "height=0.3"),
     SIM + ["--height", "0.3", "--no-wheels"]),
    ("run_cimpc_trot.yaml", (), ["--profile", "a1", "--backend", "mujoco", "--policy", "trot", "--duration", "10"]),
    ("run_mpc_impulse_sweep.yaml", (), IMPULSE),
    ("run_mpc_impulse_sweep.yaml", ("no_wheels=false", "push_n=300"), IMPULSE + ["--push-n", "300"]),
    ("run_mpc_impulse_sweep.yaml", ("no_wheels=true", "push_n=700"), IMPULSE + ["--no-wheels", "--push-n", "700"]),
    ("run_mpc_trot.yaml", (), TROT + ["--duration", "10.0"]),
]
# Points per shipped sweep, from each file's sweep section: grid sizes times seeds.
SWEEP_POINTS = {"beam_walk_seeds.yaml": 2 * 2 * 10, "beam_walk_width.yaml": 8 * 2,
                "calibrate_com_montecarlo.yaml": 20, "drop_test_sweep.yaml": 2 * 2 * 4,
                "run_mpc_impulse_sweep.yaml": 2 * 9 * 5}


def _command(name: str) -> click.Command:
    command = cli.get_command(click.Context(cli), name)
    assert command is not None
    return command


def test_every_command_file_is_listed() -> None:
    assert {name for name, _, _ in EXPANSIONS} == {p.name for p in COMMANDS.glob("*.yaml")}
    assert set(SWEEP_POINTS) == {p.name for p in COMMANDS.glob("*.yaml") if load_runfile(p).sweep}


@pytest.mark.parametrize("name, assignments, expected", EXPANSIONS,
                         ids=[f"{n}{'+' if a else ''}{','.join(a)}" for n, a, _ in EXPANSIONS])
def test_command_file_expands_to_its_command_line(name: str, assignments: tuple[str, ...],
                                                  expected: list[str]) -> None:
    runfile = with_overrides(load_runfile(COMMANDS / name), assignments)
    command = _command(runfile.command)
    argv = command_args(runfile, command)
    assert argv == expected
    parsed = check_args(runfile, command, argv).params
    assert parsed == command.make_context(runfile.command, list(expected)).params  # the same parameter objects
    if "no_wheels" in parsed:
        assert parsed["no_wheels"] is ("no_wheels=true" in assignments)


@pytest.mark.parametrize("value, words", [("false", []), ("true", ["--no-wheels"])])
def test_a_flag_that_defaults_off_takes_false_and_true(tmp_path: Path, value: str, words: list[str]) -> None:
    path = tmp_path / "drop.yaml"
    path.write_text(f"command: drop-test\nparams:\n  height: 0.3\n  no_wheels: {value}\n")
    command = _command("drop-test")
    argv = command_args(load_runfile(path), command)
    assert argv == ["--height", "0.3", *words]
    assert check_args(load_runfile(path), command, argv).params["no_wheels"] is (value == "true")


@pytest.mark.parametrize("value", ["false", "true"])
def test_run_with_no_wheels_set_either_way_checks_out(quadcal: Callable[..., tuple[int, str, str]],
                                                      value: str) -> None:
    path = COMMANDS / "drop_test_sweep.yaml"
    code, out, err = quadcal("run", str(path), "--set", f"no_wheels={value}", "--check")
    assert code == 0, err
    assert out.rstrip().endswith("--height 0.3" + (" --no-wheels" if value == "true" else "")
                                 + "; sweep of 16 runs")


@pytest.mark.parametrize("name", sorted(SWEEP_POINTS))
def test_shipped_sweep_plans_every_point(tmp_path: Path, name: str) -> None:
    """What `quadcal sweep --check FILE` does: every point parsed and checked by the command."""
    runfile = load_runfile(COMMANDS / name)
    _, tasks = checked_sweep(runfile, click.Context(cli), tmp_path, full=True)
    assert len(tasks) == SWEEP_POINTS[name]
    if "no_wheels" in (runfile.sweep or {}).get("grid", {}):
        assert {t.values["no_wheels"] for t in tasks} == {False, True}
