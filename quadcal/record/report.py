"""A run's report.md: parameters, metrics, pass/fail against the experiment's targets, and its plots."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from quadcal.experiments.base import Target


def _flatten(prefix: str, value: Any) -> list[tuple[str, Any]]:
    if isinstance(value, dict):
        out: list[tuple[str, Any]] = []
        for k, v in value.items():
            out += _flatten(f"{prefix}.{k}" if prefix else str(k), v)
        return out
    return [(prefix, value)]


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return "null"
    return json.dumps(value) if isinstance(value, (list, bool)) else str(value)


def render_report(summary: dict[str, Any], targets: list[Target], plots: list[Path]) -> str:
    """Markdown text of a run's report."""
    lines = [f"# {summary['command']} on {summary['profile']} ({summary['backend']})", ""]
    if summary.get("safety_stop"):
        lines += [f"**Safety stop:** {summary['safety_stop']}", ""]
    if summary.get("interrupted"):
        lines += ["**Interrupted** (Ctrl-C); the log holds everything up to the stop.", ""]
    lines += [f"Simulated/robot time {summary['duration_s']:.3f} s in {summary['wall_time_s']:.2f} s wall "
              f"({summary['ticks']} ticks).", ""]
    if targets:
        lines += ["## Targets", "", "| target | result | detail |", "|---|---|---|"]
        for t in targets:
            verdict = "n/a" if t.passed is None else ("pass" if t.passed else "FAIL")
            lines.append(f"| {t.name} | {verdict} | {t.detail} |")
        lines.append("")
    lines += ["## Metrics", "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in _flatten("", summary["metrics"])]
    lines += ["", "## Parameters", "", "| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in _flatten("", summary["params"])]
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    return "\n".join(lines) + "\n"


def write_report(out_dir: Path, summary: dict[str, Any], targets: list[Target], plots: list[Path]) -> Path:
    path = out_dir / "report.md"
    path.write_text(render_report(summary, targets, plots))
    return path
