"""A pass/fail line of a run's report: an experiment states its targets, the report renders them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Target:
    name: str
    passed: bool | None  # None: not applicable to this run (e.g. no ground truth on the robot)
    detail: str
