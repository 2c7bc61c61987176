"""`quadcal run FILE`: run (or only check) a saved run file through its command's own click parser."""

from __future__ import annotations

import shlex
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import click

from quadcal.errors import InputError
from quadcal.output_paths import confined_outputs, output_option
from quadcal.runfile import (LOG_EXTRAS_KEY, RunFile, check_args, command_args, did_you_mean, load_runfile,
                             log_extras, with_overrides)

if TYPE_CHECKING:
    from quadcal.sweep import RunTask, SweepSpec

NOT_EXPERIMENTS = ("log", "run", "sweep")


def resolve(runfile: RunFile, ctx: click.Context) -> tuple[click.Command, list[str]]:
    """The experiment command a run file names and its argument list (checked for unknown keys)."""
    from quadcal.cli.main import COMMANDS, cli

    names = [name for name in COMMANDS if name not in NOT_EXPERIMENTS]
    if runfile.command not in names:
        raise InputError(f"{runfile.path}: command: unknown command '{runfile.command}'"
                         f"{did_you_mean(runfile.command, names)}")
    command = cli.get_command(ctx, runfile.command)
    assert command is not None  # listed in COMMANDS
    return command, command_args(runfile, command)


def checked_sweep(runfile: RunFile, ctx: click.Context, out_root: Path) -> tuple[SweepSpec, list[RunTask]]:
    """The sweep's points, every one parsed by the command (a bad value is the file's fault: nothing runs)."""
    from quadcal.sweep import parse_sweep, plan

    spec = parse_sweep(runfile)
    command, _ = resolve(runfile, ctx)
    tasks = plan(runfile, spec, out_root)
    for task in tasks:
        point = with_overrides(runfile, task.assignments)
        check_args(point, command, command_args(point, command))
        confined_outputs(point.params, str(point.path))
    return spec, tasks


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
    sub = check_args(runfile, command, argv, parent=ctx)
    if check:
        from quadcal.profile import load_profile

        load_profile(profile_option_value(sub, command))
        points = f"; sweep of {len(checked_sweep(runfile, ctx, Path('.'))[1])} runs" if runfile.sweep else ""
        click.echo(f"{file}: ok: quadcal {shlex.join([runfile.command, *argv])}{points}")
        return
    ctx.meta[LOG_EXTRAS_KEY] = log_extras(runfile, argv)
    with sub:
        command.invoke(sub)
