"""Small statistics shared by experiments' metrics."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def timing_stats(samples_ms: Sequence[float]) -> dict[str, float] | None:
    """{median, p99, max} of a list of durations in ms; None when empty."""
    if len(samples_ms) == 0:
        return None
    a = np.asarray(samples_ms, dtype=float)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}
