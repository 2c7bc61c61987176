"""Experiment options are built from the Params fields: same defaults as the dataclass, the option names the
README and commands/ use, range checks that name the option, and the flag and schedule rules."""

from __future__ import annotations

import dataclasses

import click
import pytest

from quadcal.cli.main import cli
from quadcal.cli.params_options import params_from_options
from quadcal.errors import InputError
from quadcal.experiments.registry import EXPERIMENTS
from quadcal.experiments.walking_params import BeamWalkParams, RunCimpcParams, RunMpcParams
from quadcal.schema import check_fields, json_schema, param

# Written out by hand: the options each command had before they were generated, plus issue 19's --speed split.
OPTIONS = {
    "drop-test": {"--height", "--roll", "--pitch", "--no-wheels"},  # --horizon went with the attitude MPC
    "run-mpc": {"--gait", "--speed", "--lateral-speed", "--yaw-rate", "--duration", "--no-wheels", "--mpc-rate"},
    "beam-walk": {"--speed", "--duration", "--no-wheels", "--beam-width", "--beam-length", "--beam-height",
                  "--com-error-mm"},
    "run-cimpc": {"--policy", "--speed", "--horizon", "--duration", "--reference", "--time-budget-ms"},
    "calibrate-com": {"--bounds-mm", "--t-thres", "--tolerance-mm", "--tilt-deg", "--verify", "--verify-com",
                      "--verify-s"},
    "excite-inertia": {"--axis", "--amplitude-deg", "--frequency-hz", "--cycles", "--actuator", "--wheel-torque-nm"},
}
PUSH = {"--push-n", "--push-axis", "--push-frame", "--push-point", "--push-duration-s", "--push-at-s",
        "--push-every-s"}


def _command(name: str) -> click.Command:
    command = cli.get_command(click.Context(cli), name)
    assert command is not None
    return command


def _options(command: click.Command) -> dict[str, click.Option]:
    return {opt: p for p in command.params if isinstance(p, click.Option) for opt in p.opts}


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_every_command_keeps_its_options_and_its_defaults_are_the_params(name: str) -> None:
    command = _command(name)
    options = _options(command)
    expected = OPTIONS[name] | (PUSH if name in ("run-mpc", "beam-walk", "run-cimpc") else set())
    assert expected <= set(options)
    _, params_class = EXPERIMENTS[name].load()
    parsed = command.make_context(name, []).params  # nothing given on the command line
    given = {k: v for k, v in parsed.items() if k not in ("profile_ref", "backend", "out", "as_json", "seed",
                                                         "sim_payload", "write_profile", "force", "show_plan",
                                                         "make_policy", "out_reference")}
    assert params_from_options(params_class, given) == params_class()


def test_flags_set_the_opposite_of_the_field_default() -> None:
    parsed = _command("run-mpc").make_context("run-mpc", ["--no-wheels", "--speed", "0.5", "--yaw-rate", "0.2"])
    params = params_from_options(RunMpcParams, {k: v for k, v in parsed.params.items()
                                                if k not in ("profile_ref", "backend", "out", "as_json", "seed")})
    assert params.wheels is False and params.velocity == (0.5, 0.0, 0.2)


def test_one_schedule_given_replaces_the_commands_default_schedule() -> None:
    assert BeamWalkParams().push_every_s == (1.0, 2.0) and BeamWalkParams().push_at_s is None
    params = params_from_options(BeamWalkParams, {"push_at_s": 2.0, "push_n": 15.0})
    assert params.push_at_s == 2.0 and params.push_every_s is None
    params = params_from_options(RunCimpcParams, {"push_every_s": (1.0, 3.0)})
    assert params.push_every_s == (1.0, 3.0) and params.push_at_s is None and params.push_frame == "world"


def test_each_commands_push_defaults() -> None:
    pushes = [(p.push_duration_s, p.push_at_s, p.push_every_s, p.push_frame)
              for p in (RunMpcParams(), BeamWalkParams(), RunCimpcParams())]
    assert pushes == [(0.05, 3.6, None, "body"), (0.1, None, (1.0, 2.0), "body"), (0.1, 2.0, None, "world")]


@dataclasses.dataclass(frozen=True)
class _Demo:
    rate_hz: float = param(1.0, "--rate", "A rate", range=(0.0, 10.0), open_low=True)
    point_m: tuple[float, float] = param((0.0, 0.0), "--point", "A point", range=(-1.0, 1.0))
    count: int = param(3, "--count", "A count", range=(1, 5))
    mode: str = param("a", None, "A mode", choices=("a", "b"))


@pytest.mark.parametrize("kwargs, message", [
    ({"rate_hz": 0.0}, "--rate: expected a number in (0, 10] Hz, got 0"),
    ({"rate_hz": float("nan")}, "--rate: expected a number in (0, 10] Hz, got nan"),
    ({"rate_hz": 10.000001}, "--rate: expected a number in (0, 10] Hz, got 10"),
    ({"point_m": (0.5, -1.5)}, "--point: expected each value in [-1, 1] m, got 0.5 -1.5"),
    ({"count": 0}, "--count: expected a whole number in [1, 5], got 0"),
    ({"mode": "c"}, "mode: expected one of a, b, got 'c'"),
])
def test_check_fields_names_the_option_and_the_range(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError) as info:
        check_fields(_Demo(**kwargs))
    assert str(info.value) == message


def test_the_range_ends_are_as_declared() -> None:
    for ok in ({"rate_hz": 10.0}, {"rate_hz": 1e-9}, {"point_m": (-1.0, 1.0)}, {"count": 5}, {"mode": "b"}):
        check_fields(_Demo(**ok))
    schema = json_schema(_Demo)["properties"]
    assert schema["rate_hz"]["exclusiveMinimum"] == 0.0 and "minimum" not in schema["rate_hz"]
    assert schema["count"]["minimum"] == 1 and schema["count"]["maximum"] == 5
