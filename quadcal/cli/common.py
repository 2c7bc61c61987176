"""Options and steps every experiment command shares: profile, backend, output folder, --json."""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from quadcal.backends import BACKENDS
from quadcal.errors import QuadcalError
from quadcal.profile import ProfileFile


def experiment_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--profile, --backend, --out, --json, --seed."""
    f = click.option("--seed", type=int, default=0, show_default=True, help="Seed for every random choice.")(f)
    f = click.option("--json", "as_json", is_flag=True, help="Print summary.json to stdout (progress to stderr).")(f)
    f = click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=None,
                     help="Run folder (default logs/<utc>_<command>_<profile>/).")(f)
    f = click.option("--backend", type=click.Choice(sorted(BACKENDS)), default="mujoco", show_default=True,
                     help="What to drive: the MuJoCo simulation or the real robot.")(f)
    f = click.option("--profile", "profile_ref", default="a1_rw", show_default=True,
                     help="Robot profile: a name in profiles/ or a YAML path.")(f)
    return f


def run_and_report(experiment: Any, params: Any, profile_ref: str, backend_name: str, out: Path | None,
                   as_json: bool, adjust_profile: Callable[[ProfileFile], ProfileFile] | None = None) -> Any:
    """Load the profile (then `adjust_profile` it, e.g. a --sim-payload), open the backend, run, print the
    summary; a safety stop exits 1. Returns the RunOutcome."""
    from quadcal.backends import open_backend
    from quadcal.experiments.runner import default_out_dir, run_experiment
    from quadcal.profile import load_profile

    profile_file = load_profile(profile_ref)
    if adjust_profile is not None:
        profile_file = adjust_profile(profile_file)
    if hasattr(params, "validate"):
        params.validate(profile_file.profile)
    out_dir = out or default_out_dir(experiment.name, profile_file.profile.name)
    backend = open_backend(backend_name, profile_file, experiment.start_pose(profile_file))
    command_line = shlex.join(["quadcal"] + sys.argv[1:])
    outcome = run_experiment(experiment, backend, profile_file, params, out_dir, command_line=command_line)
    if outcome.report_error:
        click.echo(f"quadcal: warning: report.md not written: {outcome.report_error}", err=True)
    if as_json:
        click.echo(json.dumps(outcome.summary, indent=2))
    else:
        click.echo(format_metrics(outcome.summary))
        click.echo(f"run folder: {outcome.out_dir}")
    if outcome.interrupted:
        raise KeyboardInterrupt
    if outcome.safety_stop:
        raise QuadcalError(f"safety stop: {outcome.safety_stop} (log kept in {outcome.out_dir})")
    return outcome


def format_metrics(summary: dict[str, Any]) -> str:
    """Human text: one line per metric, nested keys joined with dots."""
    from quadcal.record.report import _flatten, _fmt

    lines = [f"{summary['command']} on {summary['profile']} ({summary['backend']}): "
             f"{summary['duration_s']:.3f} s in {summary['wall_time_s']:.2f} s wall"]
    width = max((len(k) for k, _ in _flatten("", summary["metrics"])), default=0)
    lines += [f"  {k:<{width}}  {_fmt(v)}" for k, v in _flatten("", summary["metrics"])]
    return "\n".join(lines)
