"""`quadcal log ...`: read the MCAP logs that runs write."""

from __future__ import annotations

import json
from pathlib import Path

import click

from quadcal.errors import LossyLog, Regression


@click.group("log")
def log() -> None:
    """Read the MCAP logs runs write: summarize, compare, report, video, recover."""


def _log_path(path: Path) -> Path:
    """A run folder stands for its run.mcap."""
    return path / "run.mcap" if path.is_dir() else path


@log.command("summarize")
@click.argument("log_path", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def summarize_cmd(log_path: Path, as_json: bool) -> None:
    """Duration, topics with counts and rates, the run's parameters and metrics. Every chunk's CRC is checked;
    exit 3 if the log is truncated or a part of it fails verification."""
    from quadcal.record.summarize import format_summary, summarize, summary_to_json

    summary = summarize(_log_path(log_path))
    if as_json:
        click.echo(json.dumps(summary_to_json(summary), indent=2))
    else:
        click.echo(format_summary(summary))
    if summary.lossy:
        raise LossyLog(f"{summary.path}: {summary.loss_line}")


@log.command("compare")
@click.argument("log_paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON.")
@click.option("--md", "as_md", is_flag=True, help="Print the comparison as a Markdown table.")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Overlay the main signals (attitude, wheel torque, MPC solve time) in this PNG.")
@click.option("--all", "all_rows", is_flag=True, help="Every parameter and metric, not only those that differ.")
@click.option("--fail-if", "fail_if", multiple=True, metavar="METRIC>X",
              help="Exit 1 if a run after the first crosses this: METRIC>X or METRIC<X on its value, "
                   "METRIC>+N% or METRIC<-N% on its change against the first run. Repeatable.")
def compare_cmd(log_paths: tuple[Path, ...], as_json: bool, as_md: bool, plot_path: Path | None,
                all_rows: bool, fail_if: tuple[str, ...]) -> None:
    """Runs side by side: parameters and metrics that differ, with changes against the first run
    (absolute; % only where the base is not near zero) and better/worse where a metric has a direction.

    LOG_PATHS are run.mcap files or run folders; --plot aligns time at the disturbance (an /events
    message naming an impulse or a free fall) or at the start. Exit 1 if a --fail-if threshold is
    crossed, 3 if a log is truncated or damaged."""
    from quadcal.record.compare import (check_thresholds, command_mismatch, compare_logs, parse_threshold,
                                        to_json, to_markdown, to_text)

    if len(log_paths) < 2:
        raise click.UsageError("give at least two logs to compare")
    if as_json and as_md:
        raise click.UsageError("--json and --md are exclusive")
    thresholds = [parse_threshold(text) for text in fail_if]
    paths = [_log_path(p) for p in log_paths]
    comparison = compare_logs(paths, all_rows=all_rows)
    if (mismatch := command_mismatch(comparison)) is not None:
        click.echo(f"quadcal: warning: {mismatch}", err=True)
    _warn_if_made_differently(comparison.labels, paths)
    regressions = check_thresholds(comparison, thresholds)
    data = {**to_json(comparison), "regressions": regressions}
    lossy = [label for label, cut in zip(comparison.labels, comparison.truncated) if cut]
    if plot_path is not None:
        from quadcal.record.signals import load_signals, plot_signals

        runs = [load_signals(p, label) for p, label in zip(paths, comparison.labels)]
        lossy += [run.label for run in runs if run.skipped and run.label not in lossy]
        made = plot_signals(runs, plot_path)
        data["plot"] = str(made) if made else None
        if made is None:
            click.echo("quadcal: warning: no signals to plot (/state, /command, /mpc)", err=True)
    if as_json:
        click.echo(json.dumps(data, indent=2))
    else:
        click.echo(to_markdown(comparison) if as_md else to_text(comparison))
    if regressions:
        cut = f" (truncated or damaged log(s): {', '.join(lossy)})" if lossy else ""
        raise Regression("regression: " + "; ".join(regressions) + cut)
    if lossy:
        raise LossyLog(f"truncated or damaged log(s): {', '.join(lossy)} (see `quadcal log summarize`)")


def _warn_if_made_differently(labels: list[str], paths: list[Path]) -> None:
    """One warning line on stderr when the runs' provenance (versions, commit, CPU) differs."""
    from quadcal.provenance import logged_provenance, provenance_warning
    from quadcal.record.reader import read_log

    records = [logged_provenance(read_log(p).metadata.get("run", {})) for p in paths]
    warning = provenance_warning(labels, records)
    if warning is not None:
        click.echo(f"quadcal: warning: {warning}", err=True)


@log.command("report")
@click.argument("log_path", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Folder for report.md and signals.png (default: the log's folder).")
def report_cmd(log_path: Path, out: Path | None) -> None:
    """Write report.md again from a log alone: parameters, metrics, targets (when the experiment offers
    them), the metrics recomputed from the log's trace (each against the logged value) and plots of the log's
    signals. Exit 3 if the log is truncated or damaged (the report covers what was read)."""
    from quadcal.experiments.registry import recompute_metrics, recompute_targets
    from quadcal.record.report import report_from_log

    path = _log_path(log_path)
    result = report_from_log(path, out or path.parent, recompute_targets, recompute_metrics)
    click.echo(f"{result.path}: {result.targets_note}")
    check = result.metrics_check
    if check is not None:
        rows = check.compare(result.metrics)
        verdicts = [verdict for *_, verdict in rows]
        differ = [key for key, *_, verdict in rows if verdict == "differs"]
        skipped = sum(v.startswith("not") for v in verdicts)
        counts = (f": {verdicts.count('same')} the same, {len(differ)} different"
                  f"{' (' + ', '.join(differ) + ')' if differ else ''}, {skipped} not recomputed"
                  if check.recomputed is not None else "")
        click.echo(f"{result.path}: {check.note.rstrip('.')}{counts}")
    if result.lost:
        raise LossyLog(f"{path}: {result.lost}; the report covers what was read")


@log.command("video")
@click.argument("log_path", type=click.Path(path_type=Path))
@click.option("--out", "out_path", type=click.Path(path_type=Path, dir_okay=False), required=True,
              help="The MP4 to write.")
@click.option("--fps", type=click.IntRange(1, 120), default=30, show_default=True, help="Frames per second.")
def video_cmd(log_path: Path, out_path: Path, fps: int) -> None:
    """Render an MP4 of a simulated run from its log (offscreen, camera following the trunk). Exit 3 if the log
    is truncated or damaged (the video shows what was read)."""
    from quadcal.record.video import prepare_offscreen_gl

    prepare_offscreen_gl()
    from quadcal.record.video import render_log_video

    path = _log_path(log_path)
    info = render_log_video(path, out_path, fps=fps)
    click.echo(f"{info.path}: {info.frames} frames, {info.duration_s:.2f} s at {info.fps} fps")
    if info.lost:
        raise LossyLog(f"{path}: {info.lost}; the video shows what was read")


@log.command("recover")
@click.argument("log_path", type=click.Path(path_type=Path))
@click.argument("out_path", type=click.Path(path_type=Path, dir_okay=False), required=False)
def recover_cmd(log_path: Path, out_path: Path | None) -> None:
    """Rebuild a readable, indexed MCAP file from a log a killed writer left (as `mcap recover` does).

    LOG_PATH is a run.mcap or its run folder; OUT_PATH defaults to LOG_PATH's name with .recovered.mcap, beside
    it. An existing file is never replaced."""
    from quadcal.record.recover import default_output, recover_log

    path = _log_path(log_path)
    result = recover_log(path, out_path or default_output(path))
    ending = ("the input was complete" if result.complete
              else f"the input breaks after {result.read_bytes} of {result.input_bytes} bytes")
    skipped = f", {result.chunks_skipped} broken chunk(s) skipped" if result.chunks_skipped else ""
    click.echo(f"{result.output}: {result.messages} messages on {result.channels} channels, {result.metadata} "
               f"metadata, {result.attachments} attachments recovered ({ending}{skipped})")
