"""Runs side by side: their parameters and metrics (only what differs, unless all), with the absolute and
percent change of every number against the first run."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadcal.record.report import flatten, format_value
from quadcal.record.summarize import METRICS, PARAMS, RUN, parse_metrics, summarize

RUN_KEYS = ("command", "profile", "backend")  # what of the "run" section is compared (not times or paths)


@dataclass(frozen=True)
class Row:
    """One compared key; delta and percent are None for the first run and for non-numbers."""

    section: str
    key: str
    values: list[Any]
    delta: list[float | None]
    percent: list[float | None]

    @property
    def differs(self) -> bool:
        return len({json.dumps(v, sort_keys=True) for v in self.values}) > 1


@dataclass(frozen=True)
class Comparison:
    labels: list[str]
    paths: list[Path]
    truncated: list[bool]
    rows: list[Row]
    all_rows: bool


def compare_logs(paths: list[Path], all_rows: bool = False) -> Comparison:
    """Compare logs (run.mcap paths); `all_rows` keeps the keys that are equal in every run too."""
    summaries = [summarize(Path(p)) for p in paths]
    columns = [_columns(s.metadata) for s in summaries]
    keys = list(dict.fromkeys(key for column in columns for key in column))
    rows = []
    for section, key in keys:
        values = [column.get((section, key)) for column in columns]
        row = Row(section, key, values, *_changes(values))
        if all_rows or row.differs:
            rows.append(row)
    return Comparison(labels=_labels([Path(p) for p in paths]), paths=[s.path for s in summaries],
                      truncated=[s.lossy for s in summaries], rows=rows, all_rows=all_rows)


def _columns(metadata: dict[str, dict[str, str]]) -> dict[tuple[str, str], Any]:
    """(section, dotted key) -> value for one log."""
    run = parse_metrics(metadata.get(RUN, {}))
    out: dict[tuple[str, str], Any] = {(RUN, k): run[k] for k in RUN_KEYS if k in run}
    for section in (PARAMS, METRICS):
        out.update({(section, k): v for k, v in flatten("", parse_metrics(metadata.get(section, {})))})
    return out


def _changes(values: list[Any]) -> tuple[list[float | None], list[float | None]]:
    base = values[0]
    delta: list[float | None] = [None]
    percent: list[float | None] = [None]
    for value in values[1:]:
        if _is_number(base) and _is_number(value):
            delta.append(value - base)
            percent.append(100.0 * (value - base) / abs(base) if base != 0 else None)
        else:
            delta.append(None)
            percent.append(None)
    return delta, percent


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _labels(paths: list[Path]) -> list[str]:
    """Run folder names (or file stems), numbered when they repeat."""
    names = [p.parent.name if p.name == "run.mcap" else p.stem for p in paths]
    return [f"{i + 1}:{n}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def to_json(comparison: Comparison) -> dict[str, Any]:
    runs = [{"label": label, "path": str(path), "truncated": truncated}
            for label, path, truncated in zip(comparison.labels, comparison.paths, comparison.truncated)]
    rows = [{"section": r.section, "key": r.key, "values": r.values, "delta": r.delta, "percent": r.percent}
            for r in comparison.rows]
    return {"runs": runs, "all": comparison.all_rows, "rows": rows}


def _cell(row: Row, i: int) -> str:
    text = format_value(row.values[i]) if row.values[i] is not None else "—"
    if row.delta[i] is None:
        return text
    pct = f", {row.percent[i]:+.1f}%" if row.percent[i] is not None else ""
    return f"{text} ({row.delta[i]:+.4g}{pct})"


def to_markdown(comparison: Comparison) -> str:
    """A Markdown table: key, then one column per run (changes against the first in parentheses)."""
    lines = [f"Compared against `{comparison.labels[0]}`; "
             + ("all keys." if comparison.all_rows else "only keys that differ (`--all` for every key)."), ""]
    if not comparison.rows:
        return "\n".join(lines + ["No differences in parameters or metrics."]) + "\n"
    header = ["key", *comparison.labels]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in comparison.rows:
        cells = [f"{row.section}.{row.key}", *(_cell(row, i) for i in range(len(row.values)))]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def to_text(comparison: Comparison) -> str:
    """Aligned plain-text columns for a terminal."""
    table = [["key", *comparison.labels]]
    table += [[f"{r.section}.{r.key}", *(_cell(r, i) for i in range(len(r.values)))] for r in comparison.rows]
    if len(table) == 1:
        return "no differences in parameters or metrics"
    widths = [max(len(line[i]) for line in table) for i in range(len(table[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in table)
