"""`quadcal log ...`: read the MCAP logs that runs write."""

from __future__ import annotations

import json
from pathlib import Path

import click

from quadcal.errors import LossyLog


@click.group("log")
def log() -> None:
    """Read the MCAP logs runs write."""


def _log_path(path: Path) -> Path:
    """A run folder stands for its run.mcap."""
    return path / "run.mcap" if path.is_dir() else path


@log.command("summarize")
@click.argument("log_path", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def summarize_cmd(log_path: Path, as_json: bool) -> None:
    """Duration, topics with counts and rates, the run's parameters and metrics. Exit 3 if truncated."""
    from quadcal.record.summarize import format_summary, summarize, summary_to_json

    summary = summarize(_log_path(log_path))
    if as_json:
        click.echo(json.dumps(summary_to_json(summary), indent=2))
    else:
        click.echo(format_summary(summary))
    if summary.truncated:
        raise LossyLog(f"{summary.path}: log is truncated: {summary.lost}")
