"""Runs side by side: their parameters and metrics (only what differs, unless all), with the absolute and
relative change of every number against the first run, whether a metric's change is better or worse, and
`--fail-if` thresholds that turn a regression into exit 1.

Relative change: (value − base)/|base|, shown only where the base is not near zero, i.e. where
|base| ≥ NEAR_ZERO_RATIO·max(|base|, |value|); below that the value moved more than tenfold (or off zero) and
a percentage only amplifies noise around zero, so only the absolute change is shown.

A calibration run's estimates come first, each with its 95 % interval (section `estimate`, always shown;
quadcal.record.estimates), and for the runs after the first whether their interval overlaps the first run's; an
identification estimate's {value, lo, hi} is not repeated among the metrics.

Direction (metrics only), by a naming rule on the metric's name (its first dotted component), split at "_":
lower is better when a word is one of LOWER_IS_BETTER_WORDS (errors, failures, falls, uncertainty, lost or
stale data, `ms` compute times) or the name is in LOWER_IS_BETTER_NAMES; higher is better when a word is in
HIGHER_IS_BETTER_WORDS or the name is in HIGHER_IS_BETTER_NAMES; other metrics have no direction.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

from quadcal.errors import InputError
from quadcal.record.estimates import IDENTIFIED, Estimate, estimates
from quadcal.record.report import flatten, format_value
from quadcal.record.summarize import METRICS, OUTCOME, PARAMS, RUN, SIM, parse_metrics, summarize

RUN_KEYS = ("command", "profile", "backend")  # what of the "run" section is compared (not times or paths)
NEAR_ZERO_RATIO = 0.1
LOWER_IS_BETTER_WORDS = frozenset({"error", "errors", "uncertainty", "failures", "falls", "overruns", "lost",
                                   "stale", "ms", "misses", "dropped"})
LOWER_IS_BETTER_NAMES = frozenset({"wall_time_s", "recovery_time_s", "max_tilt_rad"})
HIGHER_IS_BETTER_WORDS = frozenset({"distance"})
HIGHER_IS_BETTER_NAMES = frozenset({"balance_held_s"})
LOWER, HIGHER = "lower", "higher"
ESTIMATE = "estimate"  # the section of a calibration's estimates with their intervals (quadcal.record.estimates)


def metric_direction(key: str) -> str | None:
    """LOWER or HIGHER (is better) for a metric's dotted key by the module's naming rule, else None."""
    name = key.split(".", 1)[0]
    words = set(name.split("_"))
    if name in LOWER_IS_BETTER_NAMES or words & LOWER_IS_BETTER_WORDS:
        return LOWER
    if name in HIGHER_IS_BETTER_NAMES or words & HIGHER_IS_BETTER_WORDS:
        return HIGHER
    return None


def relative_change(base: float, value: float) -> float | None:
    """(value − base)/|base| as a fraction, or None where the base is near zero (module docstring)."""
    if base == 0 or abs(base) < NEAR_ZERO_RATIO * max(abs(base), abs(value)):
        return None
    return (value - base) / abs(base)


@dataclass(frozen=True)
class Row:
    """One compared key; delta and percent are None for the first run and for non-numbers, percent also
    for a near-zero base; verdict is "better"/"worse" where the metric has a direction and changed."""

    section: str
    key: str
    values: list[Any]
    delta: list[float | None]
    percent: list[float | None]
    direction: str | None = None

    @property
    def verdict(self) -> list[str | None]:
        if self.direction is None:
            return [None] * len(self.values)
        sign = -1.0 if self.direction == LOWER else 1.0
        return [None if not d else ("better" if sign * d > 0 else "worse") for d in self.delta]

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
    commands: list[str | None]
    metrics: list[dict[str, Any]]  # per run: every metric by dotted key, for thresholds


def compare_logs(paths: list[Path], all_rows: bool = False) -> Comparison:
    """Compare logs (run.mcap paths); `all_rows` keeps the keys that are equal in every run too."""
    summaries = [summarize(Path(p)) for p in paths]
    columns = [_columns(s.metadata) for s in summaries]
    keys = list(dict.fromkeys(key for column in columns for key in column))
    per_run = [estimates(parse_metrics(s.metadata.get(METRICS, {}))) for s in summaries]
    rows = _estimate_rows(per_run)
    # an identification estimate's parts are in its estimate row already
    shown = {f"{name}.{part}" for run in per_run for name in run for part in IDENTIFIED}
    for section, key in keys:
        if section == METRICS and key in shown:
            continue
        values = [column.get((section, key)) for column in columns]
        direction = metric_direction(key) if section == METRICS else None
        row = Row(section, key, values, *_changes(values), direction=direction)
        if all_rows or row.differs:
            rows.append(row)
    metrics = [{k: v for (section, k), v in column.items() if section == METRICS} for column in columns]
    return Comparison(labels=_labels([Path(p) for p in paths]), paths=[s.path for s in summaries],
                      truncated=[s.lossy for s in summaries], rows=rows, all_rows=all_rows,
                      commands=[column.get((RUN, "command")) if s.metadata_verified else None
                                for column, s in zip(columns, summaries)], metrics=metrics)


def _estimate_rows(per_run: list[dict[str, Estimate]]) -> list[Row]:
    """One row per calibration estimate any run reports, always shown: each run's Estimate (or None), the
    change of the estimate against the first run's."""
    rows = []
    for key in dict.fromkeys(k for run in per_run for k in run):
        values = [run.get(key) for run in per_run]
        rows.append(Row(ESTIMATE, key, values, *_changes([None if v is None else v.value for v in values])))
    return rows


def command_mismatch(comparison: Comparison) -> str | None:
    """A warning when the runs ran different commands (a drop test against a trot), else None; a run whose
    command is unknown (a foreign log, or metadata that may be damaged) is not counted as different."""
    if len({json.dumps(c) for c in comparison.commands if c is not None}) < 2:
        return None
    runs = ", ".join(f"{label}: {command}" for label, command in zip(comparison.labels, comparison.commands))
    return f"the runs ran different commands ({runs}); their metrics measure different things"


@dataclass(frozen=True)
class Threshold:
    """`--fail-if KEY>X` (a run's value above X), `KEY<X`, or `KEY>+N%` / `KEY<-N%` (its change relative to
    the first run, exact: a zero base makes any increase +inf %)."""

    text: str
    key: str
    above: bool
    limit: float
    relative: bool


_THRESHOLD = re.compile(r"^\s*(?:metrics\.)?(?P<key>[^<>\s]+)\s*(?P<op>[<>])\s*"
                        r"(?P<num>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(?P<pct>%)?\s*$")


def parse_threshold(text: str) -> Threshold:
    """A --fail-if expression; InputError (exit 2) if it is not METRIC>X, METRIC<X or METRIC>+N%."""
    match = _THRESHOLD.match(text)
    if match is None:
        raise InputError(f"--fail-if: expected METRIC>X, METRIC<X or METRIC>+N% (change against the first run), "
                         f"got '{text}'")
    return Threshold(text=text.strip(), key=match["key"], above=match["op"] == ">",
                     limit=float(match["num"]), relative=match["pct"] is not None)


def check_thresholds(comparison: Comparison, thresholds: list[Threshold]) -> list[str]:
    """One line per (threshold, run after the first) that crosses it; InputError if a run lacks the metric."""
    breaches = []
    for threshold in thresholds:
        values = [_metric(comparison, i, threshold) for i in range(len(comparison.labels))]
        for label, value in zip(comparison.labels[1:], values[1:]):
            if threshold.relative:
                seen = _exact_percent(values[0], value)
                shown = f"{seen:+.1f}% ({format_value(values[0])} → {format_value(value)})"
            else:
                seen, shown = value, format_value(value)
            if (seen > threshold.limit) if threshold.above else (seen < threshold.limit):
                breaches.append(f"{threshold.key} in {label}: {shown}, limit {threshold.text}")
    return breaches


def _exact_percent(base: float, value: float) -> float:
    """100·(value − base)/|base|; from a zero base, ±inf by the sign of the change (0 if none)."""
    if base != 0:
        return 100.0 * (value - base) / abs(base)
    return math.copysign(math.inf, value) if value != 0 else 0.0


def _metric(comparison: Comparison, i: int, threshold: Threshold) -> float:
    metrics = comparison.metrics[i]
    value = metrics.get(threshold.key)
    if not _is_number(value):
        known = [k for k, v in metrics.items() if _is_number(v)]
        guess = difflib.get_close_matches(threshold.key, known, n=1)
        hint = f" (did you mean '{guess[0]}'?)" if guess else f" (numeric metrics: {', '.join(known) or 'none'})"
        got = "no such metric" if threshold.key not in metrics else f"not a number: {format_value(value)}"
        raise InputError(f"{comparison.paths[i]}: metrics.{threshold.key}: --fail-if needs a number, {got}{hint}")
    return float(value)


def _columns(metadata: dict[str, dict[str, str]]) -> dict[tuple[str, str], Any]:
    """(section, dotted key) -> value for one log: the run's identity, parameters, the simulator's realism and
    drawn values, metrics, and the step timing (deadline misses, dropped commands) under `outcome.timing`."""
    run = parse_metrics(metadata.get(RUN, {}))
    out: dict[tuple[str, str], Any] = {(RUN, k): run[k] for k in RUN_KEYS if k in run}
    for section in (PARAMS, SIM, METRICS):
        out.update({(section, k): v for k, v in flatten("", parse_metrics(metadata.get(section, {})))})
    timing = parse_metrics(metadata.get(OUTCOME, {})).get("timing")
    if isinstance(timing, dict):
        out.update({(OUTCOME, k): v for k, v in flatten("timing", timing)})
    return out


def _changes(values: list[Any]) -> tuple[list[float | None], list[float | None]]:
    base = values[0]
    delta: list[float | None] = [None]
    percent: list[float | None] = [None]
    for value in values[1:]:
        if _is_number(base) and _is_number(value):
            delta.append(value - base)
            fraction = relative_change(base, value)
            percent.append(None if fraction is None else 100.0 * fraction)
        else:
            delta.append(None)
            percent.append(None)
    return delta, percent


def _is_number(value: Any) -> TypeGuard[float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _labels(paths: list[Path]) -> list[str]:
    """Run folder names (or file stems), numbered when they repeat."""
    names = [p.parent.name if p.name == "run.mcap" else p.stem for p in paths]
    return [f"{i + 1}:{n}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def to_json(comparison: Comparison) -> dict[str, Any]:
    """Runs, and rows with values, delta, percent, `better` ("lower"/"higher"/null) and verdict per run."""
    runs = [{"label": label, "path": str(path), "truncated": truncated}
            for label, path, truncated in zip(comparison.labels, comparison.paths, comparison.truncated)]
    rows = [{"section": r.section, "key": r.key,
             "values": [v.to_json() if isinstance(v, Estimate) else v for v in r.values], "delta": r.delta,
             "percent": r.percent, "better": r.direction, "verdict": r.verdict,
             **({"overlaps_first": _overlaps(r)} if r.section == ESTIMATE else {})} for r in comparison.rows]
    return {"runs": runs, "all": comparison.all_rows, "rows": rows}


def _overlaps(row: Row) -> list[bool | None]:
    """Per run, whether its estimate's interval overlaps the first run's (None for the first and where unknown)."""
    first = row.values[0]
    return [None] + [v.overlaps(first) if isinstance(v, Estimate) and isinstance(first, Estimate) else None
                     for v in row.values[1:]]


def _cell(row: Row, i: int) -> str:
    value = row.values[i]
    text = value.text() if isinstance(value, Estimate) else format_value(value) if value is not None else "—"
    if row.delta[i] is None:
        return text
    pct = f", {row.percent[i]:+.1f}%" if row.percent[i] is not None else ""
    verdict = f", {row.verdict[i]}" if row.verdict[i] else ""
    overlap = _overlaps(row)[i] if row.section == ESTIMATE else None
    agrees = "" if overlap is None else (", intervals overlap" if overlap else ", intervals disjoint")
    return f"{text} ({row.delta[i]:+.4g}{pct}{verdict}{agrees})"


def to_markdown(comparison: Comparison) -> str:
    """A Markdown table: key, then one column per run (changes against the first in parentheses)."""
    lines = [f"Compared against `{comparison.labels[0]}`; "
             + ("all keys." if comparison.all_rows else "only keys that differ (`--all` for every key).")
             + f" % only where |base| ≥ {NEAR_ZERO_RATIO:g}·|value|.", ""]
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
