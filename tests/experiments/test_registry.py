"""The experiment registry: each entry's classes are the ones its module defines and its command runs, the CLI
lists exactly the registered experiments beside its tools, and a run file naming a tool is refused."""

from __future__ import annotations

import inspect
from pathlib import Path
from importlib import import_module
from typing import get_type_hints

import click
import pytest

from quadcal.cli.main import COMMANDS, cli
from quadcal.errors import InputError
from quadcal.experiments.base import Experiment
from quadcal.experiments.registry import EXPERIMENTS, recompute_targets
from quadcal.runfile import RunFile, experiment_of

TOOLS = {"emulate", "log", "profile", "run", "sweep"}


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_entry_names_its_own_classes_and_command(name: str) -> None:
    entry = EXPERIMENTS[name]
    experiment_class, params_class = entry.load()
    assert issubclass(experiment_class, Experiment) and experiment_class.name == name
    # the Params class, read a second way: the type the constructor's signature names
    assert get_type_hints(experiment_class.__init__)["params"] is params_class
    assert inspect.isclass(params_class) and params_class.__module__ == entry.params_module
    command = cli.get_command(click.Context(cli), name)
    assert isinstance(command, click.Command) and command.name == name


def test_cli_lists_the_experiments_and_the_tools() -> None:
    assert set(COMMANDS) == set(EXPERIMENTS) | TOOLS
    modules = {m.removeprefix("quadcal.experiments.") for m in (e.module for e in EXPERIMENTS.values())}
    assert {name.replace("-", "_") for name in EXPERIMENTS} == modules
    for name in EXPERIMENTS:
        assert import_module(COMMANDS[name][0].split(":")[0]).__name__ == f"quadcal.cli.{name.replace('-', '_')}"


def test_run_file_of_a_tool_is_refused() -> None:
    runfile = RunFile(path=Path("x.yaml"), text="command: profile\n", command="profile")
    with pytest.raises(InputError, match=r"^x.yaml: command: unknown command 'profile' \(expected one of: drop-test, "):
        experiment_of(runfile)
    assert experiment_of(RunFile(path=Path("y.yaml"), text="", command="drop-test")) is EXPERIMENTS["drop-test"]


def test_targets_from_logged_params_and_metrics() -> None:
    targets, note = recompute_targets("drop-test", {"pitch_rad": 0.6},
                                      {"fall_time_s": 0.3, "fraction_of_limit": {"pitch": 0.5}})
    assert note == "Targets re-evaluated from the log's parameters and metrics."
    assert [t.passed for t in targets if "pitch fraction" in t.name] == [False]
    assert recompute_targets("drop-test", {"no_such_param": 1}, {})[1].startswith(
        "Targets not re-evaluated: SchemaError: the log's params: no_such_param: unknown key")
