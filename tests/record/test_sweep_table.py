"""A sweep's table over seeds: per grid point the median and the worst of each number and the count of each
yes/no, against values worked by hand; none for a sweep without repeated seeds."""

from __future__ import annotations

from typing import Any

from quadcal.record.sweep_table import build_table, over_seeds, to_markdown
from quadcal.sweep import RunResult


def _result(name: str, status: str, **metrics: Any) -> RunResult:
    return RunResult(name, status, True, None if status == "ok" else "safety stop: x", {"metrics": metrics})


def _impulse_table():
    """Two controllers × 3 seeds at one force; one run safety-stopped, one has no peak roll."""
    peaks = {("base", 10): 0.05, ("base", 11): 0.09, ("base", 12): 0.30, ("rw", 10): 0.02, ("rw", 11): 0.04,
             ("rw", 12): None}
    points, results = [], {}
    for wheels in ("base", "rw"):
        for seed in (10, 11, 12):
            name = f"{wheels}-{seed}"
            points.append((name, {"no_wheels": wheels == "base", "push_n": 350, "seed": seed}))
            stopped = (wheels, seed) == ("base", 12)
            results[name] = _result(name, "failed" if stopped else "ok", peak_roll_error_rad=peaks[wheels, seed],
                                    safety_stop=stopped, survived=not stopped)
    return build_table(points, results, ("peak_roll_error_rad", "safety_stop", "survived"))


def test_over_seeds_by_hand():
    grouped = over_seeds(_impulse_table())
    assert grouped is not None
    assert grouped.columns == ["no_wheels", "push_n", "runs", "peak_roll_error_rad median", "peak_roll_error_rad max",
                               "safety_stop", "survived"]
    base, rw = grouped.rows
    assert (base["no_wheels"], base["runs"], base["peak_roll_error_rad median"], base["peak_roll_error_rad max"],
            base["safety_stop"], base["survived"]) == (True, 3, 0.09, 0.30, "1/3", "2/3")
    # the run without a peak counts in "runs" but not in the statistics: the median of 0.02 and 0.04
    assert rw["runs"] == 3 and rw["peak_roll_error_rad median"] == 0.03 and rw["peak_roll_error_rad max"] == 0.04
    assert rw["safety_stop"] == "0/3"


def test_markdown_carries_both_tables():
    text = to_markdown(_impulse_table())
    per_run, _, grouped = text.partition("Over the seeds of each point:")
    assert sum(line.startswith("| ") for line in per_run.splitlines()) == 7  # header + 6 runs
    assert "| true | 350 | 3 | 0.09 | 0.3 | 1/3 | 2/3 |" in grouped


def test_no_table_over_seeds_without_repeated_seeds():
    points = [("a", {"push_n": 300}), ("b", {"push_n": 400})]
    results = {n: _result(n, "ok", peak_roll_error_rad=0.1) for n in ("a", "b")}
    table = build_table(points, results, ("peak_roll_error_rad",))
    assert over_seeds(table) is None and "Over the seeds" not in to_markdown(table)
    # a Monte Carlo sweep: the drawn value changes with the seed, so no point repeats
    points = [(f"s{s}", {"pitch": 0.3 + 0.01 * s, "seed": s}) for s in range(3)]
    results = {n: _result(n, "ok", peak_roll_error_rad=0.1) for n, _ in points}
    assert over_seeds(build_table(points, results, ("peak_roll_error_rad",))) is None
