"""`quadcal run FILE`: run (or only check) a saved run file through its command's own click parser.

A check parses the arguments with the command's parser and then runs the command in check-only mode
(common.CHECK_ONLY_KEY): its parameters pass their own checks and the profile's, then it stops before
the robot or simulator starts. A sweep's every point is checked that way too."""

from __future__ import annotations

import shlex
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import click

from quadcal.cli.common import CHECK_ONLY_KEY, CheckPassed
from quadcal.errors import InputError
from quadcal.output_paths import confined_outputs, output_option
from quadcal.runfile import (LOG_EXTRAS_KEY, RunFile, check_args, command_args, experiment_of,
                             load_runfile,
                             log_extras, with_overrides)

if TYPE_CHECKING:
    from quadcal.sweep import RunTask, SweepSpec


def resolve(runfile: RunFile, ctx: click.Context) -> tuple[click.Command, list[str]]:
    """The experiment command a run file names and its argument list (checked for unknown keys)."""
    from quadcal.cli.main import cli

    command = cli.get_command(ctx, experiment_of(runfile).name)
    assert command is not None  # every experiment has a CLI command (quadcal.cli.main.COMMANDS)
    return command, command_args(runfile, command)


def checked_sweep(runfile: RunFile, ctx: click.Context, out_root: Path, *, full: bool
                  ) -> tuple[SweepSpec, list[RunTask]]:
    """The sweep's points, every one parsed by the command (a bad value type is the file's fault: nothing runs);
    `full`: also checked as `quadcal run --check` checks a run (a value out of range then fails the check
    instead of its run)."""
    from quadcal.sweep import parse_sweep, plan

    spec = parse_sweep(runfile)
    command, _ = resolve(runfile, ctx)
    tasks = plan(runfile, spec, out_root)
    for task in tasks:
        point = with_overrides(runfile, task.assignments)
        argv = command_args(point, command)
        if full:
            check_point(point, command, argv, ctx, f"sweep point {task.name}: ")
        else:
            check_args(point, command, argv)
        confined_outputs(point.params, str(point.path))
    return spec, tasks


def check_point(runfile: RunFile, command: click.Command, argv: list[str], ctx: click.Context,
                where: str = "") -> None:
    """Parse `argv` and run the command in check-only mode; a bad value raises InputError naming the file."""
    sub = check_args(runfile, command, argv, parent=ctx)
    ctx.meta.setdefault(CHECK_ONLY_KEY, {})
    try:
        with sub:
            command.invoke(sub)
    except CheckPassed:
        return
    except InputError as exc:
        raise InputError(f"{runfile.path}: {where}{exc}") from None
    raise AssertionError(f"{runfile.command} ran to its end in check-only mode")  # every command stops first


def profile_option_value(sub: click.Context, command: click.Command) -> str:
    """The value the parsed command line gives its --profile option."""
    option = next(p for p in command.params if isinstance(p, click.Option) and "--profile" in p.opts)
    return str(sub.params[option.name])


@click.command("run")
@click.argument("file", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--check", is_flag=True, help="Validate command, parameters, types and profile; do not run.")
@click.option("--set", "assignments", multiple=True, metavar="KEY=VALUE",
              help="Override a parameter (VALUE is YAML: 0.3, true, [0.3, 0, 0]); repeatable.")
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Run folder (default logs/<utc>_<command>_<profile>/).")
@click.option("--overwrite", is_flag=True, help="Replace the run already in --out (its log, summary, report, plots).")
@click.option("--json", "as_json", is_flag=True, help="Print summary.json to stdout (progress to stderr).")
@click.pass_context
def run(ctx: click.Context, file: Path, check: bool, assignments: tuple[str, ...], out: Path | None,
        overwrite: bool, as_json: bool) -> None:
    """Run a saved run file from commands/ exactly as the equivalent command line would.

    File outputs the run file or --set names (video, write_profile, out_reference) go inside the run folder."""
    runfile = with_overrides(load_runfile(file), assignments)
    command, argv = resolve(runfile, ctx)
    outputs = confined_outputs(runfile.params, str(runfile.path))
    if outputs:  # file outputs go inside the run folder, which must then be known now
        inputs = replace(runfile, params={k: v for k, v in runfile.params.items() if k not in outputs})
        argv = command_args(inputs, command)
        if out is None:
            from quadcal.experiments.runner import default_out_dir
            from quadcal.profile import load_profile

            profile = load_profile(profile_option_value(check_args(runfile, command, argv, parent=ctx), command))
            out = default_out_dir(runfile.command, profile.profile.name)
        for key, rel in outputs.items():
            argv += [output_option(key), str(out / rel)]
    if out is not None:
        argv += ["--out", str(out)]
    if overwrite:
        argv.append("--overwrite")
    if as_json:
        argv.append("--json")
    if check:
        check_point(runfile, command, argv, ctx)
        if runfile.sweep:
            points = f"; sweep of {len(checked_sweep(runfile, ctx, Path('.'), full=True)[1])} runs"
        else:
            points = ""
        click.echo(f"{file}: ok: quadcal {shlex.join([runfile.command, *argv])}{points}")
        return
    sub = check_args(runfile, command, argv, parent=ctx)
    ctx.meta[LOG_EXTRAS_KEY] = log_extras(runfile, argv)
    with sub:
        command.invoke(sub)
