"""A sweep's aggregate: one row per run (swept values, chosen scalar metrics, status) as CSV, Markdown and a plot,
and, when a grid point ran on several seeds, one row per point over its seeds: for each numeric metric the median
and the worst (largest) value, for each yes/no metric how many runs said yes."""

from __future__ import annotations

import csv
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadcal.record.report import flatten, format_value


MAX_GROUPS = 5


@dataclass(frozen=True)
class SweepTable:
    """Columns: "run", the swept keys, the metric names, "status", "error"; a table over seeds (per_run False,
    from over_seeds) has the keys and the metrics only."""

    keys: list[str]
    metrics: list[str]
    rows: list[dict[str, Any]]
    per_run: bool = True

    @property
    def columns(self) -> list[str]:
        if not self.per_run:
            return [*self.keys, *self.metrics]
        return ["run", *self.keys, *self.metrics, "status", "error"]


def build_table(points: list[tuple[str, dict[str, Any]]], results: dict[str, Any], metrics: tuple[str, ...]
                ) -> SweepTable:
    """`points` are (name, swept values) in sweep order; `results` RunResult by name (missing: not run)."""
    keys = list(dict.fromkeys(key for _, values in points for key in values))
    flat = {name: dict(flatten("", (r.summary or {}).get("metrics", {}))) for name, r in results.items()}
    chosen = list(metrics) or list(dict.fromkeys(
        key for values in flat.values() for key, value in values.items() if _is_scalar(value)))
    rows = []
    for name, values in points:
        result = results.get(name)
        row: dict[str, Any] = {"run": name, **{key: values.get(key) for key in keys}}
        row.update({metric: flat.get(name, {}).get(metric) for metric in chosen})
        row["status"] = result.status if result is not None else "not run"
        row["error"] = result.error if result is not None else None
        rows.append(row)
    return SweepTable(keys=keys, metrics=chosen, rows=rows)


def over_seeds(table: SweepTable) -> SweepTable | None:
    """One row per point of the swept keys other than "seed" (in sweep order), None when no point has two
    seeds (as in a Monte Carlo sweep, whose drawn values are swept keys that change with the seed).
    Columns: those keys, "runs", then per metric "<m> median" and "<m> max" (numbers; runs without a value left
    out) or "<m>" as "k/n" (booleans: k of the n runs with a value true)."""
    if "seed" not in table.keys or not table.per_run:
        return None
    keys = [k for k in table.keys if k != "seed"]
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for row in table.rows:
        groups.setdefault(tuple(format_value(row[k]) for k in keys), []).append(row)
    if all(len(rows) < 2 for rows in groups.values()):
        return None
    columns: list[str] = []
    out_rows = []
    for rows in groups.values():
        out: dict[str, Any] = {k: rows[0][k] for k in keys}
        out["runs"] = len(rows)
        for metric in table.metrics:
            values = [r[metric] for r in rows if r[metric] is not None]
            if values and all(isinstance(v, bool) for v in values):
                out[metric] = f"{sum(values)}/{len(values)}"
            elif values and all(_is_number(v) for v in values):
                out[f"{metric} median"], out[f"{metric} max"] = statistics.median(values), max(values)
        columns += [c for c in out if c not in columns]
        out_rows.append(out)
    metric_columns = [c for c in columns if c not in keys and c != "runs"]
    rows_full = [{**{c: None for c in metric_columns}, **r} for r in out_rows]
    return SweepTable(keys=[*keys, "runs"], metrics=metric_columns, rows=rows_full, per_run=False)


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (int, float, bool, str))


def write_csv(table: SweepTable, path: Path) -> Path:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(table.columns)
        for row in table.rows:
            writer.writerow(["" if row[c] is None else row[c] for c in table.columns])
    return path


def to_markdown(table: SweepTable) -> str:
    def cell(value: Any) -> str:
        return "" if value is None else format_value(value).replace("|", "\\|")

    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    lines += ["| " + " | ".join(cell(row[c]) for c in table.columns) + " |" for row in table.rows]
    grouped = over_seeds(table) if table.per_run else None
    if grouped is not None:
        lines += ["", "Over the seeds of each point:", "", to_markdown(grouped).rstrip("\n")]
    return "\n".join(lines) + "\n"


def plot_table(table: SweepTable, path: Path, max_metrics: int = 4) -> Path | None:
    """Each numeric metric against the first numeric swept key, one series per value of the next swept key
    that takes few values (e.g. a grid flag)."""
    x_key = next((k for k in table.keys if all(_is_number(r[k]) for r in table.rows)), None)
    metrics = [m for m in table.metrics if any(_is_number(r[m]) for r in table.rows)][:max_metrics]
    if x_key is None or not metrics:
        return None
    from quadcal.record.plots import new_figure, save

    group_key = next((k for k in table.keys if k not in (x_key, "seed")
                      and len({format_value(r[k]) for r in table.rows}) <= MAX_GROUPS), None)
    groups = list(dict.fromkeys(format_value(r[group_key]) if group_key else "" for r in table.rows))
    fig, axes = new_figure(len(metrics), row_height_in=2.2)
    for ax, metric in zip(axes, metrics):
        for group in groups:
            rows = [r for r in table.rows if (format_value(r[group_key]) if group_key else "") == group
                    and _is_number(r[metric])]
            label = f"{group_key}={group}" if group_key else None
            ax.plot([r[x_key] for r in rows], [r[metric] for r in rows], "o", label=label, alpha=0.8)
        ax.set_ylabel(metric, fontsize=8)
        if group_key:
            ax.legend(fontsize=7)
    axes[-1].set_xlabel(x_key)
    return save(fig, path)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
