"""A calibration run's estimates with their 95 % intervals, read from its metrics, for `quadcal log compare`.

Each calibration command reports an estimate and its interval under paired keys (issue 18's summary keys):
CoM `com_estimate_m` / `com_interval95_m` (x, y, z), inertia `inertia_estimate_kgm2` / `inertia_interval95_kgm2`
(x, y, z), foot sensors `foot_scale_raw_per_n` / `foot_scale_interval95` (per foot); the identification commands
(identify-sensors, identify-actuators) each estimate as a mapping {value, lo, hi} at any depth of the metrics
(quadcal.identification.estimate), named by its dotted key. Two estimates agree when
their intervals overlap: then the second run does not contradict the first (repeat the calibration, or look
for what changed, when they do not).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

IDENTIFIED = ("value", "lo", "hi")  # the keys of an identification estimate's mapping
PAIRS = (("com_estimate_m", "com_interval95_m", "com_m"),
         ("inertia_estimate_kgm2", "inertia_interval95_kgm2", "inertia_kgm2"),
         ("foot_scale_raw_per_n", "foot_scale_interval95", "foot_scale_raw_per_n"))


@dataclass(frozen=True)
class Estimate:
    value: float
    low: float | None
    high: float | None

    def overlaps(self, other: Estimate) -> bool | None:
        """Whether the two intervals share a point (None when either has none)."""
        if self.low is None or self.high is None or other.low is None or other.high is None:
            return None
        return self.low <= other.high and other.low <= self.high

    def to_json(self) -> dict[str, Any]:
        return {"estimate": self.value, "interval95": None if self.low is None else [self.low, self.high]}

    def text(self) -> str:
        interval = "" if self.low is None else f" [{self.low:.5g}, {self.high:.5g}]"
        return f"{self.value:.5g}{interval}"


def estimates(metrics: dict[str, Any]) -> dict[str, Estimate]:
    """Dotted name (e.g. "com_m.x") → Estimate, for every estimate in a run's nested metrics."""
    out: dict[str, Estimate] = {}
    for value_key, interval_key, name in PAIRS:
        values, intervals = metrics.get(value_key), metrics.get(interval_key) or {}
        if not isinstance(values, dict):
            continue
        for axis, value in values.items():
            if not _is_number(value):
                continue
            interval = intervals.get(axis) if isinstance(intervals, dict) else None
            if isinstance(interval, list) and len(interval) == 2:
                out[f"{name}.{axis}"] = Estimate(float(value), float(interval[0]), float(interval[1]))
            else:
                out[f"{name}.{axis}"] = Estimate(float(value), None, None)
    out.update(_identified("", metrics))
    return out


def _identified(prefix: str, value: Any) -> dict[str, Estimate]:
    """Every {value, lo, hi} mapping of numbers under `value`, by dotted key."""
    if not isinstance(value, dict):
        return {}
    if set(value) == set(IDENTIFIED) and all(_is_number(value[k]) for k in IDENTIFIED):
        return {prefix: Estimate(*(float(value[k]) for k in IDENTIFIED))}
    out: dict[str, Estimate] = {}
    for key, item in value.items():
        out.update(_identified(f"{prefix}.{key}" if prefix else str(key), item))
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
