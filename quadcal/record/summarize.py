"""A log's summary: duration, topics and rates, run metadata and metrics, and whether it was cut short.

Generic over experiments (the metrics come from the log's "metrics" metadata) and over writers: a log
from another MCAP writer is summarized too, its channels listed with their schema and encoding even when
quadcal cannot decode them, its metadata sections by name.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from quadcal.record.metadata import metadata_value
from quadcal.record.reader import ChannelInfo, LogLoss, read_log

# Metadata sections a quadcal run writes, each value JSON-encoded.
PARAMS, PROFILE, RUN, METRICS, OUTCOME, RUNFILE = "params", "profile", "run", "metrics", "outcome", "runfile"
SIM = "sim"  # a simulated run's realism and, when realistic, its drawn values and timing
DECODED_ENCODINGS = ("json",)  # message encodings quadcal reads; others are listed, not decoded


@dataclass(frozen=True)
class TopicSummary:
    """One topic; rate_hz is (count - 1) over its first-to-last span, 0 with fewer than two messages."""

    name: str
    schema: str
    count: int
    rate_hz: float
    encoding: str = "json"

    @property
    def decoded(self) -> bool:
        return self.encoding in DECODED_ENCODINGS


@dataclass
class LogSummary(LogLoss):
    """What `quadcal log summarize` reports, and how complete the read was (reader.LogLoss)."""

    path: Path
    duration_s: float
    topics: list[TopicSummary]
    metadata: dict[str, dict[str, str]]
    metrics: dict[str, Any]
    run: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    outcome: dict[str, Any] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)


def summarize(path: Path) -> LogSummary:
    """Summarize a log (complete, truncated or damaged); raises LogError if it is not an MCAP file."""
    contents = read_log(Path(path))
    span_ns = 0
    if contents.start_ns is not None and contents.end_ns is not None:
        span_ns = contents.end_ns - contents.start_ns
    return LogSummary(
        path=contents.path,
        duration_s=span_ns * 1e-9,
        topics=[_topic_summary(info) for info in contents.channels.values()],
        metadata=contents.metadata,
        metrics=parse_metrics(contents.metadata.get(METRICS, {})),
        run=parse_metrics(contents.metadata.get(RUN, {})),
        params=parse_metrics(contents.metadata.get(PARAMS, {})),
        outcome=parse_metrics(contents.metadata.get(OUTCOME, {})),
        attachments=sorted(contents.attachments),
        truncated=contents.truncated,
        damage=contents.damage,
        lost=contents.lost,
        metadata_verified=contents.metadata_verified,
    )


def parse_metrics(section: dict[str, str]) -> dict[str, Any]:
    """A metadata section's values decoded (record.metadata: JSON when it parses, else the string)."""
    return {key: metadata_value(text) for key, text in section.items()}


def _topic_summary(info: ChannelInfo) -> TopicSummary:
    rate_hz = 0.0
    if info.message_count > 1 and info.first_t_ns is not None and info.last_t_ns is not None:
        span_ns = info.last_t_ns - info.first_t_ns
        if span_ns > 0:
            rate_hz = (info.message_count - 1) / (span_ns * 1e-9)
    return TopicSummary(name=info.topic, schema=info.schema_name, count=info.message_count, rate_hz=rate_hz,
                        encoding=info.message_encoding)


def format_summary(summary: LogSummary) -> str:
    """Human-readable text: duration, a topic table, run, params, outcome, metrics (flattened), other metadata."""
    from quadcal.record.report import flatten, format_value

    lines = [f"log       {summary.path}", f"duration  {summary.duration_s:.3f} s"]
    if summary.lossy:
        lines.append(f"{'TRUNCATED' if summary.truncated else 'DAMAGED'} {summary.lost}")
    lines.append("")
    lines.extend(_topic_table(summary.topics))
    for title, values in ((RUN, summary.run), (PARAMS, summary.params), (OUTCOME, summary.outcome),
                          (METRICS, summary.metrics)):
        lines.extend(_key_values(title, {k: format_value(v) for k, v in flatten("", values)}))
    runfile = parse_metrics(summary.metadata.get(RUNFILE, {}))
    if runfile:
        lines.extend(_key_values(RUNFILE, {k: str(runfile[k]) for k in ("path", "sha256") if k in runfile}))
    known = (RUN, PARAMS, PROFILE, METRICS, OUTCOME, RUNFILE)
    others = {name: f"{len(section)} keys" for name, section in summary.metadata.items() if name not in known}
    lines.extend(_key_values("other metadata", others))
    if summary.attachments:
        lines.extend(["", f"attachments: {', '.join(summary.attachments)}"])
    return "\n".join(lines)


def _topic_table(topics: list[TopicSummary]) -> list[str]:
    header = ("topic", "schema", "count", "rate_hz", "encoding")
    rows = [(t.name, t.schema or "-", str(t.count), f"{t.rate_hz:.1f}",
             t.encoding if t.decoded else f"{t.encoding} (not decoded)") for t in topics]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    return [
        f"{row[0]:<{widths[0]}}  {row[1]:<{widths[1]}}  {row[2]:>{widths[2]}}  {row[3]:>{widths[3]}}  {row[4]}"
        for row in [header, *rows]
    ]


def _key_values(title: str, section: dict[str, str]) -> list[str]:
    if not section:
        return []
    width = max(len(key) for key in section)
    return ["", f"{title}:", *(f"  {key:<{width}}  {value}" for key, value in sorted(section.items()))]


def summary_to_json(summary: LogSummary) -> dict[str, Any]:
    """The summary as JSON-ready data (for `--json` and summary.json)."""
    data = asdict(summary)
    data["path"] = str(summary.path)
    for topic, row in zip(summary.topics, data["topics"]):
        row["decoded"] = topic.decoded
    return data
