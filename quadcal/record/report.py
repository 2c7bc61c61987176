"""A run's report.md: parameters, metrics, pass/fail against the experiment's targets, and its plots.

The runner writes it at the end of a run; `report_from_log` writes it again from a log alone, with
generic plots of the log's signals, the targets the caller recomputes from the logged command, parameters
and metrics, and the metrics the caller recomputes from the log's trace topics, set beside the logged ones
(the CLI passes quadcal.experiments.registry's recompute_targets and recompute_metrics: record sits below
experiments).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadcal.record.targets import Target

TargetsFor = Callable[[str, dict[str, Any], dict[str, Any]], tuple[list[Target], str]]


@dataclass(frozen=True)
class MetricsCheck:
    """Metrics recomputed from a log (None: not recomputed, `note` says why), the logged metrics that cannot be
    (top-level key -> reason), and a note on how they were recomputed."""

    recomputed: dict[str, Any] | None
    not_recomputed: dict[str, str]
    note: str

    def compare(self, logged: dict[str, Any]) -> list[tuple[str, Any, Any, str]]:
        """(dotted key, logged value, recomputed value, verdict) per logged metric: "same" (equal to the last
        digit), "differs", or the reason it is not recomputed."""
        recomputed = dict(flatten("", self.recomputed or {}))
        rows = []
        for key, value in flatten("", logged):
            reason = self.not_recomputed.get(key.split(".")[0])
            if reason is not None or key not in recomputed:
                rows.append((key, value, None, f"not recomputed: {reason or 'not in the trace metrics'}"))
            else:
                rows.append((key, value, recomputed[key], "same" if recomputed[key] == value else "differs"))
        return rows


MetricsFor = Callable[[str, Path, dict[str, Any], dict[str, Any]], MetricsCheck]


def flatten(prefix: str, value: Any) -> list[tuple[str, Any]]:
    """Nested mappings as (dotted key, leaf value) pairs, in order."""
    if isinstance(value, dict):
        out: list[tuple[str, Any]] = []
        for k, v in value.items():
            out += flatten(f"{prefix}.{k}" if prefix else str(k), v)
        return out
    return [(prefix, value)]


def format_value(value: Any) -> str:
    """A value for a table cell: floats to 4 significant digits, JSON for lists, booleans and null."""
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return "null"
    return json.dumps(value) if isinstance(value, (list, bool)) else str(value)


def render_report(summary: dict[str, Any], targets: list[Target], plots: list[Path],
                  targets_note: str | None = None, metrics_check: MetricsCheck | None = None) -> str:
    """Markdown text of a run's report; `targets_note` says how (or why not) the targets were evaluated, and
    `metrics_check` sets metrics recomputed from the log beside the logged ones."""
    lines = [f"# {summary['command']} on {summary['profile']} ({summary['backend']})", ""]
    if summary.get("truncated"):
        lines += [f"**Log read in part:** {summary['truncated']}", ""]
    if summary.get("safety_stop"):
        lines += [f"**Safety stop:** {summary['safety_stop']}", ""]
    if summary.get("interrupted"):
        by = summary.get("stop_signal") or "SIGINT"  # logs from before stop_signal was recorded: Ctrl-C only
        lines += [f"**Interrupted** ({by}); the log holds everything up to the safe stop.", ""]
    lines += [_timing_line(summary), ""]
    if targets or targets_note:
        lines += ["## Targets", ""]
        if targets_note:
            lines += [f"_{targets_note}_", ""]
    if targets:
        lines += ["| target | result | detail |", "|---|---|---|"]
        for t in targets:
            verdict = "n/a" if t.passed is None else ("pass" if t.passed else "FAIL")
            lines.append(f"| {t.name} | {verdict} | {t.detail} |")
        lines.append("")
    lines += ["## Metrics", "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {format_value(v)} |" for k, v in flatten("", summary["metrics"])]
    if metrics_check is not None:
        lines += ["", "## Metrics recomputed from the log", "", f"_{metrics_check.note}_"]
        if metrics_check.recomputed is not None:
            lines += ["", "| metric | logged | recomputed | check |", "|---|---|---|---|"]
            lines += [f"| {k} | {format_value(v)} | {'' if r is None and verdict != 'same' else format_value(r)} "
                      f"| {verdict} |" for k, v, r, verdict in metrics_check.compare(summary["metrics"])]
    lines += ["", "## Parameters", "", "| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {format_value(v)} |" for k, v in flatten("", summary["params"])]
    if summary.get("link"):  # a hardware run: its link counters at the end
        lines += ["", "## Link", "", "| counter | value |", "|---|---|"]
        lines += [f"| {k} | {format_value(v)} |" for k, v in flatten("", summary["link"])]
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    return "\n".join(lines) + "\n"


def _timing_line(summary: dict[str, Any]) -> str:
    duration, wall, ticks = (_number(summary.get(key)) for key in ("duration_s", "wall_time_s", "ticks"))
    text = f"Simulated/robot time {duration:.3f} s" if duration is not None else "Simulated/robot time unknown"
    if wall is not None:
        text += f" in {wall:.2f} s wall"
    return text + (f" ({ticks:g} ticks)." if ticks is not None else ".")


def _number(value: Any) -> float | None:
    """A logged number, or None for anything else (a foreign or damaged log may hold any JSON there)."""
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def write_report(out_dir: Path, summary: dict[str, Any], targets: list[Target], plots: list[Path],
                 targets_note: str | None = None, metrics_check: MetricsCheck | None = None) -> Path:
    path = out_dir / "report.md"
    path.write_text(render_report(summary, targets, plots, targets_note, metrics_check))
    return path


@dataclass(frozen=True)
class RegeneratedReport:
    path: Path
    plots: list[Path]
    targets_note: str
    lost: str | None  # how the log was lossy (truncated, damaged, messages that were not JSON objects), if it was
    metrics: dict[str, Any]  # the logged metrics
    metrics_check: MetricsCheck | None = None


def report_from_log(log_path: Path, out_dir: Path, targets_for: TargetsFor | None = None,
                    metrics_for: MetricsFor | None = None) -> RegeneratedReport:
    """Write report.md (and signals.png) into out_dir from the log alone; PNGs already there are linked too.
    `targets_for(command, params, metrics)` gives the targets and a note on how they were evaluated;
    `metrics_for(command, log path, params, resolved profile)` the metrics recomputed from the log."""
    from quadcal.record.reader import describe_skipped
    from quadcal.record.signals import load_signals, plot_signals
    from quadcal.record.summarize import OUTCOME, PARAMS, PROFILE, RUN, parse_metrics, summarize

    log = summarize(log_path)
    run, outcome = parse_metrics(log.metadata.get(RUN, {})), parse_metrics(log.metadata.get(OUTCOME, {}))
    params = parse_metrics(log.metadata.get(PARAMS, {}))
    summary = {"command": run.get("command", "unknown command"), "profile": run.get("profile", "unknown profile"),
               "backend": run.get("backend", "unknown backend"), "duration_s": log.duration_s,
               **outcome, "params": params, "metrics": log.metrics, "truncated": log.lost if log.lossy else None}
    targets: list[Target]
    if not log.metrics:
        targets, note = [], "Targets not re-evaluated: the log has no metrics (the run did not finish)."
    elif targets_for is None:
        targets, note = [], "Targets not re-evaluated: no experiment table given."
    else:
        targets, note = targets_for(str(summary["command"]), params, log.metrics)
    check = None
    if metrics_for is not None and log.metrics and not log.lossy:
        resolved = log.metadata.get(PROFILE, {}).get("resolved")
        profile = json.loads(resolved) if isinstance(resolved, str) else {}
        check = metrics_for(str(summary["command"]), log_path, params, profile)
    out_dir.mkdir(parents=True, exist_ok=True)
    signals = load_signals(log_path)
    generated = plot_signals([signals], out_dir / "signals.png")
    plots = ([generated] if generated else []) + sorted(p for p in out_dir.glob("*.png") if p != generated)
    lost = "; ".join(filter(None, [log.loss_line if log.lossy else None, describe_skipped(signals.skipped)]))
    summary["truncated"] = lost or None
    path = write_report(out_dir, summary, targets, plots, note, check)
    return RegeneratedReport(path=path, plots=plots, targets_note=note, lost=lost or None, metrics=log.metrics,
                             metrics_check=check)

